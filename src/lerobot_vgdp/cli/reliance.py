"""Modality reliance of a checkpoint on dataset episodes it was not trained on.

    vgdp-reliance --checkpoint outputs/train/checkpoints/last/pretrained_model --dataset-root DIR \
        --repo-id local/heldout [--frames 48] [--seed 0] [--output reliance.json]

Prints, and writes as JSON, how much the predicted action chunk changes (RMS, normalized action units) when the
RGB branch, the geometry branch or the robot state is taken away, next to the change from another diffusion
noise draw; see :mod:`lerobot_vgdp.policy.reliance` for exactly what is measured.
"""

import argparse
import json
from dataclasses import asdict
from pathlib import Path

import torch


def heldout_window(checkpoint: Path, dataset_root: Path, repo_id: str, frames: int):
    """(policy, preprocessed (frames, n_obs_steps, ...) window of evenly spaced dataset frames)."""
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy

    policy = VGDPPolicy.from_pretrained(checkpoint).eval()
    preprocessor, _ = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    meta = LeRobotDatasetMetadata(repo_id, root=dataset_root)
    dataset = LeRobotDataset(repo_id, root=dataset_root, delta_timestamps=resolve_delta_timestamps(policy.config, meta))
    if frames > len(dataset):
        raise ValueError(f"--frames {frames} is more than the {len(dataset)} frames of {dataset_root}.")
    indices = torch.linspace(0, len(dataset) - 1, frames).round().long().tolist()
    batch = torch.utils.data.default_collate([dataset[i] for i in indices])
    window = preprocessor({key: value for key, value in batch.items() if key.startswith("observation.")})
    return policy, window


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="vgdp-reliance", description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", type=Path, required=True, help="a .../pretrained_model folder")
    parser.add_argument("--dataset-root", type=Path, required=True, help="held-out episodes (a LeRobotDataset)")
    parser.add_argument("--repo-id", required=True)
    parser.add_argument("--frames", type=int, default=48, help="frames sampled evenly from the dataset")
    parser.add_argument("--seed", type=int, default=0, help="seed of the diffusion noise")
    parser.add_argument("--output", type=Path, default=None, help="JSON file to write (atomically)")
    parser.add_argument("--run-id", default=None, help="recorded in the JSON (the study's training id)")
    args = parser.parse_args(argv)
    if args.frames < 1:
        parser.error(f"--frames must be a positive integer, got {args.frames}.")
    if not (args.checkpoint / "config.json").is_file():
        parser.error(f"--checkpoint {args.checkpoint} has no config.json; expected a .../pretrained_model folder.")
    if not (args.dataset_root / "meta" / "info.json").is_file():
        parser.error(f"--dataset-root {args.dataset_root} is not a LeRobotDataset (no meta/info.json).")

    import lerobot_vgdp  # noqa: F401  (registers the policy type and the point-cloud step)
    from lerobot_vgdp.geometry.atomic_io import write_json_atomically
    from lerobot_vgdp.policy.reliance import measure_reliance

    policy, window = heldout_window(args.checkpoint, args.dataset_root, args.repo_id, args.frames)
    reliance = measure_reliance(policy, window, seed=args.seed)
    config = policy.config
    result = {
        **asdict(reliance),
        "run_id": args.run_id,
        "checkpoint": str(args.checkpoint),
        "dataset": str(args.dataset_root),
        "seed": args.seed,
        "policy": {"encoder": config.encoder, "fusion": config.fusion, "modality_dropout": config.modality_dropout},
    }
    print(json.dumps(result, indent=2))
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomically(args.output, result)


if __name__ == "__main__":
    main()
