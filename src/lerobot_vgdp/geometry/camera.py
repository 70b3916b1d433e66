"""Pinhole camera parameters stored in a LeRobotDataset's ``meta/info.json``.

The depth feature's ``info`` holds, beside LeRobot's ``is_depth_map: true`` (the README's data contract)::

    "camera_intrinsics": {"fx": 221.7, "fy": 221.7, "cx": 127.5, "cy": 127.5, "width": 256, "height": 256},
    "camera_extrinsics": [[r00, r01, r02, tx], [r10, r11, r12, ty], [r20, r21, r22, tz], [0, 0, 0, 1]]

``camera_extrinsics`` maps points from the OpenCV camera frame (x right, y down, z forward, metres) to the
robot base frame. Intrinsics refer to the stored depth image's own resolution. Where the camera moves
between episodes, the numeric feature ``observation.<cam>_extrinsics`` (16 floats, row-major 4x4) holds the
per-frame pose and overrides the static one.
"""

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_vgdp.constants import DEPTH_SUFFIX
from lerobot_vgdp.geometry.atomic_io import remove_stale_temp_files, write_json_atomically

INTRINSICS_INFO_KEY = "camera_intrinsics"
EXTRINSICS_INFO_KEY = "camera_extrinsics"
IMAGES_PREFIX = "observation.images."
# Tolerance on R^T R - I: float32 storage and 6-digit JSON round trips stay far below it.
ROTATION_TOLERANCE = 1e-4


class MissingCameraParamsError(ValueError):
    """The dataset's depth feature has no camera intrinsics/extrinsics in ``meta/info.json``."""


def camera_name(depth_key: str) -> str:
    """``"observation.images.front_depth"`` → ``"front"``."""
    if not depth_key.startswith(IMAGES_PREFIX) or not depth_key.endswith(DEPTH_SUFFIX):
        raise ValueError(
            f"Depth key {depth_key!r} does not follow the data contract: expected "
            f"'{IMAGES_PREFIX}<cam>{DEPTH_SUFFIX}', e.g. 'observation.images.front_depth'."
        )
    name = depth_key[len(IMAGES_PREFIX) : -len(DEPTH_SUFFIX)]
    if not name:
        raise ValueError(f"Depth key {depth_key!r} has an empty camera name.")
    return name


def extrinsics_key(depth_key: str) -> str:
    """``"observation.images.front_depth"`` → ``"observation.front_extrinsics"`` (per-frame cam→base pose)."""
    return f"observation.{camera_name(depth_key)}_extrinsics"


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of a depth image, in pixels.

    Args:
        fx: Focal length along the image columns (u).
        fy: Focal length along the image rows (v).
        cx: Principal point column; pixel centres are at integer u, so a centred camera has cx=(W-1)/2.
        cy: Principal point row.
        width: Image width W the parameters refer to.
        height: Image height H the parameters refer to.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self):
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(
                    f"Camera intrinsics '{name}' must be a finite positive number, got {value!r}."
                )
        for name in ("cx", "cy"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"Camera intrinsics '{name}' must be finite, got {getattr(self, name)!r}.")
        for name in ("width", "height"):
            if getattr(self, name) < 1:
                raise ValueError(
                    f"Camera intrinsics '{name}' must be a positive integer, got {getattr(self, name)!r}."
                )

    @classmethod
    def from_dict(cls, params: dict[str, Any]) -> "CameraIntrinsics":
        """Builds intrinsics from ``{"fx","fy","cx","cy","width","height"}``; the error names a missing/bad key."""
        if not isinstance(params, dict):
            raise ValueError(
                "Camera intrinsics must be a dict with keys fx, fy, cx, cy, width, height; "
                f"got {type(params).__name__}."
            )
        values: dict[str, Any] = {}
        for name in ("fx", "fy", "cx", "cy"):
            values[name] = _number(params, name)
        for name in ("width", "height"):
            number = _number(params, name)
            if number != int(number):
                raise ValueError(f"Camera intrinsics '{name}' must be an integer, got {params[name]!r}.")
            values[name] = int(number)
        unknown = sorted(set(params) - set(values))
        if unknown:
            raise ValueError(
                f"Camera intrinsics has unknown keys {unknown}; expected fx, fy, cx, cy, width, height."
            )
        return cls(**values)

    @classmethod
    def from_fovy(cls, fovy_deg: float, width: int, height: int) -> "CameraIntrinsics":
        """MuJoCo's convention: square pixels, vertical field of view, principal point at the image centre."""
        if not 0 < fovy_deg < 180:
            raise ValueError(f"fovy must be in (0, 180) degrees, got {fovy_deg!r}.")
        focal = 0.5 * height / math.tan(math.radians(fovy_deg) / 2)
        return cls(fx=focal, fy=focal, cx=(width - 1) / 2, cy=(height - 1) / 2, width=width, height=height)

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)

    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled_to(self, width: int, height: int) -> "CameraIntrinsics":
        """Intrinsics for the same camera at another resolution (a plain resize of the depth image).

        Pixel centres sit at integer coordinates and a resize maps pixel edges onto pixel edges
        (u' + 0.5 = s (u + 0.5)), so cx' = s (cx + 0.5) - 0.5: a centred cx = (W-1)/2 stays centred.
        """
        if (width, height) == (self.width, self.height):
            return self
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=sx * (self.cx + 0.5) - 0.5,
            cy=sy * (self.cy + 0.5) - 0.5,
            width=width,
            height=height,
        )


