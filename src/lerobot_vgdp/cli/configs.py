"""The training configs and study presets shipped with the package: list them, or print one's path.

    vgdp-configs list
    vgdp-configs path vgdp_cpu          # e.g. lerobot-train --config_path=$(vgdp-configs path vgdp_cpu) ...
    vgdp-configs path --preset cpu
"""

import argparse

from lerobot_vgdp.configs import study_presets, training_configs


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vgdp-configs", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("list", help="the shipped training configs and study presets, with their paths")
    path = commands.add_parser("path", help="the absolute path of one shipped file")
    path.add_argument("name", help="a training config (e.g. vgdp_cpu) or, with --preset, a study preset (e.g. cpu)")
    path.add_argument("--preset", action="store_true", help="NAME is a study preset")
    return parser


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "list":
        for title, files in (("training configs (lerobot-train --config_path)", training_configs()),
                             ("study presets (vgdp-study --preset)", study_presets())):
            print(f"{title}:")
            for name, file in files.items():
                print(f"  {name:32s} {file}")
        return
    files = study_presets() if args.preset else training_configs()
    if args.name not in files:
        kind = "study preset" if args.preset else "training config"
        parser.error(f"no shipped {kind} {args.name!r}; known: {', '.join(files)}")
    print(files[args.name])


if __name__ == "__main__":
    main()
