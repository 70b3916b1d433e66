"""Scripted experts: follow a task's end-effector waypoints, turned into joint targets by damped least-squares IK.

The expert outputs exactly the env's action (7 absolute joint targets + gripper width), like a teleoperator.
"""

import mujoco
import numpy as np

from lerobot_vgdp.sim.franka_model import HOME_QPOS, JOINT_LIMITS, FrankaIndices
from lerobot_vgdp.sim.tasks import Waypoint

# Hand orientation at yaw 0: fingers pointing down, opening along the world y axis (as at HOME_QPOS).
TOP_DOWN = np.diag([1.0, -1.0, -1.0])
MAX_STEP_M = 0.03  # Cartesian speed limit per control step (0.3 m/s at 10 Hz)
MAX_STEP_YAW = 0.2
REACHED_M = 0.008
STEP_TIMEOUT = 25  # control steps to wait for the arm to reach a waypoint before moving on anyway
IK_ITERATIONS = 30
IK_DAMPING = 1e-2
NULLSPACE_GAIN = 0.05


def top_down_rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ TOP_DOWN


def solve_ik(model: mujoco.MjModel, scratch: mujoco.MjData, indices: FrankaIndices, q_start: np.ndarray,
             position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Joint positions that put the end-effector site at ``position``/``rotation`` (DLS, warm-started)."""
    q = q_start.copy()
    site = indices.end_effector_site
    jac_pos, jac_rot = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    site_quat, target_quat, rotation_error = np.zeros(4), np.zeros(4), np.zeros(3)
    mujoco.mju_mat2Quat(target_quat, rotation.ravel())
    for _ in range(IK_ITERATIONS):
        scratch.qpos[indices.arm_qpos] = q
        mujoco.mj_kinematics(model, scratch)
        mujoco.mj_comPos(model, scratch)
        position_error = position - scratch.site_xpos[site]
        mujoco.mju_mat2Quat(site_quat, scratch.site_xmat[site])
        mujoco.mju_subQuat(rotation_error, target_quat, site_quat)
        # mju_subQuat gives the error in the site frame; the Jacobian is in the world frame
        error = np.concatenate([position_error, scratch.site_xmat[site].reshape(3, 3) @ rotation_error])
        if np.linalg.norm(error[:3]) < 1e-4 and np.linalg.norm(error[3:]) < 1e-3:
            break
        mujoco.mj_jacSite(model, scratch, jac_pos, jac_rot, site)
        jacobian = np.vstack([jac_pos, jac_rot])[:, indices.arm_dofs]
        damped = jacobian @ jacobian.T + IK_DAMPING**2 * np.eye(6)
        step = jacobian.T @ np.linalg.solve(damped, error)
        nullspace = np.eye(7) - np.linalg.pinv(jacobian) @ jacobian
        q = np.clip(q + step + NULLSPACE_GAIN * nullspace @ (HOME_QPOS - q), JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])
    return q


class ScriptedExpert:
    """Moves a Cartesian goal along the waypoints at a bounded speed and returns the IK joint targets.

    Args:
        model: The env's compiled model.
        indices: Franka addresses in ``model``.
        waypoints: The task's plan for this episode.
        data: The env's state at the start of the episode.
    """

    def __init__(self, model: mujoco.MjModel, indices: FrankaIndices, waypoints: list[Waypoint], data: mujoco.MjData):
        self.model, self.indices, self.waypoints = model, indices, waypoints
        self.scratch = mujoco.MjData(model)
        self.q = data.qpos[indices.arm_qpos].copy()
        self.goal = data.site_xpos[indices.end_effector_site].copy()
        self.yaw = waypoints[0].yaw
        self.gripper = float(data.qpos[indices.finger_qpos].sum())
        self.current, self.steps_on_waypoint, self.waited = 0, 0, 0

    @property
    def done(self) -> bool:
        return self.current >= len(self.waypoints)

    def act(self, data: mujoco.MjData) -> np.ndarray:
        """The next 8-vector action (7 joint targets + gripper width); holds the last pose once done."""
        if not self.done:
            self._advance(data)
        rotation = top_down_rotation(self.yaw)
        self.q = solve_ik(self.model, self.scratch, self.indices, self.q, self.goal, rotation)
        return np.append(self.q, self.gripper).astype(np.float32)

    def _advance(self, data: mujoco.MjData) -> None:
        waypoint = self.waypoints[self.current]
        delta = waypoint.position - self.goal
        distance = np.linalg.norm(delta)
        self.goal = self.goal + delta * min(1.0, MAX_STEP_M / max(distance, 1e-9))
        self.yaw += float(np.clip(waypoint.yaw - self.yaw, -MAX_STEP_YAW, MAX_STEP_YAW))
        self.gripper = waypoint.gripper
        self.steps_on_waypoint += 1
        tracking_error = np.linalg.norm(data.site_xpos[self.indices.end_effector_site] - waypoint.position)
        arrived = distance <= MAX_STEP_M and (tracking_error < REACHED_M or self.steps_on_waypoint > STEP_TIMEOUT)
        if arrived:
            self.waited += 1
            if self.waited > waypoint.wait_steps:
                self.current += 1
                self.steps_on_waypoint, self.waited = 0, 0
