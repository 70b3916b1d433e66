"""Observations must have the per-frame shapes a checkpoint was trained on (``config.json`` ``input_features``) and
finite values.

A 96×96 camera into a 64×64 checkpoint, or a 7-wide state into an 8-wide one, would otherwise run silently (the
ResNet pools any size) or fail deep inside torch; a NaN in the state, the cloud or a camera pose would give an all-NaN
action, which on a robot goes to the controller. Both checks run twice: as the first step of VGDP's preprocessor
(``vgdp_check_input_shapes``, before normalization, whose statistics would fail first on a wrong state width; there
depth maps are exempt from the finiteness check, as NaN and inf are how depth marks an invalid pixel, the data
contract), and in the policy itself, on every tensor it reads (state, images, depth in metres, the cloud), for
callers that skip the preprocessor. They raise :class:`InputShapeError` naming the key, the expected and the received
shape, or :class:`NonFiniteInputError` naming the key and where the NaN or inf is; :func:`check_finite` is the one
finiteness check of both.
"""

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import torch
from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.processor import ObservationProcessorStep, ProcessorStepRegistry

from lerobot_vgdp.constants import DEPTH_SUFFIX, POINTCLOUD_KEY
from lerobot_vgdp.geometry.camera import extrinsics_key

CHECKED_TYPES = (FeatureType.VISUAL, FeatureType.STATE, FeatureType.ENV)


class InputShapeError(ValueError):
    """An observation whose per-frame shape is not the checkpoint's."""


class NonFiniteInputError(ValueError):
    """An observation (other than a depth map) holding NaN or inf."""


def expected_shapes(features: dict[str, PolicyFeature]) -> dict[str, list[int]]:
    """Per-frame shapes of the inputs worth checking (cameras, depth, state), as plain lists (JSON-ready)."""
    return {key: list(feature.shape) for key, feature in features.items() if feature.type in CHECKED_TYPES}


def check_observation_shapes(observation: dict[str, Any], shapes: dict[str, list[int]]) -> None:
    """Every present key's trailing dimensions must equal its per-frame shape (leading batch/time dims are free)."""
    for key, shape in shapes.items():
        value = observation.get(key)
        if not isinstance(value, torch.Tensor):
            continue
        received = tuple(value.shape[-len(shape):]) if value.ndim >= len(shape) else tuple(value.shape)
        if received != tuple(shape):
            raise InputShapeError(
                f"`{key}`: this checkpoint was trained on shape {tuple(shape)} per frame (input_features in its "
                f"config.json), but received {received} (a tensor of shape {tuple(value.shape)}). Feed "
                "observations of the training resolution and width (e.g. lerobot-eval --env.image_size=...)."
            )


def check_finite(observation: dict[str, Any], keys: Iterable[str]) -> None:
    """Raises :class:`NonFiniteInputError` for the first of ``keys`` present in ``observation`` as a floating-point
    tensor holding NaN or inf, naming the key, the first bad indices and the tensor's shape."""
    for key in keys:
        value = observation.get(key)
        if isinstance(value, torch.Tensor) and value.is_floating_point() and not torch.isfinite(value).all():
            bad = (~torch.isfinite(value)).nonzero()[:3].tolist()
            raise NonFiniteInputError(
                f"`{key}` holds NaN or inf (first at index {bad} of a tensor of shape {tuple(value.shape)}): the "
                "policy refuses it. Check the sensor or the code that fills this observation."
            )


def raw_finite_keys(shapes: dict[str, list[int]]) -> list[str]:
    """What must be finite in a raw observation: every input but the depth maps (whose NaN marks an invalid pixel),
    the per-frame camera pose of each depth map, and a point cloud a caller computed itself."""
    depth_keys = [key for key in shapes if key.endswith(DEPTH_SUFFIX)]
    return ([key for key in shapes if key not in depth_keys] + [extrinsics_key(key) for key in depth_keys]
            + [POINTCLOUD_KEY])


@ProcessorStepRegistry.register(name="vgdp_check_input_shapes")
@dataclass
class CheckInputShapesStep(ObservationProcessorStep):
    """Raises :class:`InputShapeError` for an observation of another shape than the checkpoint's, and
    :class:`NonFiniteInputError` for a non-finite one (:func:`raw_finite_keys`).

    Args:
        shapes: Observation key → per-frame shape (e.g. ``{"observation.state": [8]}``).
    """

    shapes: dict[str, list[int]] = field(default_factory=dict)

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        check_observation_shapes(observation, self.shapes)
        check_finite(observation, raw_finite_keys(self.shapes))
        return observation

    def get_config(self) -> dict[str, Any]:
        return {"shapes": self.shapes}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features
