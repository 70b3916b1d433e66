"""The simulated Franka RGB-D benchmark as a Gymnasium env (LeRobot's ``vgdp_franka`` env type).

Observation (the keys ``lerobot.envs.utils.preprocess_observation`` maps onto the dataset's keys):

- ``pixels/front``: RGB uint8 (H, W, 3) → ``observation.images.front``;
- ``front_depth``: float32 (H, W, 1) metres → ``observation.front_depth`` (the env processor renames it to
  ``observation.images.front_depth`` in mm);
- ``front_extrinsics``: float32 (16,) row-major OpenCV-camera → robot-base pose → ``observation.front_extrinsics``;
- ``agent_pos``: float32 (8,) joint positions + gripper width → ``observation.state``.

Action: float32 (8,) absolute joint targets (rad) + gripper width (m), applied by position actuators for one
control period (1/fps s).

With ``depth_noise`` other than ``"none"`` the depth is passed through the RGB-D sensor error model of
``lerobot_vgdp.sim.depth_noise``, its strength drawn per episode from the split's pool; the noise draws come from a
generator seeded at the end of ``reset`` from the env's RNG, so a seed gives the same scene as without noise and the
same noisy depth every time. With ``camera_fault`` the RGB frames are black (``"rgb"``) or the depth frames all zero
(``"depth"``) from the first step on, after the rest of the observation was made as without the fault; the videos of
``render()`` still show the scene.
"""

import gymnasium as gym
import mujoco
import numpy as np

from lerobot_vgdp.constants import check_env_arguments
from lerobot_vgdp.sim import franka_model
from lerobot_vgdp.sim.depth_noise import apply_depth_noise, sample_depth_noise
from lerobot_vgdp.sim.expert import ScriptedExpert
from lerobot_vgdp.sim.randomization import (
    TEXTURES,
    apply_variation,
    sample_variation,
)
from lerobot_vgdp.sim.rendering import MujocoRgbdRenderer
from lerobot_vgdp.sim.scene import (
    FOVY_DEG,
    NOMINAL_CAMERA,
    TABLE_BODY,
    add_button,
    add_container,
    add_free_object,
    build_arena,
    show_robot_collision_meshes,
)
from lerobot_vgdp.sim.tasks import TaskDefinition, get_task

SETTLE_STEPS = 100  # physics steps (0.2 s) that let freshly placed objects come to rest
MAX_PLACEMENT_TRIES = 200


def build_task_model(task: TaskDefinition) -> mujoco.MjModel:
    spec = build_arena(TEXTURES, NOMINAL_CAMERA, FOVY_DEG)
    for container in task.containers:
        add_container(spec, container)
    for button in task.buttons:
        add_button(spec, button)
    for obj in task.objects:
        add_free_object(spec, obj)
    model = spec.compile()
    show_robot_collision_meshes(model)
    return model


