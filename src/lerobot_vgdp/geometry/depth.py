"""Depth units, in one place, and the LeRobot processor step ``vgdp_depth_to_metres``.

Conventions: integer depth is always millimetres (what RGB-D cameras deliver and ``lerobot-record`` stores, and
what the ``vgdp_franka`` env hands over); float depth is in the unit it was declared in — LeRobotDataset returns
float millimetres by default, metres with ``--dataset.depth_output_unit=m`` (then train with
``--policy.depth_unit=m``). Every conversion goes through :func:`to_metres` or :func:`depth_to_millimetres`.

``vgdp_depth_to_metres`` rewrites the depth key into float32 metres (invalid pixels — 0, NaN, inf, outside
[min_depth_m, max_depth_m] — set to 0) with the unit it was trained with saved in ``policy_preprocessor.json``;
every variant that reads depth gets it, and only the point-cloud variants get ``vgdp_depth_to_pointcloud`` after it.
"""

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch
from lerobot.configs.types import PipelineFeatureType, PolicyFeature
from lerobot.processor import ObservationProcessorStep, ProcessorStepRegistry

from lerobot_vgdp.constants import MAX_DEPTH_M, MIN_DEPTH_M

DEPTH_UNITS = ("mm", "m")
METRES_PER_UNIT = {"mm": 1e-3, "m": 1.0}
MAX_DEPTH_MM = np.iinfo(np.uint16).max
# Unit sanity thresholds: a tabletop scene in mm has values far above 20; in metres its median is far below 50.
MM_LOOKS_LIKE_METRES_BELOW = 20.0
METRES_LOOK_LIKE_MM_ABOVE = 50.0
# The unit check looks at about this many pixels of a batch, so it stays cheap on (B=64, T=2) batches.
UNIT_CHECK_SAMPLES = 1 << 16


class MissingObservationError(KeyError):
    """An observation lacks a key a step needs; the message names the key and the keys present."""

    def __str__(self) -> str:  # KeyError would print the repr of the message
        return str(self.args[0]) if self.args else ""


def check_depth_unit_name(depth_unit: str) -> None:
    if depth_unit not in DEPTH_UNITS:
        raise ValueError(f"depth_unit must be one of {list(DEPTH_UNITS)}, got {depth_unit!r}.")


def check_depth_unit(frames: np.ndarray, depth_unit: str, key: str) -> None:
    """Catches the classic mix-up of a metres dataset read as mm (or the reverse) with a clear message."""
    if not np.issubdtype(frames.dtype, np.floating):
        return
    stride = max(1, math.ceil(frames.size / UNIT_CHECK_SAMPLES))
    sample = frames.reshape(-1)[::stride]
    sample = sample[np.isfinite(sample) & (sample > 0)]
    if sample.size == 0:
        return
    hint = ("Set --policy.depth_unit and --dataset.depth_output_unit to the same unit (with "
            "--dataset.streaming=true LeRobot 0.6.1 ignores --dataset.depth_output_unit and streams mm: keep both "
            "at mm).")
    if depth_unit == "mm" and sample.max() < MM_LOOKS_LIKE_METRES_BELOW:
        raise ValueError(
            f"{key!r} is declared in mm (depth_unit='mm') but its largest value is {sample.max():.3f}: it looks "
            f"like metres. {hint}"
        )
    if depth_unit == "m" and np.median(sample) > METRES_LOOK_LIKE_MM_ABOVE:
        raise ValueError(
            f"{key!r} is declared in metres (depth_unit='m') but its median is {np.median(sample):.1f}: it looks "
            f"like mm. {hint}"
        )


def to_metres(frames: np.ndarray, depth_unit: str, min_depth_m: float, max_depth_m: float) -> np.ndarray:
    """Float32 metres (integer input is mm, float input ``depth_unit``), invalid pixels set to 0."""
    is_float = np.issubdtype(frames.dtype, np.floating)
    scale = np.float32(METRES_PER_UNIT[depth_unit if is_float else "mm"])
    metres = np.multiply(frames, scale, dtype=np.float32)
    # NaN fails both comparisons and inf fails the upper one, so no separate isfinite pass is needed.
    metres[~((metres >= min_depth_m) & (metres <= max_depth_m))] = 0.0
    return metres


