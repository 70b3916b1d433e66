"""Packed depth: a uint16 millimetre depth map carried losslessly as a three-channel uint8 image.

LeRobot 0.7's remote inference sends camera features only as ``rgb`` feature specs (HWC, uint8, three channels;
``lerobot/utils/feature_spec.py``), so a ``(H, W, 1)`` uint16 depth map is refused before any request is sent. With
the default ``raw`` image encoding the transport carries uint8 bytes exactly, so the robot packs each depth pixel as

    channel 0: high byte of the depth in mm, channel 1: low byte, channel 2: 255 where there is depth, 0 where not

under the key ``<camera>_depth_packed`` (the Franka's ``--robot.depth_format=packed``), and the policy's
preprocessor step ``vgdp_unpack_depth`` restores the uint16 millimetres before any other step reads them, so the
same checkpoint serves from raw or packed depth. The validity channel repeats what depth 0 already says on purpose:
it makes damage visible. A lossy image codec (``--inference.encoding=jpeg``) mixes the three channels and blurs
them, which leaves validity bytes other than 0 and 255, or depth where the pixel says there is none; such a frame is
refused with :class:`PackedDepthError` naming the key, never turned into a cloud.

A later change of this layout must change :data:`PACKED_DEPTH_SUFFIX` too: the key name is the one thing LeRobot's
admission compares that the robot side controls, so a robot and a server with different layouts then fail at
admission with both names in the message instead of exchanging misread frames.
"""

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch
from lerobot.configs.types import PipelineFeatureType, PolicyFeature
from lerobot.processor import ObservationProcessorStep, ProcessorStepRegistry

from lerobot_vgdp.constants import DEPTH_KEY

PACKED_DEPTH_SUFFIX = "_packed"
PACKED_CHANNELS = 3
VALID, INVALID = 255, 0
# A packed byte that went through LeRobot's image conversion arrives as byte / 255 in float32; anything further than
# this from a whole byte was resampled or normalized on the way.
BYTE_TOLERANCE = 1e-3
MAX_DEPTH_MM = np.iinfo(np.uint16).max


class PackedDepthError(ValueError):
    """A packed depth image that cannot be unpacked exactly; the message names the key."""


def packed_depth_key(depth_key: str) -> str:
    """``observation.images.front_depth`` → ``observation.images.front_depth_packed`` (and camera names alike)."""
    return f"{depth_key}{PACKED_DEPTH_SUFFIX}"


def lerobot_carries_depth_natively() -> bool:
    """Whether LeRobot's remote rollout takes a ``(H, W, 1)`` uint16 depth feature as it is, packing then being
    unneeded. LeRobot 0.7.1 refuses it (``rollout/context.py::_feature_spec``); 0.6.1 has no remote rollout."""
    try:
        from lerobot.rollout.context import _feature_spec
    except ImportError:
        return False
    depth = {"dtype": "video", "shape": (4, 4, 1), "names": ["height", "width", "channels"],
             "info": {"is_depth_map": True}}
    try:
        spec = _feature_spec(DEPTH_KEY, depth, "depth in mm")
    except ValueError:
        return False
    return spec.dtype == "uint16"


def pack_depth(depth_mm: np.ndarray, key: str = "depth") -> np.ndarray:
    """(H, W) or (H, W, 1) integer millimetres → (H, W, 3) uint8: high byte, low byte, validity (255 where > 0)."""
    depth = np.asarray(depth_mm)
    if depth.ndim == 3 and depth.shape[-1] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2 or not np.issubdtype(depth.dtype, np.integer):
        raise PackedDepthError(
            f"`{key}`: packing needs an (H, W) or (H, W, 1) integer depth map in mm, got shape "
            f"{np.shape(depth_mm)} {np.asarray(depth_mm).dtype} (convert metres with depth_to_millimetres first)."
        )
    if depth.size and (depth.min() < 0 or depth.max() > MAX_DEPTH_MM):
        raise PackedDepthError(f"`{key}`: depth must be in [0, {MAX_DEPTH_MM}] mm, got [{depth.min()}, {depth.max()}].")
    depth = depth.astype(np.uint16, copy=False)
    packed = np.empty((*depth.shape, PACKED_CHANNELS), dtype=np.uint8)
    packed[..., 0] = depth >> 8
    packed[..., 1] = depth & 0xFF
    packed[..., 2] = np.where(depth > 0, VALID, INVALID)
    return packed


