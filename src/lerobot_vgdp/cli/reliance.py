"""Modality reliance of a checkpoint on dataset episodes it was not trained on.

    vgdp-reliance --checkpoint outputs/train/checkpoints/last/pretrained_model --dataset-root DIR \
        --repo-id local/heldout [--frames 48] [--seed 0] [--output reliance.json] \
        [--probe-dataset-root TRAIN_DIR --probe-repo-id local/train]

Prints, and writes as JSON, how much the predicted action chunk changes (RMS, normalized action units) when the
RGB branch, the geometry branch, every camera branch or the robot state is taken away, next to the change from
another diffusion noise draw, on ``--frames`` evenly spaced frames and (``at_episode_start``) on the first frame of
every episode, where the state is the same for all and only the camera tells the scene apart (with how far the
demonstrated openings differ, ``demonstrated``), and on both the size of the state and camera parts of the
diffusion head's condition (``condition_scale``). With ``--probe-dataset-root`` (more episodes of the same task,
e.g. the training demonstrations) it also reports ``opening_probe``: how well the checkpoint's camera feature at
the first frames of all those episodes predicts their demonstrated opening (leave-one-out R²). See
:mod:`lerobot_vgdp.policy.reliance` for exactly what is measured.
"""

import argparse
import json
from dataclasses import asdict
from pathlib import Path

from lerobot_vgdp.cli import register_plugin


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="vgdp-reliance", description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", type=Path, required=True, help="a .../pretrained_model folder")
    parser.add_argument("--dataset-root", type=Path, required=True, help="held-out episodes (a LeRobotDataset)")
    parser.add_argument("--repo-id", required=True)
    parser.add_argument("--frames", type=int, default=48, help="frames sampled evenly from the dataset")
    parser.add_argument("--seed", type=int, default=0, help="seed of the diffusion noise")
    parser.add_argument("--output", type=Path, default=None, help="JSON file to write (atomically)")
    parser.add_argument("--run-id", default=None, help="recorded in the JSON (the study's training id)")
    parser.add_argument("--probe-dataset-root", type=Path, default=None,
                        help="episodes whose first frames join the held-out ones in the opening probe")
    parser.add_argument("--probe-repo-id", default="local/probe")
    args = parser.parse_args(argv)
    if args.frames < 1:
        parser.error(f"--frames must be a positive integer, got {args.frames}.")
    if not (args.checkpoint / "config.json").is_file():
        parser.error(f"--checkpoint {args.checkpoint} has no config.json; expected a .../pretrained_model folder.")
    for flag, root in (("--dataset-root", args.dataset_root), ("--probe-dataset-root", args.probe_dataset_root)):
        if root is not None and not (root / "meta" / "info.json").is_file():
            parser.error(f"{flag} {root} is not a LeRobotDataset (no meta/info.json).")
    return args


def measure(args: argparse.Namespace) -> dict:
    import torch

    register_plugin()
    from lerobot_vgdp.policy.offline import (
        dataset_windows,
        episode_starts,
        evenly_spaced,
        load_checkpoint,
        open_dataset,
    )
    from lerobot_vgdp.policy.reliance import (
        camera_features,
        condition_scale,
        demonstrated_spread,
        measure_reliance,
        opening_probe_r2,
    )
    from lerobot_vgdp.study.provenance import hardware, project_commit

    checkpoint = load_checkpoint(args.checkpoint)
    dataset = open_dataset(checkpoint, args.dataset_root, args.repo_id)
    spread = dataset_windows(checkpoint, dataset, evenly_spaced(dataset, args.frames))
    openings = dataset_windows(checkpoint, dataset, episode_starts(dataset))
    at_start = measure_reliance(checkpoint.policy, openings.window, args.seed)
    config = checkpoint.policy.config
    result = {
        **asdict(measure_reliance(checkpoint.policy, spread.window, args.seed)),
        "condition_scale": condition_scale(checkpoint.policy, spread.window),
        "at_episode_start": {**asdict(at_start), "demonstrated": demonstrated_spread(openings.normalized_actions),
                             "condition_scale": condition_scale(checkpoint.policy, openings.window)},
        "run_id": args.run_id,
        "checkpoint": str(args.checkpoint),
        "dataset": str(args.dataset_root),
        "seed": args.seed,
        "policy": {"encoder": config.encoder, "fusion": config.fusion, "modality_dropout": config.modality_dropout},
        "hardware": hardware(threads=torch.get_num_threads()),
        "commit": project_commit(),
    }
    if args.probe_dataset_root is not None:
        probe_set = open_dataset(checkpoint, args.probe_dataset_root, args.probe_repo_id)
        probe = dataset_windows(checkpoint, probe_set, episode_starts(probe_set))
        features = torch.cat([camera_features(checkpoint.policy, w.window) for w in (openings, probe)])
        targets = torch.cat([openings.normalized_actions, probe.normalized_actions])
        result["opening_probe"] = {"r2": opening_probe_r2(features, targets), "episodes": features.shape[0],
                                   "dataset": str(args.probe_dataset_root)}
    return result


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    result = measure(args)
    print(json.dumps(result, indent=2))
    if args.output is not None:
        from lerobot_vgdp.geometry.atomic_io import write_json_atomically

        args.output.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomically(args.output, result)


if __name__ == "__main__":
    main()
