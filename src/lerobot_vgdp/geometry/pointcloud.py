"""Depth image → metric point cloud in the robot base frame → workspace crop → farthest point sampling.

All functions work on one frame in numpy (the step loops over the batch): back-projection with cached pixel
rays costs < 1 ms per 256x256 frame, and fpsample's bucket FPS (QuickFPS) ≈ 16 ms for 65k → 4096 points
(benchmarks/preprocess.py), ~100x faster than an iterative torch FPS.
"""

import functools

import fpsample
import numpy as np

from lerobot_vgdp.constants import MAX_DEPTH_M, MIN_DEPTH_M
from lerobot_vgdp.geometry.camera import CameraIntrinsics

# QuickFPS bucket height: h=7 is the measured sweet spot for ~10^4-10^5 points; a tree needs 2**h <= M points.
FPS_BUCKET_HEIGHT = 7
# fpsample picks a random start point when none is given; a fixed one makes clouds reproducible (and cacheable).
FPS_START_INDEX = 0


class EmptyPointCloudError(ValueError):
    """No depth pixel survived the validity mask and the workspace crop."""


def cloud_channels(use_color: bool) -> int:
    """Values per point: xyz, and rgb after them when the cloud is coloured."""
    return 6 if use_color else 3


def validate_workspace_bounds(bounds: list[list[float]] | np.ndarray | None) -> np.ndarray | None:
    """``[[xmin, ymin, zmin], [xmax, ymax, zmax]]`` in metres (base frame) → (2, 3) float64 array, or None."""
    if bounds is None:
        return None
    try:
        box = np.asarray(bounds, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"workspace_bounds must be [[xmin,ymin,zmin],[xmax,ymax,zmax]]; got {bounds!r}."
        ) from error
    if box.shape != (2, 3):
        raise ValueError(
            f"workspace_bounds must be [[xmin,ymin,zmin],[xmax,ymax,zmax]] (shape (2, 3)); got shape {box.shape}."
        )
    if not np.isfinite(box).all() or not (box[0] < box[1]).all():
        raise ValueError(
            f"workspace_bounds needs finite values with min < max on every axis; got {box.tolist()}."
        )
    return box