def unpack_depth(packed: np.ndarray, key: str = "depth") -> np.ndarray:
    """(..., H, W, 3) packed bytes (uint8, or float byte / 255) → (..., H, W) uint16 mm, checked for damage."""
    packed = np.asarray(packed)
    if packed.ndim < 3 or packed.shape[-1] != PACKED_CHANNELS:
        raise PackedDepthError(
            f"`{key}`: a packed depth image has {PACKED_CHANNELS} channels (high byte, low byte, validity), got "
            f"shape {packed.shape}."
        )
    data = _as_bytes(packed, key).astype(np.uint16)
    high, low, valid = data[..., 0], data[..., 1], data[..., 2]
    depth = (high << 8) | low
    if not ((valid == VALID) | (valid == INVALID)).all():
        _refuse(key, "validity bytes other than 0 and 255")
    if np.any((valid == INVALID) & (depth > 0)) or np.any((valid == VALID) & (depth == 0)):
        _refuse(key, "depth where the validity byte says there is none, or none where it says there is")
    return depth


def _as_bytes(packed: np.ndarray, key: str) -> np.ndarray:
    if packed.dtype == np.uint8:
        return packed
    if not np.issubdtype(packed.dtype, np.floating):
        raise PackedDepthError(f"`{key}`: packed depth must be uint8 (or float bytes / 255), got {packed.dtype}.")
    # float32 is exact enough (a byte / 255 * 255 is within 1e-5 of the byte) and twice as fast as float64 here.
    scaled = np.multiply(packed, np.float32(255), dtype=np.float32)
    data = np.rint(scaled)
    error = np.abs(scaled - data, out=scaled)  # NaN and inf fail the comparison below
    if not (error.max(initial=0) <= BYTE_TOLERANCE and data.min(initial=0) >= 0 and data.max(initial=0) <= 255):
        _refuse(key, "values that are no whole bytes / 255 (the image was resized, normalized or re-encoded)")
    return data.astype(np.uint8)


def _refuse(key: str, what: str) -> None:
    raise PackedDepthError(
        f"`{key}` holds {what}: it is not a packed depth image as the robot sent it. Packed depth only survives a "
        "lossless image encoding: keep lerobot-rollout's --inference.encoding=raw (jpeg mixes and blurs the bytes)."
    )


@ProcessorStepRegistry.register(name="vgdp_unpack_depth")
@dataclass
class UnpackDepthStep(ObservationProcessorStep):
    """Replaces ``packed_key`` ((B, 3, H, W) packed bytes) by ``depth_key`` ((B, 1, H, W) int32 mm), exactly.

    An observation without ``packed_key`` passes unchanged (raw depth), so checkpoints carrying this step serve
    both forms. One holding both keys is refused: which one the cloud came from would be a guess.

    Args:
        depth_key: Observation key of the depth map the later steps read.
        packed_key: Observation key of its packed form; None = ``depth_key`` + ``_packed``.
    """

    depth_key: str = DEPTH_KEY
    packed_key: str | None = None

    def __post_init__(self):
        self.packed_key = self.packed_key or packed_depth_key(self.depth_key)

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        if self.packed_key not in observation:
            return observation
        if self.depth_key in observation:
            raise PackedDepthError(
                f"The observation holds both `{self.depth_key}` and its packed form `{self.packed_key}`; send one."
            )
        packed = observation.pop(self.packed_key)
        if not isinstance(packed, torch.Tensor) or packed.ndim < 3 or packed.shape[-3] != PACKED_CHANNELS:
            shape = tuple(packed.shape) if isinstance(packed, torch.Tensor) else type(packed).__name__
            raise PackedDepthError(
                f"`{self.packed_key}` must be a (B, {PACKED_CHANNELS}, H, W) tensor of packed depth bytes, got {shape}."
            )
        channels_last = packed.detach().cpu().movedim(-3, -1).numpy()
        depth = unpack_depth(channels_last, self.packed_key).astype(np.int32)
        observation[self.depth_key] = torch.from_numpy(depth).unsqueeze(-3).to(packed.device)
        return observation

    def get_config(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features
