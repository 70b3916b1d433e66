"""See what VGDP sees, in rerun: RGB, depth, the base-frame cloud, the crop box and the camera at its extrinsics.

    vgdp-viz --repo-id ID --root DIR --episode-index N [--policy.path CKPT] [--save FILE.rrd]
    vgdp-viz --env.type=vgdp_franka [--env.task=close_box --env.level=2] [--steps 30] [--policy.path CKPT] [--save ...]

Per frame it logs the RGB image, the metric depth, the cloud exactly as the preprocessor computes it (the
checkpoint's saved ``policy_preprocessor.json`` with ``--policy.path``, else the one a VGDP training on the dataset
would save, from the camera parameters in ``meta/info.json``), the crop box, the camera frustum at its extrinsics
and the robot base frame; with a checkpoint also its executed action chunk and the frame's modality reliance (how
much the chunk changes when RGB, or the cloud, is replaced by its absent token). Needs the ``viz`` extra
(``pip install 'lerobot_policy_vgdp[viz]'``).

Viewing, as ``lerobot-dataset-viz``: ``--save FILE.rrd`` writes a file (headless machines; open it with
``rerun FILE.rrd``), ``--mode local`` (default) spawns a viewer, ``--mode distant`` serves the recording
(``rerun rerun+http://IP:GRPC_PORT/proxy``, or the web viewer on ``--web-port``).
"""

import argparse
import logging
import time
from pathlib import Path

from lerobot_vgdp.cli import register_plugin


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vgdp-viz", description=__doc__.split("\n\n")[0])
    parser.add_argument("--repo-id", help="dataset repo id (e.g. local/close_box)")
    parser.add_argument("--root", type=Path, default=None, help="local dataset root (meta/info.json inside)")
    parser.add_argument("--episode-index", type=int, default=None, help="episode to show")
    parser.add_argument("--policy.path", dest="policy_path", type=Path, default=None,
                        help="a .../pretrained_model folder: its preprocessor makes the cloud, its actions are shown")
    parser.add_argument("--env.type", dest="env_type", default=None, choices=["vgdp_franka"],
                        help="live from the simulator instead of a dataset")
    parser.add_argument("--env.task", dest="env_task", default="close_box")
    parser.add_argument("--env.level", dest="env_level", type=int, default=0)
    parser.add_argument("--env.split", dest="env_split", default="iid")
    parser.add_argument("--env.image_size", dest="env_image_size", type=int, default=128)
    parser.add_argument("--env.depth_noise", dest="env_depth_noise", default="none")
    parser.add_argument("--steps", type=int, default=30, help="live mode: simulator steps")
    parser.add_argument("--num-points", type=int, default=4096,
                        help="points per cloud without a checkpoint (VGDP's default); a checkpoint uses its own")
    parser.add_argument("--depth-key", default=None, help="the dataset's depth map, where it has several")
    parser.add_argument("--seed", type=int, default=0, help="diffusion noise (and live-mode scene) seed")
    parser.add_argument("--save", type=Path, default=None, help="write a .rrd file instead of opening a viewer")
    parser.add_argument("--mode", default="local", choices=["local", "distant"],
                        help="without --save: spawn a local viewer, or serve over gRPC/web for a distant one")
    parser.add_argument("--grpc-port", type=int, default=9876)
    parser.add_argument("--web-port", type=int, default=9090)
    return parser


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.env_type is None:
        missing = [flag for flag, value in (("--repo-id", args.repo_id), ("--episode-index", args.episode_index))
                   if value is None]
        if missing:
            parser.error(f"{' and '.join(missing)} required (or --env.type=vgdp_franka for the live simulator).")
        if args.root is not None and not (args.root / "meta" / "info.json").is_file():
            parser.error(f"--root {args.root} is not a LeRobotDataset (no meta/info.json).")
    elif args.repo_id is not None or args.episode_index is not None:
        parser.error("--env.type shows the live simulator: drop --repo-id / --episode-index, or drop --env.type.")
    if args.policy_path is not None and not (args.policy_path / "config.json").is_file():
        parser.error(f"--policy.path {args.policy_path} has no config.json; expected a .../pretrained_model folder.")
    if args.num_points < 1:
        parser.error(f"--num-points must be a positive integer, got {args.num_points}.")
    if args.save is not None and args.save.suffix != ".rrd":
        parser.error(f"--save expects a FILE.rrd path, got {args.save}.")
    return args


def frames_of(args: argparse.Namespace):
    """(scene, frames) of the dataset episode or the live simulator."""
    register_plugin()
    from lerobot_vgdp.policy.offline import load_checkpoint
    from lerobot_vgdp.viz.sources import dataset_frames, open_episode

    checkpoint = None if args.policy_path is None else load_checkpoint(args.policy_path)
    if args.env_type is not None:
        from lerobot_vgdp.envs.configs import VgdpFrankaEnv
        from lerobot_vgdp.viz.live import env_frames

        env_config = VgdpFrankaEnv(task=args.env_task, level=args.env_level, split=args.env_split,
                                   image_size=args.env_image_size, depth_noise=args.env_depth_noise)
        return env_frames(env_config, args.steps, checkpoint, args.num_points, args.seed)
    dataset = open_episode(args.repo_id, args.root, args.episode_index, checkpoint)
    return dataset_frames(dataset, checkpoint, args.num_points, args.depth_key, args.seed)


def run(argv: list[str] | None = None) -> Path | None:
    """Runs vgdp-viz; returns the written .rrd path with ``--save``."""
    args = parse_args(argv)
    from lerobot.utils.utils import init_logging

    from lerobot_vgdp.viz.recording import import_rerun, open_recording, record

    init_logging()
    import_rerun()  # fail on a missing extra before loading anything
    scene, frames = frames_of(args)
    recording = open_recording(scene.name, args.save, args.mode, args.grpc_port, args.web_port)
    count = record(recording, scene, frames)
    logging.info("vgdp-viz: logged %d frame(s) of %s", count, scene.name)
    if args.save is not None:
        recording.disconnect()  # closes the file (rerun writes its footer)
        print(f"Wrote {args.save} ({count} frames); open it with: rerun {args.save}")
        return args.save
    if args.mode == "distant":
        try:  # the gRPC server lives in this process
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            logging.info("Ctrl-C received. Exiting.")
    return None


def main(argv: list[str] | None = None) -> None:
    """The console script: returns None, as its return value becomes the exit status."""
    run(argv)


if __name__ == "__main__":
    main()