def depth_to_millimetres(depth: np.ndarray, metres_per_unit: float) -> np.ndarray:
    """Raw depth (any shape and unit, ``metres_per_unit`` per count) as uint16 mm of the same shape.

    Non-finite, non-positive and unrepresentable (> 65.535 m) depths become 0, LeRobot's "no depth".
    """
    if not (np.isfinite(metres_per_unit) and metres_per_unit > 0):
        raise ValueError(f"Depth scale must be a positive number of metres per unit, got {metres_per_unit!r}.")
    millimetres = np.asarray(depth, dtype=np.float64) * (metres_per_unit / METRES_PER_UNIT["mm"])
    valid = np.isfinite(millimetres) & (millimetres > 0) & (millimetres <= MAX_DEPTH_MM)
    return np.where(valid, np.rint(np.where(valid, millimetres, 0.0)), 0.0).astype(np.uint16)


def depth_tensor(observation: dict[str, Any], key: str, step: str) -> torch.Tensor:
    """The (B, 1, H, W) or (B, T, 1, H, W) depth tensor under ``key``, with errors naming what is wrong."""
    if key not in observation:
        raise MissingObservationError(
            f"{step}: observation has no depth key {key!r}; keys present: {sorted(observation)}. Set the step's "
            "depth_key to the dataset's depth feature."
        )
    depth = observation[key]
    if not isinstance(depth, torch.Tensor):
        raise TypeError(f"{key!r} must be a torch.Tensor, got {type(depth).__name__}.")
    if depth.ndim not in (4, 5) or depth.shape[-3] != 1:
        raise ValueError(f"{key!r} must have shape (B, 1, H, W) or (B, T, 1, H, W); got {tuple(depth.shape)}.")
    if depth.dtype == torch.bool or depth.is_complex():
        raise TypeError(f"{key!r} must be an integer (mm) or float tensor, got {depth.dtype}.")
    return depth


def depth_frames(depth: torch.Tensor) -> np.ndarray:
    """(F, H, W) numpy view of a depth tensor, for the numpy code paths (bfloat16 widened first)."""
    frames = depth.detach().reshape(-1, *depth.shape[-2:])
    return (frames.float() if frames.dtype == torch.bfloat16 else frames).cpu().numpy()


@ProcessorStepRegistry.register(name="vgdp_depth_to_metres")
@dataclass
class DepthToMetresStep(ObservationProcessorStep):
    """Rewrites ``depth_key`` as float32 metres, invalid pixels 0 (see the module docstring).

    Args:
        depth_key: Observation key of the depth image.
        depth_unit: Unit of float depth tensors, "mm" or "m"; integer depth is always mm.
        min_depth_m, max_depth_m: Depth outside this range is invalid.
    """

    depth_key: str = "observation.images.front_depth"
    depth_unit: str = "mm"
    min_depth_m: float = MIN_DEPTH_M
    max_depth_m: float = MAX_DEPTH_M

    def __post_init__(self):
        check_depth_unit_name(self.depth_unit)
        if not 0 <= self.min_depth_m < self.max_depth_m:
            raise ValueError(
                f"Need 0 <= min_depth_m < max_depth_m, got min_depth_m={self.min_depth_m}, "
                f"max_depth_m={self.max_depth_m}."
            )

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        depth = depth_tensor(observation, self.depth_key, "DepthToMetresStep")
        frames = depth_frames(depth)
        check_depth_unit(frames, self.depth_unit, self.depth_key)
        metres = to_metres(frames, self.depth_unit, self.min_depth_m, self.max_depth_m)
        observation[self.depth_key] = torch.from_numpy(metres).reshape(depth.shape).to(depth.device)
        return observation

    def get_config(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features
