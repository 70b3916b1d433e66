"""The LeRobot processor step ``vgdp_depth_to_pointcloud``: depth → base-frame cloud → crop → FPS.

It is saved in ``policy_preprocessor.json`` with all its parameters (``get_config``), so training,
``lerobot-eval`` and the robot rollout compute exactly the same cloud. Place it before the normalizer:
it reads raw depth (mm or m) and raw RGB in [0, 1].

Dataset batches (their complementary data carries LeRobot's ``index``) are cached on disk and in memory
(see ``cache.py``), so after the first epoch a frame costs a hash and a lookup. Online frames (env, robot)
are never cached: they do not repeat.
"""

import logging
import math
from dataclasses import dataclass, field, fields
from typing import Any

import fpsample
import numpy as np
import torch
from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.processor import ObservationProcessorStep, ProcessorStepRegistry, TransitionKey

from lerobot_vgdp.constants import MAX_DEPTH_M, MIN_DEPTH_M
from lerobot_vgdp.geometry.cache import PointCloudCache, frame_digest
from lerobot_vgdp.geometry.camera import CameraIntrinsics, check_resolution, extrinsics_key, validate_extrinsics
from lerobot_vgdp.geometry.depth import (
    MissingObservationError,
    check_depth_unit,
    check_depth_unit_name,
    depth_frames,
    depth_tensor,
    to_metres,
)
from lerobot_vgdp.geometry.pointcloud import (
    FPS_BUCKET_HEIGHT,
    FPS_START_INDEX,
    EmptyPointCloudError,
    cloud_channels,
    depth_to_pointcloud,
    validate_workspace_bounds,
)

STEP_REGISTRY_NAME = "vgdp_depth_to_pointcloud"


