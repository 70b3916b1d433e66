"""Meta-World with metric depth as a Gymnasium env (LeRobot's ``vgdp_metaworld`` env type).

LeRobot's conventions for Meta-World (its ``--env.type=metaworld``) are kept: one ``MT1`` task with its first
training task set and per-reset randomization driven by ``reset(seed=...)`` (``_freeze_rand_vec=False``,
``seeded_rand_vec=True``), the ``corner2`` camera turned upright (its images come upside down; LeRobot flips both
image axes), state = Meta-World's first 4 observation entries (hand x, y, z and gripper opening), action = 4 numbers
in [-1, 1] (hand displacement and gripper command) at Meta-World's 80 Hz, success = Meta-World's ``info["success"]``,
and the episode ends on success.

Observation:

- ``pixels/corner2``: RGB uint8 (H, W, 3) → ``observation.images.corner2``;
- ``corner2_depth``: float32 (H, W, 1) metres, 0 where the camera sees nothing (the far plane: Meta-World's scene
  has no background within ~100 m) → ``observation.corner2_depth`` (the env processor moves it to
  ``observation.images.corner2_depth`` in mm);
- ``agent_pos``: float32 (4,) → ``observation.state``.

The camera sits at DP3's ``corner2`` placement by default; its pinhole intrinsics (:attr:`intrinsics`) and OpenCV
camera → robot-base pose (:attr:`extrinsics`, fixed: the Sawyer's base is Meta-World's world origin, where its
states and actions live) are those of the upright images.
"""

import gymnasium as gym
import mujoco
import numpy as np

from lerobot_vgdp.envs.metaworld_tasks import (
    CAMERA,
    DP3_CAMERA_POSITION,
    FPS,
    MAX_EPISODE_STEPS,
    canonical_task,
    expert_policy_name,
    task_description,
)
from lerobot_vgdp.geometry.camera import CameraIntrinsics
from lerobot_vgdp.sim.metaworld_compat import import_metaworld
from lerobot_vgdp.sim.rendering import MujocoRgbdRenderer

# MuJoCo's default visible geom groups: Meta-World draws its visual geoms there and hides its collision geoms (4).
VISIBLE_GEOM_GROUPS = (0, 1, 2)
# The seed of LeRobot's MT1 benchmark, which fixes the task's first training goal.
MT1_SEED = 42
# Turning the image by 180 degrees (both axes flipped) turns the OpenCV camera frame about its optical axis.
UPRIGHT = np.diag([-1.0, -1.0, 1.0, 1.0])


def upright(image: np.ndarray) -> np.ndarray:
    """The ``corner2`` image turned the right way up (rows and columns reversed, as LeRobot does)."""
    return np.ascontiguousarray(image[::-1, ::-1])