def _number(params: dict[str, Any], name: str) -> float:
    if name not in params:
        raise ValueError(
            f"Camera intrinsics is missing the key '{name}'; expected fx, fy, cx, cy, width, height "
            f"(got keys {sorted(params)})."
        )
    value = params[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"Camera intrinsics '{name}' must be a number, got {value!r}.")
    return float(value)


def validate_extrinsics(matrix: Any) -> np.ndarray:
    """Checks a camera→base transform: 4x4 (or 16 row-major values), finite, rigid, last row 0 0 0 1."""
    try:
        transform = np.asarray(matrix, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"Camera extrinsics must be a 4x4 numeric matrix; could not read {matrix!r}: {error}"
        ) from error
    if transform.shape == (16,):
        transform = transform.reshape(4, 4)
    if transform.shape != (4, 4):
        raise ValueError(
            f"Camera extrinsics must be a 4x4 matrix (or 16 row-major values), got shape {transform.shape}."
        )
    if not np.isfinite(transform).all():
        raise ValueError("Camera extrinsics contains NaN or inf values.")
    if not np.allclose(transform[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        raise ValueError(f"Camera extrinsics' last row must be [0, 0, 0, 1], got {transform[3].tolist()}.")
    rotation = transform[:3, :3]
    orthogonality_error = np.abs(rotation.T @ rotation - np.eye(3)).max()
    if orthogonality_error > ROTATION_TOLERANCE:
        raise ValueError(
            "Camera extrinsics' rotation block is not orthonormal (max |R^T R - I| = "
            f"{orthogonality_error:.2e} > {ROTATION_TOLERANCE}); expected a rigid camera→base transform in metres."
        )
    if np.linalg.det(rotation) < 0:
        raise ValueError(
            "Camera extrinsics' rotation block is a reflection (det < 0); expected a proper rotation."
        )
    return transform


def camera_feature_info(intrinsics: CameraIntrinsics, extrinsics: Any) -> dict[str, Any]:
    """The two entries to put into the depth feature's ``info`` (merge them with ``is_depth_map: true``)."""
    return {
        INTRINSICS_INFO_KEY: intrinsics.to_dict(),
        EXTRINSICS_INFO_KEY: validate_extrinsics(extrinsics).tolist(),
    }


def _set_camera_command(depth_key: str) -> str:
    return (
        f"vgdp-set-camera --root DATASET_ROOT --depth-key {depth_key} "
        '--intrinsics \'{"fx": ..., "fy": ..., "cx": ..., "cy": ..., "width": W, "height": H}\' '
        "--extrinsics '[[r00, r01, r02, tx], [r10, r11, r12, ty], [r20, r21, r22, tz], [0, 0, 0, 1]]'"
    )


class CameraResolutionError(ValueError):
    """Depth whose resolution is not the one its intrinsics are for."""


def check_resolution(intrinsics: CameraIntrinsics, width: int, height: int, depth_key: str,
                     allow_resize: bool) -> bool:
    """Intrinsics must be those of the depth image's own resolution; returns True where they must be rescaled.

    A depth image of another size with the same aspect ratio is accepted only with ``allow_resize`` (the
    intrinsics are then rescaled as for a plain resize, ``CameraIntrinsics.scaled_to``); another aspect ratio
    is always an error (a crop, or intrinsics of another camera mode).
    """
    if (width, height) == (intrinsics.width, intrinsics.height):
        return False
    same_aspect = width * intrinsics.height == height * intrinsics.width
    if allow_resize and same_aspect:
        return True
    remedy = (
        "their aspect ratios differ, so no resize makes them agree"
        if not same_aspect
        else "pass --policy.allow_depth_resize=true to rescale the intrinsics as for a plain resize"
    )
    raise CameraResolutionError(
        f"`{depth_key}` is {width}x{height} (W x H) but its camera intrinsics are for "
        f"{intrinsics.width}x{intrinsics.height}: {remedy}. Intrinsics must refer to the stored depth resolution; "
        f"write them with:\n  {_set_camera_command(depth_key)}"
    )


def read_camera_params(features: dict[str, Any], depth_key: str) -> tuple[CameraIntrinsics, np.ndarray]:
    """Reads (intrinsics, 4x4 cam→base extrinsics) from a dataset ``features`` dict (``meta/info.json``)."""
    if depth_key not in features:
        raise KeyError(f"Depth key {depth_key!r} is not a dataset feature; features are {sorted(features)}.")
    info = features[depth_key].get("info") or {}
    missing = [key for key in (INTRINSICS_INFO_KEY, EXTRINSICS_INFO_KEY) if key not in info]
    if missing:
        raise MissingCameraParamsError(
            f"The dataset feature {depth_key!r} has no {' / '.join(missing)} in its 'info' (meta/info.json). "
            f"Add the camera parameters with:\n  {_set_camera_command(depth_key)}\n"
            "or pass them to the policy (camera_intrinsics / camera_extrinsics)."
        )
    try:
        return CameraIntrinsics.from_dict(info[INTRINSICS_INFO_KEY]), validate_extrinsics(info[EXTRINSICS_INFO_KEY])
    except ValueError as error:
        raise ValueError(
            f"The camera parameters of the dataset feature {depth_key!r} (its 'info' in meta/info.json) are unusable: "
            f"{error} Fix them with:\n  {_set_camera_command(depth_key)}"
        ) from error


def write_camera_params(
    dataset_root: str | Path, depth_key: str, intrinsics: CameraIntrinsics, extrinsics: Any
) -> dict[str, Any]:
    """Stores the camera parameters in ``<root>/meta/info.json`` (atomically, first removing the temp files of
    killed earlier writes); returns the written entries."""
    info_path = Path(dataset_root) / "meta" / "info.json"
    if not info_path.is_file():
        raise FileNotFoundError(f"No LeRobotDataset at {dataset_root!s}: {info_path} does not exist.")
    remove_stale_temp_files(info_path)
    with open(info_path) as file:
        dataset_info = json.load(file)
    features = dataset_info.get("features", {})
    if depth_key not in features:
        raise KeyError(
            f"Depth key {depth_key!r} is not a feature of {info_path}; features are {sorted(features)}."
        )
    feature_info = features[depth_key].get("info") or {}
    if not feature_info.get("is_depth_map", False):
        raise ValueError(
            f"Feature {depth_key!r} in {info_path} is not a depth map (info.is_depth_map is not true)."
        )
    if (intrinsics.width, intrinsics.height) != feature_size(features[depth_key]):
        raise ValueError(
            f"Camera intrinsics are for {intrinsics.width}x{intrinsics.height} but {depth_key!r} stores "
            f"{feature_size(features[depth_key])[0]}x{feature_size(features[depth_key])[1]} images (W x H)."
        )
    entries = camera_feature_info(intrinsics, extrinsics)
    features[depth_key]["info"] = {**feature_info, **entries}
    write_json_atomically(info_path, dataset_info)
    return entries


def feature_size(feature: dict[str, Any]) -> tuple[int, int]:
    """(W, H) of an image feature whose shape is (H, W, C) as LeRobot stores it."""
    shape = feature["shape"]
    names = feature.get("names") or []
    if len(shape) == 3 and list(names[:1]) == ["channels"]:
        return int(shape[2]), int(shape[1])
    return int(shape[1]), int(shape[0])


def look_at_extrinsics(eye: Any, target: Any, up: Any = (0.0, 0.0, 1.0)) -> np.ndarray:
    """The 4x4 OpenCV-camera → base transform of a camera at ``eye`` looking at ``target`` (base frame, metres)."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    forward = target - eye
    right = np.cross(forward, up)
    if np.linalg.norm(forward) == 0 or np.linalg.norm(right) == 0:
        raise ValueError(
            f"look_at needs eye != target and a view direction not parallel to up; got {eye}, {target}, {up}."
        )
    forward /= np.linalg.norm(forward)
    right /= np.linalg.norm(right)
    transform = np.eye(4)
    # OpenCV axes: x right, y down (= forward x right), z forward.
    transform[:3, :3] = np.stack([right, np.cross(forward, right), forward], axis=1)
    transform[:3, 3] = eye
    return transform
