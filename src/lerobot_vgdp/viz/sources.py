"""What vgdp-viz shows, frame by frame: dataset episodes (optionally with a checkpoint) and live simulator steps.

The cloud always comes out of a whole VGDP preprocessor, never a re-implementation: the checkpoint's saved one
(``policy_preprocessor.json``) where a checkpoint is given, else the one ``make_vgdp_pre_post_processors`` builds
for the dataset's (or the env's) camera parameters and crop box, the pipeline a training on that dataset would
save. Only observation keys are fed to it, so dataset frames skip the on-disk cloud cache (the viewer must show
what the step computes now, and must not fill a user's cache) and an empty crop gives an invalid frame instead of
an error.
"""

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.utils.constants import ACTION, OBS_STATE
from lerobot.utils.feature_utils import dataset_to_policy_features
from torch.utils.data import default_collate

from lerobot_vgdp.constants import DEPTH_SUFFIX
from lerobot_vgdp.geometry.camera import CameraIntrinsics, extrinsics_key
from lerobot_vgdp.geometry.processor_step import DepthToPointCloudStep
from lerobot_vgdp.policy.configuration_vgdp import VGDPConfig
from lerobot_vgdp.policy.offline import Checkpoint
from lerobot_vgdp.policy.processor_vgdp import make_vgdp_pre_post_processors
from lerobot_vgdp.policy.reliance import measure_reliance


@dataclass(frozen=True)
class Scene:
    """What stays fixed over a recording: the cloud step's camera model and crop box.

    Args:
        name: Recording name (dataset and episode, or env task).
        depth_key: Depth key the cloud is made from.
        intrinsics: The cloud step's camera intrinsics (for the stored depth resolution).
        workspace_bounds: (2, 3) crop box [min, max] in the base frame (metres), None when the step has none.
    """

    name: str
    depth_key: str
    intrinsics: CameraIntrinsics
    workspace_bounds: np.ndarray | None


@dataclass
class VizFrame:
    """One frame as VGDP sees it.

    Args:
        index: Frame index in the episode (or env step).
        timestamp: Seconds from the episode start.
        depth_m: (H, W) float32 depth in metres as the preprocessor leaves it (invalid pixels 0).
        cloud: (N, 3) or (N, 6) base-frame cloud, exactly the preprocessor's ``observation.pointcloud``.
        cloud_valid: False where no point survived the crop (the policy then drops its geometry branch).
        extrinsics: (4, 4) OpenCV-camera → base transform the step used for this frame.
        rgb: (H, W, 3) uint8 image of the same camera, if the observation has one.
        state, action: Robot state and the demonstrated (dataset) or executed (live) action.
        predicted_chunk: (steps, A) executed part of the checkpoint's action chunk, in dataset units.
        reliance: RMS change of the normalized chunk when "rgb" / "geometry" is replaced by its absent token,
            with "noise" (another diffusion draw) for scale; empty without a checkpoint.
    """

    index: int
    timestamp: float
    depth_m: np.ndarray
    cloud: np.ndarray
    cloud_valid: bool
    extrinsics: np.ndarray
    rgb: np.ndarray | None = None
    state: np.ndarray | None = None
    action: np.ndarray | None = None
    predicted_chunk: np.ndarray | None = None
    reliance: dict[str, float] = field(default_factory=dict)


def cloud_step(preprocessor: Any, source: str) -> DepthToPointCloudStep:
    """The point-cloud step of a preprocessor; ``source`` names the pipeline in the error."""
    for step in getattr(preprocessor, "steps", []):
        if isinstance(step, DepthToPointCloudStep):
            return step
    names = [type(step).__name__ for step in getattr(preprocessor, "steps", [])]
    raise ValueError(
        f"{source} has no {DepthToPointCloudStep.__name__} (its steps: {names}); vgdp-viz needs a checkpoint of a "
        "variant that reads the point cloud (encoder 'vgdp' or 'pointcloud')."
    )


def scene_of(step: DepthToPointCloudStep, name: str) -> Scene:
    bounds = None if step.workspace_bounds is None else np.asarray(step.workspace_bounds, dtype=np.float64)
    return Scene(name, step.depth_key, CameraIntrinsics.from_dict(step.camera_intrinsics), bounds)


def default_preprocessor(features: dict[str, PolicyFeature], num_points: int, depth_unit: str,
                         dataset_features: dict[str, dict] | None = None, **overrides: Any) -> Any:
    """The preprocessor a fresh VGDP training on these features would save (without normalization stats).

    ``dataset_features`` (``meta/info.json``) supplies the camera parameters and crop box the way training reads
    them (``VGDPConfig.set_dataset_feature_metadata``); ``overrides`` set config fields (env camera, depth key).
    """
    config = VGDPConfig(device="cpu", num_points=num_points, depth_unit=depth_unit, **overrides)
    config.input_features = {k: ft for k, ft in features.items() if ft.type is not FeatureType.ACTION}
    config.output_features = {k: ft for k, ft in features.items() if ft.type is FeatureType.ACTION}
    if dataset_features is not None:
        config.set_dataset_feature_metadata(dataset_features)
    return make_vgdp_pre_post_processors(config)[0]


def _current(value: Any, frame_ndim: int) -> torch.Tensor:
    """The current frame of a ([B], [T], ...) tensor, down to ``frame_ndim`` dimensions.

    The batch holds one item, and the current frame is the last of an observation window.
    """
    tensor = torch.as_tensor(value).detach().cpu()
    while tensor.ndim > frame_ndim:
        tensor = tensor[-1]
    return tensor


