"""LeRobot env plugin ``vgdp_franka``: the simulated Franka RGB-D benchmark for ``lerobot-eval``.

``lerobot-eval --policy.path=... --env.type=vgdp_franka --env.task=close_box --env.level=2 --env.split=ood``

Importing this module is light (no MuJoCo): it registers the config, the env-side processor step and the gym
id, whose entry point is a string, so MuJoCo loads only when an env is made (also in forkserver workers of
``--eval.use_async_envs=true``, which import this module when they unpickle the config).
"""

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from lerobot.configs import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.processor import ObservationProcessorStep, PolicyProcessorPipeline, ProcessorStepRegistry
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from lerobot_vgdp.constants import CAMERA, DEPTH_KEY, check_env_arguments
from lerobot_vgdp.geometry.camera import extrinsics_key
from lerobot_vgdp.geometry.depth import depth_to_millimetres

# The namespace is a module that registers the id when imported: LeRobot 0.7's env workers import it by that name.
GYM_ID = "lerobot_policy_vgdp/FrankaRGBD-v0"
EXTRINSICS_ENV_KEY = f"{CAMERA}_extrinsics"

if GYM_ID not in gym.registry:
    gym.register(id=GYM_ID, entry_point="lerobot_vgdp.sim.franka_env:FrankaRGBDEnv")


@ProcessorStepRegistry.register("vgdp_env_depth_to_image")
@dataclass
class EnvDepthToImageStep(ObservationProcessorStep):
    """Move the env's metric depth to the dataset's depth key and layout, in a depth camera's unit.

    ``observation.<cam>_depth`` (B, H, W, 1) float metres → ``observation.images.<cam>_depth`` (B, 1, H, W): with
    ``output_unit="mm"`` (default) integer millimetres, what an RGB-D camera delivers and what every checkpoint
    reads the same way whatever float unit it was trained with (``lerobot_vgdp.geometry.depth``); with ``"m"``
    float32 metres.

    Args:
        camera: Camera name.
        output_unit: ``"mm"`` (integer) or ``"m"`` (float).
    """

    camera: str = CAMERA
    output_unit: str = "mm"

    def __post_init__(self):
        if self.output_unit not in ("mm", "m"):
            raise ValueError(f"'output_unit' must be 'mm' or 'm', got {self.output_unit!r}.")

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        source = f"observation.{self.camera}_depth"
        if source not in observation:
            return observation
        depth = torch.as_tensor(observation.pop(source), dtype=torch.float32)
        if depth.dim() == 3:  # a single unbatched frame
            depth = depth.unsqueeze(0)
        depth = depth.permute(0, 3, 1, 2).contiguous()
        if self.output_unit == "mm":  # int32: torch's uint16 lacks most ops; integer depth means mm either way
            depth = torch.from_numpy(depth_to_millimetres(depth.numpy(), metres_per_unit=1.0).astype(np.int32))
        observation[f"{OBS_IMAGES}.{self.camera}_depth"] = depth
        return observation

    def get_config(self) -> dict[str, Any]:
        return {"camera": self.camera, "output_unit": self.output_unit}

    def transform_features(self, features):
        # LeRobot 0.7 admits a checkpoint on what the env processors produce (envs/utils.py validate_checkpoint):
        # announce observation.<cam>_depth (H, W, 1) as observation.images.<cam>_depth (1, H, W), VISUAL.
        observation = features.get(PipelineFeatureType.OBSERVATION)
        source = f"observation.{self.camera}_depth"
        if observation is not None and source in observation:
            shape = tuple(observation.pop(source).shape)
            if len(shape) == 3 and shape[-1] == 1:
                shape = (1, *shape[:2])
            observation[f"{OBS_IMAGES}.{self.camera}_depth"] = PolicyFeature(type=FeatureType.VISUAL, shape=shape)
        return features