@ProcessorStepRegistry.register(name=STEP_REGISTRY_NAME)
@dataclass
class DepthToPointCloudStep(ObservationProcessorStep):
    """Turns a depth image into an (N, 3) or (N, 6) point cloud in the robot base frame.

    Input depth is (B, 1, H, W) or (B, T, 1, H, W), integer (always mm) or float (``depth_unit``). Outputs:
    ``output_key`` (B, [T], N, 3|6) float32, ``valid_key`` (B, [T]) bool, and the depth under ``depth_key``
    replaced by float32 metres with invalid pixels set to 0. Depth of another resolution than the intrinsics
    is an error, unless ``allow_resize`` and the aspect ratio is the same: then the intrinsics are rescaled as
    for a resize (fx by W'/W, fy by H'/H, the principal point so that a centred one stays centred; see
    ``CameraIntrinsics.scaled_to``), logged once. A cropped depth image is not detectable and needs its own
    intrinsics.

    Args:
        depth_key: Observation key of the depth image.
        camera_intrinsics: {"fx","fy","cx","cy","width","height"} of the stored depth resolution.
        camera_extrinsics: 4x4 OpenCV-camera → robot-base transform (metres). A per-frame
            ``observation.<cam>_extrinsics`` (16 row-major values) overrides it.
        workspace_bounds: [[xmin, ymin, zmin], [xmax, ymax, zmax]] crop box in metres, base frame; None = no crop.
        num_points: Points per cloud after farthest point sampling (fewer survivors are repeated).
        depth_unit: Unit of float depth tensors, "mm" or "m"; integer depth is always mm.
        min_depth_m: Nearer pixels are invalid.
        max_depth_m: Farther pixels are invalid.
        use_color: Append rgb in [0, 1] from ``rgb_key`` (pixel-aligned with the depth) → (N, 6).
        rgb_key: Observation key of the aligned RGB image; required when ``use_color``.
        output_key: Where the cloud is written.
        valid_key: Where the per-frame validity flag is written (False where no point survived).
        use_cache: Cache the clouds of dataset frames (``$VGDP_CACHE_DIR`` or ~/.cache/lerobot_vgdp/pointclouds).
        allow_resize: Accept depth of another resolution with the intrinsics' aspect ratio (see above).
    """

    depth_key: str = "observation.images.front_depth"
    camera_intrinsics: dict[str, float] | None = None
    camera_extrinsics: list[list[float]] | None = None
    workspace_bounds: list[list[float]] | None = None
    num_points: int = 4096
    depth_unit: str = "mm"
    min_depth_m: float = MIN_DEPTH_M
    max_depth_m: float = MAX_DEPTH_M
    use_color: bool = False
    rgb_key: str | None = None
    output_key: str = "observation.pointcloud"
    valid_key: str = "observation.pointcloud_is_valid"
    use_cache: bool = True
    allow_resize: bool = False

    _cache: PointCloudCache | None = field(default=None, init=False, repr=False, compare=False)
    _reported_resize: bool = field(default=False, init=False, repr=False, compare=False)

    def __post_init__(self):
        check_depth_unit_name(self.depth_unit)
        if isinstance(self.num_points, bool) or not isinstance(self.num_points, int) or self.num_points < 1:
            raise ValueError(f"num_points must be a positive integer, got {self.num_points!r}.")
        if not 0 <= self.min_depth_m < self.max_depth_m:
            raise ValueError(
                f"Need 0 <= min_depth_m < max_depth_m, got min_depth_m={self.min_depth_m}, "
                f"max_depth_m={self.max_depth_m}."
            )
        if self.use_color and not self.rgb_key:
            raise ValueError(
                "use_color=True needs rgb_key (the observation key of the depth camera's RGB image)."
            )
        # Normalized to plain lists/dicts so that get_config() is JSON-serializable whatever was passed in.
        self._intrinsics = (
            None if self.camera_intrinsics is None else CameraIntrinsics.from_dict(self.camera_intrinsics)
        )
        self.camera_intrinsics = None if self._intrinsics is None else self._intrinsics.to_dict()
        self._extrinsics = (
            None if self.camera_extrinsics is None else validate_extrinsics(self.camera_extrinsics)
        )
        self.camera_extrinsics = None if self._extrinsics is None else self._extrinsics.tolist()
        self._bounds = validate_workspace_bounds(self.workspace_bounds)
        self.workspace_bounds = None if self._bounds is None else self._bounds.tolist()
        self._extrinsics_key = extrinsics_key(self.depth_key)

    def get_config(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.init}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        channels = cloud_channels(self.use_color)
        observation_features = dict(features.get(PipelineFeatureType.OBSERVATION, {}))
        observation_features[self.output_key] = PolicyFeature(
            type=FeatureType.STATE, shape=(self.num_points, channels)
        )
        return {**features, PipelineFeatureType.OBSERVATION: observation_features}

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        depth = depth_tensor(observation, self.depth_key, "DepthToPointCloudStep")
        leading, (height, width) = depth.shape[:-3], depth.shape[-2:]
        # Everything runs in numpy on the CPU: the clouds are computed there anyway, and torch's CPU kernels
        # for these element-wise masks were 4x slower (measured 257 vs 63 ms for a (64, 2) batch of 256x256).
        raw = depth_frames(depth)
        check_depth_unit(raw, self.depth_unit, self.depth_key)
        metres = to_metres(raw, self.depth_unit, self.min_depth_m, self.max_depth_m)
        extrinsics = self._frame_extrinsics(observation, leading)
        rgb = self._rgb_frames(observation, leading, height, width)
        clouds, is_valid = self._clouds(raw, metres, extrinsics, rgb, leading)
        observation[self.output_key] = (
            torch.from_numpy(clouds).reshape(*leading, *clouds.shape[1:]).to(depth.device)
        )
        observation[self.valid_key] = torch.from_numpy(is_valid).reshape(leading).to(depth.device)
        observation[self.depth_key] = torch.from_numpy(metres).reshape(depth.shape).to(depth.device)
        return observation

    def _frame_extrinsics(self, observation: dict[str, Any], leading: torch.Size) -> np.ndarray:
        """(F, 4, 4) float64 cam→base transforms: the per-frame feature where present, else the static one.

        The per-frame pose may come without the time axis, (B, 16) for (B, T, 1, H, W) depth (a dataset read
        with delta timestamps on the depth only): the pose is per episode, so it is repeated over T.
        """
        num_frames = math.prod(leading)
        if self._extrinsics_key in observation:
            per_frame = torch.as_tensor(observation[self._extrinsics_key]).detach().cpu().to(torch.float64)
            if per_frame.shape[-2:] == (4, 4):
                per_frame = per_frame.flatten(-2)
            if per_frame.shape == leading[:1] + (16,) and len(leading) == 2:
                per_frame = per_frame[:, None].expand(*leading, 16)
            if per_frame.shape != torch.Size((*leading, 16)):
                raise ValueError(
                    f"{self._extrinsics_key!r} must have shape {(*leading, 16)} (row-major 4x4 cam→base per "
                    f"frame) to match {self.depth_key!r}; got {tuple(observation[self._extrinsics_key].shape)}."
                )
            return per_frame.numpy().reshape(num_frames, 4, 4)
        if self._extrinsics is None:
            raise ValueError(
                f"DepthToPointCloudStep has no camera_extrinsics for {self.depth_key!r} and the observation has "
                f"no per-frame {self._extrinsics_key!r}. Store them in the dataset with vgdp-set-camera."
            )
        return np.broadcast_to(self._extrinsics, (num_frames, 4, 4))

    def _rgb_frames(
        self, observation: dict[str, Any], leading: torch.Size, height: int, width: int
    ) -> np.ndarray | None:
        if not self.use_color:
            return None
        if self.rgb_key not in observation:
            raise MissingObservationError(
                f"DepthToPointCloudStep(use_color=True): observation has no rgb key {self.rgb_key!r}; keys present: "
                f"{sorted(observation)}."
            )
        rgb = observation[self.rgb_key]
        if not isinstance(rgb, torch.Tensor) or rgb.shape != torch.Size((*leading, 3, height, width)):
            shape = tuple(rgb.shape) if isinstance(rgb, torch.Tensor) else type(rgb).__name__
            raise ValueError(
                f"{self.rgb_key!r} must be a tensor of shape {(*leading, 3, height, width)} pixel-aligned with "
                f"{self.depth_key!r}; got {shape}."
            )
        rgb = rgb.detach().cpu()
        rgb = rgb.float() / 255.0 if rgb.dtype == torch.uint8 else rgb.float()
        return rgb.numpy().reshape(-1, 3, height, width)

    def _clouds(
        self,
        raw: np.ndarray,
        metres: np.ndarray,
        extrinsics: np.ndarray,
        rgb: np.ndarray | None,
        leading: torch.Size,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(F, N, C) clouds and (F,) validity; dataset frames go through the cache and raise when empty."""
        if self._intrinsics is None:
            raise ValueError(
                f"DepthToPointCloudStep has no camera_intrinsics for {self.depth_key!r}. Store them in the "
                "dataset with vgdp-set-camera (the policy reads them from meta/info.json) or pass camera_intrinsics."
            )
        height, width = raw.shape[-2:]
        if check_resolution(self._intrinsics, width, height, self.depth_key, self.allow_resize):
            self._report_resize(width, height)
        intrinsics = self._intrinsics.scaled_to(width=width, height=height)
        dataset_indices = self._dataset_indices()
        cache = self._frame_cache() if dataset_indices is not None else None
        steps_per_item = math.prod(leading[1:])
        clouds = np.zeros((len(raw), self.num_points, cloud_channels(self.use_color)), dtype=np.float32)
        is_valid = np.ones(len(raw), dtype=bool)
        for frame in range(len(raw)):
            frame_rgb = None if rgb is None else rgb[frame]
            key = None if cache is None else frame_digest(raw[frame], extrinsics[frame], frame_rgb)
            cloud = None if cache is None else cache.get(key)
            if cloud is not None:
                clouds[frame] = cloud
                continue
            try:
                clouds[frame] = self._compute(metres[frame], intrinsics, extrinsics[frame], frame_rgb)
            except EmptyPointCloudError as error:
                if dataset_indices is None:  # online: the policy drops the geometry branch for this frame
                    is_valid[frame] = False
                    continue
                item, step = divmod(frame, steps_per_item)
                raise EmptyPointCloudError(
                    f"{error} (dataset frame index {dataset_indices[item]}, observation step {step} of "
                    f"{steps_per_item}). Fix the crop box or the camera parameters."
                ) from error
            if cache is not None:
                cache.put(key, clouds[frame].copy())
        return clouds, is_valid

    def _report_resize(self, width: int, height: int) -> None:
        if not self._reported_resize:
            self._reported_resize = True
            logging.warning(
                "%s is %dx%d, its intrinsics are for %dx%d: rescaling them (allow_resize=True; reported once).",
                self.depth_key, width, height, self._intrinsics.width, self._intrinsics.height,
            )

    def _compute(
        self,
        depth_m: np.ndarray,
        intrinsics: CameraIntrinsics,
        extrinsics: np.ndarray,
        rgb: np.ndarray | None,
    ) -> np.ndarray:
        try:
            transform = validate_extrinsics(extrinsics)
        except ValueError as error:
            raise ValueError(f"Bad per-frame extrinsics for {self.depth_key!r}: {error}") from error
        return depth_to_pointcloud(
            depth_m,
            intrinsics,
            transform,
            self.num_points,
            workspace_bounds=self._bounds,
            min_depth_m=self.min_depth_m,
            max_depth_m=self.max_depth_m,
            rgb=rgb,
            source=self.depth_key,
        )

    def _dataset_indices(self) -> list[int] | None:
        """LeRobot's per-item dataset ``index`` when this transition is a dataset batch, else None (online)."""
        complementary = self.transition.get(TransitionKey.COMPLEMENTARY_DATA) or {}
        if "index" not in complementary:
            return None
        return torch.as_tensor(complementary["index"]).reshape(-1).tolist()

    def _frame_cache(self) -> PointCloudCache | None:
        if not self.use_cache:
            return None
        if self._cache is None:
            cloud_shape = (self.num_points, cloud_channels(self.use_color))
            self._cache = PointCloudCache(self._cache_parameters(), cloud_shape, bounds=self._bounds)
        return self._cache

    def _cache_parameters(self) -> dict[str, Any]:
        """Everything that changes a cloud except the frame content (which the frame digest covers)."""
        return {
            "camera_intrinsics": self.camera_intrinsics,
            "workspace_bounds": self.workspace_bounds,
            "num_points": self.num_points,
            "depth_unit": self.depth_unit,
            "min_depth_m": self.min_depth_m,
            "max_depth_m": self.max_depth_m,
            "use_color": self.use_color,
            "fps": f"fpsample-{fpsample.__version__}-h{FPS_BUCKET_HEIGHT}-start{FPS_START_INDEX}",
        }
