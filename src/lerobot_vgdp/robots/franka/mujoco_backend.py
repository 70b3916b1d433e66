"""The simulated Franka: the benchmark's arena (the Panda + hand on its table, ``lerobot_vgdp.sim.scene``) with
the robot config's ``mujoco_rgbd`` cameras, and a block on the table for them to see. With ``calibration_board``
(``vgdp-calibrate-camera --sim_board=gripper|table``) its ChArUco board is in the scene too, held by the hand or
lying on the table, so a calibration can be checked against the cameras' true poses.

Physics advances with wall-clock time (capped per call), so the simulated arm behaves like the real one
under LeRobot's loops: a target is reached at the actuators' pace, not instantly.
"""

import time

import lerobot_vgdp.sim  # noqa: F401  (the headless MUJOCO_GL default must be set before MuJoCo is imported)

# isort: split
import mujoco
import numpy as np

from lerobot_vgdp.cameras.configs import MujocoRGBDCameraConfig
from lerobot_vgdp.cameras.mujoco_rgbd import MujocoRGBDCamera, add_camera_to_spec
from lerobot_vgdp.sim.franka_model import (
    GRIPPER_MAX_WIDTH,
    HOME_QPOS,
    FrankaIndices,
    read_state,
    set_action,
    set_joint_positions,
)
from lerobot_vgdp.sim.randomization import TEXTURES
from lerobot_vgdp.sim.scene import RENDER_GEOM_GROUP, build_arena, show_robot_collision_meshes

# Never simulate more than this per call: after a long pause the arm must not "teleport" through a backlog.
MAX_CATCH_UP_S = 0.2


def _add_calibration_board(spec: mujoco.MjSpec, place: str, table_pose: list[float]) -> None:
    # Imported here: OpenCV is only needed for a calibration scene.
    from lerobot_vgdp.calibration.board import BoardSpec
    from lerobot_vgdp.calibration.transforms import pose_from_xyz_rpy
    from lerobot_vgdp.sim.calibration_board import HAND_BODY, add_calibration_board, gripper_board_pose

    board = BoardSpec()
    if place == "gripper":
        add_calibration_board(spec, board, HAND_BODY, gripper_board_pose(board))
    else:
        add_calibration_board(spec, board, None, pose_from_xyz_rpy(table_pose))


def _build_model(cameras: dict[str, MujocoRGBDCameraConfig], calibration_board: str | None = None,
                 calibration_board_pose: list[float] | None = None) -> mujoco.MjModel:
    spec = build_arena(TEXTURES, camera=None)
    spec.worldbody.add_geom(
        name="block", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0.5, 0.1, 0.04], size=[0.04, 0.04, 0.04],
        rgba=[0.8, 0.2, 0.2, 1.0], contype=0, conaffinity=0, group=RENDER_GEOM_GROUP,
    )
    if calibration_board is not None:
        _add_calibration_board(spec, calibration_board, calibration_board_pose)
    for name, config in cameras.items():
        add_camera_to_spec(spec, name, config)
    model = spec.compile()
    show_robot_collision_meshes(model)
    return model


class MujocoFrankaBackend:
    """Position-controlled simulated arm, starting at the home pose with the gripper open.

    Args:
        cameras: The simulated cameras by name.
        calibration_board: None, ``gripper`` (a plate held beyond the fingertips) or ``table``.
        calibration_board_pose: ``[x, y, z, roll, pitch, yaw]`` of the table board's frame (m, degrees).
    """

    def __init__(self, cameras: dict[str, MujocoRGBDCameraConfig], calibration_board: str | None = None,
                 calibration_board_pose: list[float] | None = None):
        self.model = _build_model(cameras, calibration_board, calibration_board_pose)
        self.data = mujoco.MjData(self.model)
        self.indices = FrankaIndices.from_model(self.model)
        self.cameras = {name: MujocoRGBDCamera(name, config, self.model, self.data) for name, config in cameras.items()}
        self._last_step_time: float | None = None

    def connect(self) -> None:
        mujoco.mj_resetData(self.model, self.data)
        set_joint_positions(self.model, self.data, self.indices, np.append(HOME_QPOS, GRIPPER_MAX_WIDTH))
        self._last_step_time = time.monotonic()

    def _advance_to_now(self) -> None:
        now = time.monotonic()
        steps = int(min(now - self._last_step_time, MAX_CATCH_UP_S) / self.model.opt.timestep)
        if steps:
            mujoco.mj_step(self.model, self.data, nstep=steps)
            self._last_step_time += steps * self.model.opt.timestep
        if now - self._last_step_time > MAX_CATCH_UP_S:
            self._last_step_time = now

    def read_state(self) -> np.ndarray:
        self._advance_to_now()
        return read_state(self.data, self.indices).astype(np.float64)

    def command(self, targets: np.ndarray) -> None:
        self._advance_to_now()
        set_action(self.data, self.indices, targets)

    def hold(self) -> None:
        """Stops motion where the arm is now (the targets become the current pose)."""
        set_action(self.data, self.indices, read_state(self.data, self.indices))

    def disconnect(self) -> None:
        self.hold()
        self._last_step_time = None
