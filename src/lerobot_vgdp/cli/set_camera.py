"""``vgdp-set-camera``: store a depth camera's intrinsics and extrinsics in an existing LeRobotDataset.

Examples::

    vgdp-set-camera --root ~/data/pick_cube --depth-key observation.images.front_depth \\
        --intrinsics '{"fx": 385.2, "fy": 385.2, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}' \\
        --extrinsics '[[0, -1, 0, 0.5], [-0.6, 0, -0.8, 0.3], [0.8, 0, -0.6, 0.6], [0, 0, 0, 1]]'

    vgdp-set-camera --root ~/data/sim --fovy 45 --width 256 --height 256 --extrinsics-file T_base_cam.json

The extrinsics map OpenCV camera coordinates (x right, y down, z forward, metres) to the robot base frame.
``meta/info.json`` is rewritten atomically; everything else in it is kept. Values that are valid but cannot be a
real tabletop camera are refused unless ``--force`` is given: a principal point outside the image (intrinsics of
another resolution, or cx/cy swapped with fx/fy) and a camera farther than ``MAX_CAMERA_DISTANCE_M`` from the base
(a translation in mm instead of metres).
"""

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_vgdp.geometry.camera import CameraIntrinsics, validate_extrinsics, write_camera_params

# A camera of a tabletop robot stands within a room's reach of its base (m); 1.5 km is a translation in mm.
MAX_CAMERA_DISTANCE_M = 10.0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vgdp-set-camera",
        description="Write camera intrinsics/extrinsics into a LeRobotDataset's meta/info.json (depth feature info).",
    )
    parser.add_argument(
        "--root", required=True, type=Path, help="Dataset root (the folder holding meta/info.json)."
    )
    parser.add_argument(
        "--depth-key", default="observation.images.front_depth", help="The depth feature to annotate."
    )
    intrinsics = parser.add_mutually_exclusive_group(required=True)
    intrinsics.add_argument(
        "--intrinsics", help='JSON: {"fx", "fy", "cx", "cy", "width", "height"} in pixels.'
    )
    intrinsics.add_argument("--intrinsics-file", type=Path, help="A JSON file holding the intrinsics dict.")
    intrinsics.add_argument(
        "--fovy", type=float, help="Vertical field of view in degrees (MuJoCo convention)."
    )
    parser.add_argument("--width", type=int, help="Image width, with --fovy.")
    parser.add_argument("--height", type=int, help="Image height, with --fovy.")
    extrinsics = parser.add_mutually_exclusive_group(required=True)
    extrinsics.add_argument(
        "--extrinsics", help="JSON 4x4 camera→base transform (metres), rows [[...],...,[0,0,0,1]]."
    )
    extrinsics.add_argument("--extrinsics-file", type=Path, help="A JSON file holding the 4x4 transform.")
    parser.add_argument(
        "--force", action="store_true",
        help=f"Store a principal point outside the image or a camera over {MAX_CAMERA_DISTANCE_M:g} m from the base.",
    )
    return parser


def _load_json(text: str | None, path: Path | None, argument: str) -> Any:
    source = f"--{argument}-file {path}" if path is not None else f"--{argument}"
    try:
        return json.loads(path.read_text() if path is not None else text)
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"{source}: could not read JSON ({error}).") from error


def _intrinsics(args: argparse.Namespace) -> CameraIntrinsics:
    if args.fovy is not None:
        if args.width is None or args.height is None:
            raise ValueError("--fovy needs --width and --height (the stored depth image's size).")
        return CameraIntrinsics.from_fovy(args.fovy, args.width, args.height)
    if args.width is not None or args.height is not None:
        raise ValueError("--width/--height only go with --fovy; put width/height into the intrinsics JSON.")
    return CameraIntrinsics.from_dict(_load_json(args.intrinsics, args.intrinsics_file, "intrinsics"))


def implausible_camera(intrinsics: CameraIntrinsics, extrinsics: Any) -> list[str]:
    """What about valid camera parameters cannot be a real tabletop camera (empty: nothing)."""
    problems = [
        f"the principal point {name}={value:g} is outside the image (expected 0 to {size}, the image's {side})"
        for name, value, size, side in (("cx", intrinsics.cx, intrinsics.width, "width"),
                                        ("cy", intrinsics.cy, intrinsics.height, "height"))
        if not 0 <= value <= size
    ]
    distance = float(np.linalg.norm(validate_extrinsics(extrinsics)[:3, 3]))
    if distance > MAX_CAMERA_DISTANCE_M:
        problems.append(f"the camera is {distance:g} m from the robot base (expected at most "
                        f"{MAX_CAMERA_DISTANCE_M:g} m; a translation in mm instead of metres?)")
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        intrinsics = _intrinsics(args)
        extrinsics = _load_json(args.extrinsics, args.extrinsics_file, "extrinsics")
        problems = [] if args.force else implausible_camera(intrinsics, extrinsics)
        if problems:
            raise ValueError(f"{'; '.join(problems)}. Check the values, or pass --force to store them anyway.")
        written = write_camera_params(args.root, args.depth_key, intrinsics, extrinsics)
    except (ValueError, KeyError, FileNotFoundError) as error:
        message = error.args[0] if isinstance(error, KeyError) else error
        parser.exit(2, f"vgdp-set-camera: error: {message}\n")
    print(f"Wrote to {args.root / 'meta' / 'info.json'} -> features[{args.depth_key!r}]['info']:")
    print(json.dumps(written, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