def _rgb_image(value: Any) -> np.ndarray:
    image = _current(value, 3)
    if image.dtype != torch.uint8:  # LeRobot's float images are in [0, 1]
        image = (image.float().clamp(0, 1) * 255).round().to(torch.uint8)
    return image.permute(1, 2, 0).numpy()


def frame_view(raw: dict[str, Any], processed: dict[str, Any], step: DepthToPointCloudStep,
               index: int, timestamp: float) -> VizFrame:
    """A VizFrame from an observation before (``raw``) and after (``processed``) the preprocessor."""
    ext_key = extrinsics_key(step.depth_key)
    if ext_key in raw:  # a per-frame pose overrides the step's static one, as in the step itself
        extrinsics = _current(raw[ext_key], 1).double().numpy().reshape(4, 4)
    else:
        extrinsics = np.asarray(step.camera_extrinsics, dtype=np.float64)
    rgb_key = step.depth_key.removesuffix(DEPTH_SUFFIX)  # the same camera's image, by the data contract
    return VizFrame(
        index=index, timestamp=timestamp,
        depth_m=_current(processed[step.depth_key], 3)[0].float().numpy(),
        cloud=_current(processed[step.output_key], 2).float().numpy(),
        cloud_valid=bool(_current(processed[step.valid_key], 0)),
        extrinsics=extrinsics,
        rgb=_rgb_image(raw[rgb_key]) if rgb_key in raw else None,
        state=_current(raw[OBS_STATE], 1).numpy() if OBS_STATE in raw else None,
    )


def policy_outputs(checkpoint: Checkpoint, window: dict[str, torch.Tensor], seed: int) -> tuple[np.ndarray, dict]:
    """The executed chunk (dataset units) and the per-frame reliance of a checkpoint on a (1, T, ...) window."""
    torch.manual_seed(seed)
    chunk = checkpoint.postprocessor(checkpoint.policy.predict_action_chunk(dict(window)))
    return chunk[0].numpy(), reliance_values(checkpoint, window, seed)


def reliance_values(checkpoint: Checkpoint, window: dict[str, torch.Tensor], seed: int) -> dict[str, float]:
    """Reliance on one frame, only for branches removed by their absent token.

    The other removal (a branch's mean feature over the batch) is no removal at all on a single frame.
    """
    reliance = measure_reliance(checkpoint.policy, window, seed)
    values = {b: getattr(reliance, b) for b in ("rgb", "geometry") if reliance.removal.get(b) == "absent_token"}
    return {**values, "noise": reliance.noise}


def open_episode(repo_id: str, root: Path | None, episode_index: int,
                 checkpoint: Checkpoint | None) -> LeRobotDataset:
    """One episode of the dataset; with a checkpoint, each item is its observation window as in training."""
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    if not 0 <= episode_index < meta.total_episodes:
        raise ValueError(
            f"--episode-index {episode_index} is out of range: {meta.root} has {meta.total_episodes} episode(s), "
            f"indices 0..{meta.total_episodes - 1}."
        )
    if not meta.depth_keys:
        raise ValueError(
            f"The dataset at {meta.root} has no depth map (no feature with info.is_depth_map: true); its features "
            f"are {sorted(meta.features)}. vgdp-viz needs the RGB-D camera's '<cam>_depth' feature."
        )
    delta = None if checkpoint is None else resolve_delta_timestamps(checkpoint.policy.config, meta)
    return LeRobotDataset(repo_id, root=root, episodes=[episode_index], delta_timestamps=delta)


def dataset_frames(dataset: LeRobotDataset, checkpoint: Checkpoint | None, num_points: int,
                   depth_key: str | None = None, seed: int = 0) -> tuple[Scene, Iterator[VizFrame]]:
    """The scene and the frames of an episode opened with :func:`open_episode`."""
    if checkpoint is None:
        preprocessor = default_preprocessor(
            dataset_to_policy_features(dataset.meta.features), num_points, dataset.depth_output_unit,
            dataset_features=dataset.meta.features, depth_key=depth_key,
        )
        step = cloud_step(preprocessor, "the dataset's VGDP preprocessor")
    else:
        preprocessor = checkpoint.preprocessor
        step = cloud_step(preprocessor, "the checkpoint's policy_preprocessor.json")
        if step.depth_key not in dataset.meta.features:
            raise ValueError(
                f"The checkpoint reads depth from {step.depth_key!r}, which the dataset at {dataset.root} does not "
                f"have; its features are {sorted(dataset.meta.features)}."
            )
    name = f"{dataset.repo_id}/episode_{dataset.episodes[0]}"

    def frames() -> Iterator[VizFrame]:
        for position in range(len(dataset)):
            item = dataset[position]
            raw = {k: v for k, v in item.items() if k.startswith("observation.")}
            batch = raw if checkpoint is None else default_collate([raw])  # a (1, T, ...) window, as in training
            processed = preprocessor(dict(batch))
            frame = frame_view(raw, processed, step, int(item["frame_index"]), float(item["timestamp"]))
            if checkpoint is None:
                frame.action = item[ACTION].numpy()
            else:
                start = checkpoint.policy.config.n_obs_steps - 1  # the demonstrated action of the current frame
                frame.action = item[ACTION][start].numpy()
                frame.predicted_chunk, frame.reliance = policy_outputs(checkpoint, processed, seed)
            yield frame

    return scene_of(step, name), frames()