def rgbd_env_features(camera: str, image_size: int, action_dim: int) -> tuple[dict[str, PolicyFeature],
                                                                             dict[str, str]]:
    """``features`` and ``features_map`` of an env that sees one RGB-D camera: the action and ``agent_pos`` state
    (``action_dim`` each), the camera's RGB and its metric depth (``observation.<camera>_depth``, moved to the
    dataset's key by :class:`EnvDepthToImageStep`)."""
    size = image_size
    features = {
        ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,)),
        "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(action_dim,)),
        f"pixels/{camera}": PolicyFeature(type=FeatureType.VISUAL, shape=(size, size, 3)),
        f"{camera}_depth": PolicyFeature(type=FeatureType.VISUAL, shape=(size, size, 1)),
    }
    features_map = {
        ACTION: ACTION,
        "agent_pos": OBS_STATE,
        f"pixels/{camera}": f"{OBS_IMAGES}.{camera}",
        f"{camera}_depth": f"{OBS_IMAGES}.{camera}_depth",
    }
    return features, features_map


def depth_env_processors(camera: str, depth_output_unit: str) -> tuple[PolicyProcessorPipeline,
                                                                      PolicyProcessorPipeline]:
    """``get_env_processors`` of an RGB-D env: its depth moved to the dataset's key and unit, actions as they are."""
    preprocessor = PolicyProcessorPipeline(steps=[EnvDepthToImageStep(camera=camera, output_unit=depth_output_unit)])
    return preprocessor, PolicyProcessorPipeline(steps=[])


@EnvConfig.register_subclass("vgdp_franka")
@dataclass
class VgdpFrankaEnv(EnvConfig):
    """Simulated Franka Panda RGB-D benchmark (tasks × randomization levels × IID/OOD splits).

    Args:
        task: One of ``close_box``, ``stack_cube``, ``insert_peg``, ``pick_place_butter``, ``pick_place_tomato``,
            ``pick_place_soup``.
        level: Randomization level: 0 fixed scene, 1 materials/lighting/table pose, 2 = 1 + camera pose.
        split: ``"iid"`` (training pools) or ``"ood"`` (held-out pools).
        image_size: Square RGB and depth image side (pixels).
        fps: Control rate (Hz), also the dataset fps of generated demonstrations.
        episode_length: Steps per episode; None = the task's own length.
        depth_output_unit: Unit of ``observation.images.front_depth`` given to the policy (as the training dataset's).
        depth_noise: Depth-sensor error model applied to the rendered depth: ``"none"`` (perfect depth),
            ``"realsense"`` (a RealSense D435-like camera) or ``"heavy"``; its strength is drawn per episode from
            the split's pool (``lerobot_vgdp.sim.depth_noise``).
        camera_fault: A failed stream of the RGB-D camera for the whole episode: ``"none"``, ``"rgb"`` (black
            frames, as a dropped colour stream delivers) or ``"depth"`` (all-zero depth: no valid pixel). The scene
            and the other stream are unchanged, so a policy is measured acting on one modality.
        video_size: Square side of the frames ``lerobot-eval`` records as videos, independent of ``image_size``
            (a 64² observation is too small to watch); None = the observation image itself.
    """

    task: str | None = "close_box"
    level: int = 0
    split: str = "iid"
    image_size: int = 128
    fps: int = 10
    episode_length: int | None = None
    depth_output_unit: str = "mm"
    depth_noise: str = "none"
    camera_fault: str = "none"
    video_size: int | None = 256
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        check_env_arguments("--env.", task=self.task, level=self.level, split=self.split,
                            depth_noise=self.depth_noise, camera_fault=self.camera_fault)
        self.features, self.features_map = rgbd_env_features(CAMERA, self.image_size, action_dim=8)
        if self.level == 2:  # the camera moves between episodes: its pose is a per-frame input
            self.features[EXTRINSICS_ENV_KEY] = PolicyFeature(type=FeatureType.STATE, shape=(16,))
            self.features_map[EXTRINSICS_ENV_KEY] = extrinsics_key(DEPTH_KEY)

    @property
    def package_name(self) -> str:
        return "lerobot_vgdp.envs.configs"

    @property
    def gym_id(self) -> str:
        return GYM_ID

    @property
    def gym_kwargs(self) -> dict:
        return {
            "task": self.task,
            "level": self.level,
            "split": self.split,
            "image_size": self.image_size,
            "fps": self.fps,
            "episode_length": self.episode_length,
            "depth_noise": self.depth_noise,
            "camera_fault": self.camera_fault,
            "video_size": self.video_size,
        }

    def get_env_processors(self):
        return depth_env_processors(CAMERA, self.depth_output_unit)