@functools.lru_cache(maxsize=16)
def pixel_rays(intrinsics: CameraIntrinsics) -> np.ndarray:
    """(H*W, 3) float32 rays ((u-cx)/fx, (v-cy)/fy, 1), row-major over pixels: point = z * ray (z-depth)."""
    v, u = np.indices((intrinsics.height, intrinsics.width), dtype=np.float64)
    rays = np.stack(
        [(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, np.ones_like(u)], axis=-1
    )
    rays = rays.reshape(-1, 3).astype(np.float32)
    rays.flags.writeable = False  # shared by every caller through the lru_cache
    return rays


def valid_depth_mask(depth_m: np.ndarray, min_depth_m: float, max_depth_m: float) -> np.ndarray:
    """True where depth is finite and within [min_depth_m, max_depth_m] (0, NaN and inf are invalid)."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(depth_m) & (depth_m >= min_depth_m) & (depth_m <= max_depth_m)


def backproject(depth_m: np.ndarray, intrinsics: CameraIntrinsics, pixel_indices: np.ndarray) -> np.ndarray:
    """Camera-frame (OpenCV) points (M, 3) of the given flat pixel indices of an (H, W) metric z-depth image."""
    _check_resolution(depth_m, intrinsics)
    depth = depth_m.reshape(-1)[pixel_indices].astype(np.float32, copy=False)
    return depth[:, None] * pixel_rays(intrinsics)[pixel_indices]


def transform_points(points: np.ndarray, transform: np.ndarray) -> np.ndarray:
    """Applies a 4x4 rigid transform to (M, 3) points."""
    return (_rotate_columns(transform[:3, :3], points.T) + transform[:3, 3, None]).T.astype(np.float32)


def crop_mask(points: np.ndarray, bounds: np.ndarray | None) -> np.ndarray:
    """True for points (M, 3) inside the axis-aligned box ``bounds`` (2, 3), boundaries included; all True for None."""
    return _crop_mask_columns(np.ascontiguousarray(points.T), bounds)


def _check_resolution(depth_m: np.ndarray, intrinsics: CameraIntrinsics) -> None:
    if depth_m.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(
            f"Depth image is {depth_m.shape[1]}x{depth_m.shape[0]} but the intrinsics are for "
            f"{intrinsics.width}x{intrinsics.height} (W x H); scale them with CameraIntrinsics.scaled_to."
        )


def _rotate_columns(rotation: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """``rotation @ columns`` for (3, M) float32 columns, written out element-wise.

    A (M, 3) @ (3, 3) BLAS call is slow for such thin matrices and, with two BLAS threads on two busy
    cores, 10-20x slower still (measured: 0.7 ms single-threaded vs 11-24 ms under load).
    """
    rotation = rotation.astype(np.float32)
    return np.stack(
        [
            rotation[row, 0] * columns[0] + rotation[row, 1] * columns[1] + rotation[row, 2] * columns[2]
            for row in range(3)
        ]
    )


@functools.lru_cache(maxsize=64)
def _base_frame_rays(intrinsics: CameraIntrinsics, rotation_bytes: bytes) -> np.ndarray:
    """(3, H*W) pixel rays rotated into the base frame; cached per (camera, pose) so a frame costs z * ray + t."""
    rotation = np.frombuffer(rotation_bytes, dtype=np.float64).reshape(3, 3)
    rays = _rotate_columns(rotation, np.ascontiguousarray(pixel_rays(intrinsics).T))
    rays.flags.writeable = False
    return rays


def _crop_mask_columns(columns: np.ndarray, bounds: np.ndarray | None) -> np.ndarray:
    if bounds is None:
        return np.ones(columns.shape[1], dtype=bool)
    # Scalar bounds against one contiguous float32 row at a time: no (M, 3) float64 temporaries.
    inside = (columns[0] >= bounds[0, 0]) & (columns[0] <= bounds[1, 0])
    for axis in (1, 2):
        inside &= (columns[axis] >= bounds[0, axis]) & (columns[axis] <= bounds[1, axis])
    return inside


def farthest_point_indices(points: np.ndarray, num_points: int) -> np.ndarray:
    """Indices of ``num_points`` farthest-point samples of ``points`` (M, D), deterministic.

    With M <= num_points every point is kept and the index list is padded by cycling through them again
    (0, 1, ..., M-1, 0, 1, ...), so the cloud keeps a fixed size without inventing geometry.
    """
    count = len(points)
    if count == 0:
        raise EmptyPointCloudError("Cannot sample points from an empty cloud.")
    if count <= num_points:
        return np.resize(np.arange(count), num_points)
    bucket_height = min(FPS_BUCKET_HEIGHT, int(np.log2(count)))
    indices = fpsample.bucket_fps_kdline_sampling(
        points, num_points, h=bucket_height, start_idx=FPS_START_INDEX
    )
    return indices.astype(np.int64)


def depth_to_pointcloud(
    depth_m: np.ndarray,
    intrinsics: CameraIntrinsics,
    extrinsics: np.ndarray,
    num_points: int,
    *,
    workspace_bounds: np.ndarray | None = None,
    min_depth_m: float = MIN_DEPTH_M,
    max_depth_m: float = MAX_DEPTH_M,
    rgb: np.ndarray | None = None,
    source: str = "depth",
) -> np.ndarray:
    """One (H, W) metric depth frame → (num_points, 3) base-frame xyz, or (num_points, 6) xyz+rgb.

    Args:
        depth_m: (H, W) z-depth in metres; invalid pixels may be 0, NaN, inf or out of range.
        intrinsics: Intrinsics of this very resolution.
        extrinsics: 4x4 OpenCV-camera → base transform (metres), already validated.
        num_points: Size of the returned cloud.
        workspace_bounds: (2, 3) crop box in the base frame, or None for no crop.
        min_depth_m: Nearer pixels are invalid.
        max_depth_m: Farther pixels are invalid.
        rgb: Optional (3, H, W) colours in [0, 1], pixel-aligned with the depth.
        source: Names the input in error messages (the depth key).

    Raises:
        EmptyPointCloudError: No pixel survived; the message names ``source`` and the crop box.
    """
    _check_resolution(depth_m, intrinsics)
    pixel_indices = np.flatnonzero(valid_depth_mask(depth_m, min_depth_m, max_depth_m))
    rays = _base_frame_rays(intrinsics, np.ascontiguousarray(extrinsics[:3, :3], dtype=np.float64).tobytes())
    depth = depth_m.reshape(-1)[pixel_indices].astype(np.float32, copy=False)
    columns = np.take(rays, pixel_indices, axis=1) * depth + extrinsics[:3, 3, None].astype(np.float32)
    inside = _crop_mask_columns(columns, workspace_bounds)
    points, pixel_indices = np.ascontiguousarray(columns[:, inside].T), pixel_indices[inside]
    if len(points) == 0:
        box = (
            "no crop" if workspace_bounds is None else f"crop box {workspace_bounds.tolist()} m (base frame)"
        )
        raise EmptyPointCloudError(
            f"No valid point in {source!r}: no depth pixel in [{min_depth_m}, {max_depth_m}] m landed inside the "
            f"{box}. Check the camera extrinsics, the depth unit and workspace_bounds."
        )
    selected = farthest_point_indices(points, num_points)
    cloud = points[selected]
    if rgb is None:
        return np.ascontiguousarray(cloud, dtype=np.float32)
    if rgb.shape != (3, *depth_m.shape):
        raise ValueError(
            f"RGB image for {source!r} must be (3, {depth_m.shape[0]}, {depth_m.shape[1]}); got {rgb.shape}."
        )
    colours = rgb.reshape(3, -1)[:, pixel_indices[selected]].T
    return np.concatenate([cloud, colours], axis=1).astype(np.float32)
