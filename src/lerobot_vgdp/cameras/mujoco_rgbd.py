"""A simulated RGB-D camera of the Franka MuJoCo backend, as a LeRobot camera (EGL offscreen, no display).

It draws with the simulator's renderer (:class:`lerobot_vgdp.sim.rendering.MujocoRgbdRenderer`, the same one the
benchmark env uses) and takes its parameters from the model itself: intrinsics from the camera's ``fovy`` and
image size, extrinsics from the camera's world pose (the robot base sits at the world origin), converted from
MuJoCo's camera axes to OpenCV's. Pixels that hit nothing read 0, a real sensor's "no return".
"""

import lerobot_vgdp.sim  # noqa: F401  (the headless MUJOCO_GL default must be set before MuJoCo is imported)

# isort: split
import mujoco
import numpy as np

from lerobot_vgdp.geometry.camera import CameraIntrinsics
from lerobot_vgdp.geometry.depth import depth_to_millimetres
from lerobot_vgdp.sim.camera_pose import camera_quaternion_looking_at
from lerobot_vgdp.sim.rendering import MujocoRgbdRenderer

from .configs import MujocoRGBDCameraConfig
from .rgbd_camera import RGBDCamera, RGBDFrame


def add_camera_to_spec(spec: mujoco.MjSpec, name: str, config: MujocoRGBDCameraConfig) -> None:
    """Adds a fixed camera at ``config.position`` looking at ``config.look_at`` to the world body."""
    try:
        quat = camera_quaternion_looking_at(config.position, config.look_at)
    except ValueError as error:
        raise ValueError(f"Camera '{name}' (position {config.position}, look_at {config.look_at}): {error}") from error
    spec.worldbody.add_camera(name=name, pos=config.position, quat=quat, fovy=config.fovy)


class MujocoRGBDCamera(RGBDCamera):
    """Renders colour and depth of a named camera of a live ``MjModel``/``MjData``."""

    def __init__(self, name: str, config: MujocoRGBDCameraConfig, model: mujoco.MjModel, data: mujoco.MjData):
        super().__init__(name, config.width, config.height, config.fps)
        self.config = config
        self._model, self._data = model, data
        self._renderer = MujocoRgbdRenderer(model, config.width, config.height, camera_name=name)
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._renderer.intrinsics

    @property
    def extrinsics(self) -> np.ndarray:
        # mj_kinematics places bodies; camera poses are only computed by mj_camlight (before any mj_step or
        # mj_forward, cam_xmat is all zeros).
        mujoco.mj_kinematics(self._model, self._data)
        mujoco.mj_camlight(self._model, self._data)
        return self._renderer.extrinsics(self._data)

    def connect(self) -> None:
        self._connected = True
        # The first render sets up the GL context and is slow; do it now, not inside the first control step.
        self.read()

    def read(self) -> RGBDFrame:
        color, depth_m = self._renderer.render_rgbd(self._data, mask_far_plane=True)
        return self._check_frame(np.ascontiguousarray(color), depth_to_millimetres(depth_m, 1.0)[..., None])

    def disconnect(self) -> None:
        self._renderer.close()
        self._connected = False
