"""Modality reliance of a checkpoint on dataset episodes it was not trained on.

    vgdp-reliance --checkpoint outputs/train/checkpoints/last/pretrained_model --dataset-root DIR \
        --repo-id local/heldout [--frames 48] [--seed 0] [--output reliance.json]

Prints, and writes as JSON, how much the predicted action chunk changes (RMS, normalized action units) when the
RGB branch, the geometry branch, every camera branch or the robot state is taken away, next to the change from
another diffusion noise draw, on ``--frames`` evenly spaced frames and (``at_episode_start``) on the first frame of
every episode, where the state is the same for all and only the camera tells the scene apart; see
:mod:`lerobot_vgdp.policy.reliance` for exactly what is measured.
"""

import argparse
import json
from dataclasses import asdict
from pathlib import Path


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
    from lerobot_vgdp.policy.offline import (
        dataset_windows,
        episode_starts,
        evenly_spaced,
        load_checkpoint,
        open_dataset,
    )
    from lerobot_vgdp.policy.reliance import measure_reliance

    checkpoint = load_checkpoint(args.checkpoint)
    dataset = open_dataset(checkpoint, args.dataset_root, args.repo_id)
    spread, starts = evenly_spaced(dataset, args.frames), episode_starts(dataset)
    reliance = measure_reliance(checkpoint.policy, dataset_windows(checkpoint, dataset, spread).window, args.seed)
    at_start = measure_reliance(checkpoint.policy, dataset_windows(checkpoint, dataset, starts).window, args.seed)
    config = checkpoint.policy.config
    result = {
        **asdict(reliance),
        "at_episode_start": asdict(at_start),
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