class FrankaRGBDEnv(gym.Env):
    """Franka Panda + hand on a table, one RGB-D ``front`` camera, one task, one randomization level/split.

    Args:
        task: Task name (see ``lerobot_vgdp.sim.tasks.TASKS``).
        level: Randomization level 0, 1 or 2.
        split: ``"iid"`` or ``"ood"`` scene pools.
        image_size: Square image side in pixels.
        fps: Control rate (Hz); the physics runs at 500 Hz.
        episode_length: Steps before truncation; None = the task's own ``max_steps``.
        render_mode: Only ``"rgb_array"``.
        render_images: False skips rendering (``pixels/front`` and ``front_depth`` stay all zeros) for uses that
            need only the state, such as measuring expert success; the rest of the observation is unchanged.
        depth_noise: Depth-sensor error model (``"none"``, ``"realsense"``, ``"heavy"``; see the module docstring).
        camera_fault: Failed camera stream (``"none"``, ``"rgb"``, ``"depth"``; see the module docstring).
        video_size: Square side of the ``render()`` frames (what ``lerobot-eval`` writes as videos); None = the
            observation's own image. A second renderer of the same camera draws them, created at the first
            ``render()``, so observations cost the same when no video is recorded.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, task: str = "close_box", level: int = 0, split: str = "iid", image_size: int = 128,
                 fps: int = 10, episode_length: int | None = None, render_mode: str = "rgb_array",
                 render_images: bool = True, depth_noise: str = "none", camera_fault: str = "none",
                 video_size: int | None = None):
        check_env_arguments(task=task, level=level, split=split, depth_noise=depth_noise, camera_fault=camera_fault)
        self.task = get_task(task)
        for name, size in (("image_size", image_size), ("video_size", video_size)):
            if (size is not None or name == "image_size") and not (isinstance(size, int) and 16 <= size <= 1024):
                raise ValueError(f"'{name}' must be an integer in [16, 1024], got {size!r}.")
        if render_mode != "rgb_array":
            raise ValueError(f"'render_mode' must be 'rgb_array', got {render_mode!r}.")
        self.level, self.split, self.image_size, self.fps, self.render_mode = level, split, image_size, fps, render_mode
        self.render_images = render_images
        self.depth_noise_name = depth_noise
        self.camera_fault = camera_fault
        self.depth_noise, self.depth_noise_strength, self._noise_rng = None, 0.0, None
        self.metadata = {**self.metadata, "render_fps": fps}
        self.max_episode_steps = episode_length or self.task.max_steps
        self.task_description = self.task.language
        self.model = build_task_model(self.task)
        self.data = mujoco.MjData(self.model)
        self.indices = franka_model.FrankaIndices.from_model(self.model)
        self.substeps = max(1, round(1.0 / (fps * self.model.opt.timestep)))
        self.camera = MujocoRgbdRenderer(self.model, image_size, image_size)
        self.video_size = video_size
        self._video_camera: MujocoRgbdRenderer | None = None
        self._define_spaces()
        self._rgb = np.zeros((image_size, image_size, 3), dtype=np.uint8)
        self._blank_rgb = np.zeros_like(self._rgb)
        self._blank_depth = np.zeros((image_size, image_size), dtype=np.float32)
        self.steps = 0

    def _define_spaces(self) -> None:
        size = self.image_size
        self.observation_space = gym.spaces.Dict({
            "pixels": gym.spaces.Dict({"front": gym.spaces.Box(0, 255, (size, size, 3), np.uint8)}),
            "front_depth": gym.spaces.Box(0.0, np.inf, (size, size, 1), np.float32),
            "front_extrinsics": gym.spaces.Box(-np.inf, np.inf, (16,), np.float32),
            "agent_pos": gym.spaces.Box(-np.inf, np.inf, (8,), np.float32),
        })
        low = np.append(franka_model.JOINT_LIMITS[:, 0], 0.0).astype(np.float32)
        high = np.append(franka_model.JOINT_LIMITS[:, 1], franka_model.GRIPPER_MAX_WIDTH).astype(np.float32)
        self.action_space = gym.spaces.Box(low, high, dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        franka_model.set_joint_positions(
            self.model, self.data, self.indices, np.append(franka_model.HOME_QPOS, franka_model.GRIPPER_MAX_WIDTH)
        )
        self.variation = sample_variation(self.level, self.split, self.task.colored, self.np_random,
                                          self.task.fixed_hues, self.task.hue_margin)
        apply_variation(self.model, self.data, self.variation)
        self._place_items()
        mujoco.mj_step(self.model, self.data, nstep=SETTLE_STEPS)
        if self.depth_noise_name != "none":  # drawn last, so the scene of a seed is the same as without noise
            self._noise_rng = np.random.default_rng(int(self.np_random.integers(2**63)))
            self.depth_noise, self.depth_noise_strength = sample_depth_noise(
                self.depth_noise_name, self.split, self._noise_rng
            )
        self.steps = 0
        return self._observation(), {"is_success": False}

    def _place_items(self) -> None:
        """Draw every item's start pose in the table frame (from the split's range), keeping the items' clearance
        radii apart."""
        table = self.data.body(TABLE_BODY)
        table_yaw = np.arctan2(table.xmat[3], table.xmat[0])
        for _ in range(MAX_PLACEMENT_TRIES):
            poses = {name: p.draw(self.np_random, self.split) for name, p in self.task.placements.items()}
            names = list(poses)
            if all(np.hypot(poses[a][0] - poses[b][0], poses[a][1] - poses[b][1])
                   >= max(self.task.placements[a].clearance, self.task.placements[b].clearance)
                   for i, a in enumerate(names) for b in names[i + 1:]):
                break
        else:
            raise RuntimeError(f"Could not place the items of task {self.task.name!r} without overlaps.")
        free = {obj.name: obj for obj in self.task.objects}
        for name, (x, y, yaw) in poses.items():
            quat = np.zeros(4)
            mujoco.mju_axisAngle2Quat(quat, np.array([0.0, 0.0, 1.0]), yaw)
            if name in free:  # free joint: world pose = table pose ∘ local pose
                position = table.xpos + table.xmat.reshape(3, 3) @ [x, y, free[name].half_height]
                mujoco.mju_axisAngle2Quat(quat, np.array([0.0, 0.0, 1.0]), yaw + table_yaw)
                self.data.joint(f"{name}_joint").qpos = np.concatenate([position, quat])
            else:  # static fixture: a child body of the table
                body = self.model.body(name).id
                self.model.body_pos[body] = [x, y, 0.0]
                self.model.body_quat[body] = quat
        for container in self.task.containers:
            if container.lid_open_angle is not None:
                self.data.joint(f"{container.name}_hinge").qpos = container.lid_open_angle
        mujoco.mj_forward(self.model, self.data)

    def _observation(self) -> dict:
        if self.render_images:
            self._rgb, depth = self.camera.render_rgbd(self.data)
            if self.depth_noise is not None:
                depth = apply_depth_noise(depth, self.depth_noise, self._noise_rng, rgb=self._rgb)
        else:
            depth = self._blank_depth
        rgb = self._blank_rgb if self.camera_fault == "rgb" else self._rgb
        if self.camera_fault == "depth":
            depth = self._blank_depth
        return {
            "pixels": {"front": rgb},
            "front_depth": depth[..., None],
            "front_extrinsics": self.camera.extrinsics(self.data).astype(np.float32).ravel(),
            "agent_pos": franka_model.read_state(self.data, self.indices),
        }

    def step(self, action):
        franka_model.set_action(self.data, self.indices, action)
        mujoco.mj_step(self.model, self.data, nstep=self.substeps)
        self.steps += 1
        success = self.task.success(self.model, self.data)
        failed = not success and self.task.failure is not None and self.task.failure(self.model, self.data)
        truncated = self.steps >= self.max_episode_steps and not (success or failed)
        return self._observation(), float(success), success or failed, truncated, {"is_success": success}

    def render(self) -> np.ndarray:
        """The front camera's RGB frame, at ``video_size`` when given."""
        if self.video_size is None or self.video_size == self.image_size:
            return self._rgb
        if self._video_camera is None:
            self._video_camera = MujocoRgbdRenderer(self.model, self.video_size, self.video_size)
        return self._video_camera.render_rgb(self.data)

    def expert(self) -> ScriptedExpert:
        """The task's scripted expert for the episode just reset."""
        return ScriptedExpert(self.model, self.indices, self.task.plan(self.model, self.data), self.data)

    @property
    def _max_episode_steps(self) -> int:
        return self.max_episode_steps

    def close(self) -> None:
        self.camera.close()
        if self._video_camera is not None:
            self._video_camera.close()