class MetaworldRGBDEnv(gym.Env):
    """One Meta-World task seen by one RGB-D camera.

    Args:
        task: Meta-World task (``box-close-v3``, ``box-close`` or ``metaworld-box-close-v3``).
        image_size: Square RGB and depth image side (pixels).
        camera_position: World position of the ``corner2`` camera (its orientation is Meta-World's).
        episode_length: Steps before truncation, at most Meta-World's 500.
        render_mode: Only ``"rgb_array"``.
        video_size: Square side of the ``render()`` frames; None = the observation image itself.
        render_images: False skips rendering (the images stay all zeros) for uses that need only the state, such
            as measuring the experts' success.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": FPS}

    def __init__(self, task: str = "box-close-v3", image_size: int = 128,
                 camera_position: tuple[float, float, float] = DP3_CAMERA_POSITION,
                 episode_length: int = MAX_EPISODE_STEPS, render_mode: str = "rgb_array",
                 video_size: int | None = None, render_images: bool = True):
        self.task = canonical_task(task)
        for name, size in (("image_size", image_size), ("video_size", video_size)):
            if (size is not None or name == "image_size") and not (isinstance(size, int) and 16 <= size <= 1024):
                raise ValueError(f"'{name}' must be an integer in [16, 1024], got {size!r}.")
        if not (isinstance(episode_length, int) and 1 <= episode_length <= MAX_EPISODE_STEPS):
            raise ValueError(
                f"'episode_length' must be an integer in [1, {MAX_EPISODE_STEPS}], got {episode_length!r}."
            )
        if render_mode != "rgb_array":
            raise ValueError(f"'render_mode' must be 'rgb_array', got {render_mode!r}.")
        metaworld = import_metaworld()
        benchmark = metaworld.MT1(self.task, seed=MT1_SEED)
        self._env = benchmark.train_classes[self.task]()
        self._env.set_task(benchmark.train_tasks[0])
        self._env._freeze_rand_vec = False
        self._env.seeded_rand_vec = True
        self.model, self.data = self._env.model, self._env.data
        self.model.cam_pos[self.model.camera(CAMERA).id] = camera_position
        mujoco.mj_forward(self.model, self.data)  # the moved camera's pose is current before the first reset
        self.image_size, self.video_size, self.render_mode = image_size, video_size, render_mode
        self.render_images = render_images
        self.max_episode_steps = episode_length
        self.task_description = task_description(self.task)
        self.camera = MujocoRgbdRenderer(self.model, image_size, image_size, CAMERA, VISIBLE_GEOM_GROUPS)
        self._video_camera: MujocoRgbdRenderer | None = None
        self.observation_space = gym.spaces.Dict({
            "pixels": gym.spaces.Dict({CAMERA: gym.spaces.Box(0, 255, (image_size, image_size, 3), np.uint8)}),
            f"{CAMERA}_depth": gym.spaces.Box(0.0, np.inf, (image_size, image_size, 1), np.float32),
            "agent_pos": gym.spaces.Box(-np.inf, np.inf, (4,), np.float32),
        })
        self.action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
        self._rgb = np.zeros((image_size, image_size, 3), dtype=np.uint8)
        self._blank_depth = np.zeros((image_size, image_size), dtype=np.float32)
        self._raw_observation: np.ndarray | None = None
        self._expert = None
        self.steps = 0

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self.camera.intrinsics

    @property
    def extrinsics(self) -> np.ndarray:
        """4x4 OpenCV camera (of the upright image) → robot base transform."""
        return self.camera.extrinsics(self.data) @ UPRIGHT

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.seed(seed)
        self._raw_observation, _ = self._env.reset(seed=seed)
        self.steps = 0
        return self._observation(), {"is_success": False}

    def _observation(self) -> dict:
        depth = self._blank_depth
        if self.render_images:
            rgb, depth = self.camera.render_rgbd(self.data, mask_far_plane=True)
            self._rgb, depth = upright(rgb), upright(depth)
        return {
            "pixels": {CAMERA: self._rgb},
            f"{CAMERA}_depth": depth[..., None],
            "agent_pos": self._raw_observation[:4].astype(np.float32),
        }

    def step(self, action):
        action = np.asarray(action, dtype=np.float32)
        if action.shape != (4,):
            raise ValueError(f"Expected a Meta-World action of shape (4,), got {action.shape}.")
        self._raw_observation, reward, _, _, info = self._env.step(action)
        self.steps += 1
        success = bool(info["success"])
        truncated = self.steps >= self.max_episode_steps and not success
        return self._observation(), float(reward), success, truncated, {**info, "is_success": success}

    def expert_action(self) -> np.ndarray:
        """The task's scripted policy (``metaworld.policies``) on the current state, clipped to the action space as
        Meta-World clips what it applies (its policies' gains overshoot [-1, 1])."""
        if self._expert is None:
            from metaworld import policies

            self._expert = getattr(policies, expert_policy_name(self.task))()
        return np.clip(self._expert.get_action(self._raw_observation), -1.0, 1.0).astype(np.float32)

    def render(self) -> np.ndarray:
        """The camera's RGB frame, at ``video_size`` when given."""
        if self.video_size is None or self.video_size == self.image_size:
            return self._rgb
        if self._video_camera is None:
            self._video_camera = MujocoRgbdRenderer(self.model, self.video_size, self.video_size, CAMERA,
                                                    VISIBLE_GEOM_GROUPS)
        return upright(self._video_camera.render_rgb(self.data))

    @property
    def _max_episode_steps(self) -> int:
        return self.max_episode_steps

    def close(self) -> None:
        self.camera.close()
        if self._video_camera is not None:
            self._video_camera.close()
        self._env.close()
