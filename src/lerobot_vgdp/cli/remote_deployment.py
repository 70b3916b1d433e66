"""Writes the deployment file with which LeRobot 0.7's ``lerobot-policy-server`` serves a VGDP checkpoint to the Franka.

    python -m lerobot_vgdp.cli.remote_deployment --checkpoint=outputs/franka_vgdp/checkpoints/last/pretrained_model \\
        --deployment=franka_vgdp --fps=30 --listen=tcp/0.0.0.0:7447 --output=franka_vgdp.json
    lerobot-policy-server --config_path=franka_vgdp.json --model.device=cuda

LeRobot's server needs every observation feature spelled out (name, shape, dtype, kind, component names, meaning),
in the exact form the robot presents them at admission; this derives them from the checkpoint's ``config.json``:
the state and action as the Franka's 8 joint/gripper components, each camera image as ``rgb``, and the depth map
as its packed form, which the robot sends with ``--robot.depth_format=packed`` (docs/real_robot.md, section 11).
Any of the file's values can still be overridden on the server's command line (``--model.device=cuda``).
"""

import argparse
from pathlib import Path

PROG = "python -m lerobot_vgdp.cli.remote_deployment"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", required=True, help="The checkpoint folder (pretrained_model) to serve.")
    parser.add_argument("--deployment", required=True, help="Its name; the robot's --inference.deployment.")
    parser.add_argument("--fps", required=True, type=float, help="Control rate; the robot's lerobot-rollout --fps.")
    parser.add_argument("--listen", required=True,
                        help="Zenoh endpoint the server listens on, e.g. tcp/0.0.0.0:7447 (the robot connects to "
                             "tcp/<this host>:7447 with --inference.endpoint).")
    parser.add_argument("--output", required=True, type=Path, help="The JSON file to write.")
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    checkpoint = Path(args.checkpoint)
    if not (checkpoint / "config.json").is_file():
        raise SystemExit(f"{PROG}: no config.json in `{checkpoint}` (expected a pretrained_model folder).")
    from lerobot.configs.policies import PreTrainedConfig

    from lerobot_vgdp.cli import register_plugin
    from lerobot_vgdp.geometry.atomic_io import write_json_atomically
    from lerobot_vgdp.policy.remote_serving import deployment_config

    register_plugin()
    config = PreTrainedConfig.from_pretrained(checkpoint)
    if config.type != "vgdp":
        raise SystemExit(f"{PROG}: `{checkpoint}` holds a `{config.type}` checkpoint, not a vgdp one.")
    write_json_atomically(args.output, deployment_config(config, str(checkpoint.resolve()), deployment=args.deployment,
                                                         fps=args.fps, listen=args.listen))
    print(f"wrote {args.output}: lerobot-policy-server --config_path={args.output}")


if __name__ == "__main__":
    main()
