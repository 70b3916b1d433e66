"""MuJoCo model of the Franka Panda arm with the Franka hand, shared by the simulated env and the robot backend.

The kinematics, meshes and position actuators come from gymnasium-robotics' kitchen ``franka_assets`` (the only
Panda + Franka-hand MJCF that ships in a pip package). The robot base ``panda0_link0`` sits at the world origin,
so world coordinates ARE robot-base coordinates in every scene built on :func:`franka_spec`.

State and action follow :mod:`lerobot_vgdp.franka_conventions` (re-exported here), identical on the real robot.
"""

import functools
import importlib.util
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from lerobot_vgdp.franka_conventions import GRIPPER_MAX_WIDTH, HOME_QPOS, JOINT_LIMITS, MOTOR_NAMES

__all__ = ["GRIPPER_MAX_WIDTH", "HOME_QPOS", "JOINT_LIMITS", "MOTOR_NAMES", "FrankaIndices", "franka_assets_dir",
           "franka_spec", "read_state", "set_action", "set_joint_positions"]

ARM_JOINT_NAMES: tuple[str, ...] = tuple(f"robot:panda0_joint{i}" for i in range(1, 8))
GRIPPER_JOINT_NAMES: tuple[str, str] = ("robot:panda0_finger_joint1", "robot:panda0_finger_joint2")
ARM_ACTUATOR_NAMES: tuple[str, ...] = tuple(f"panda0_joint{i}" for i in range(1, 8))
GRIPPER_ACTUATOR_NAMES: tuple[str, str] = ("r_gripper_finger_joint", "l_gripper_finger_joint")
END_EFFECTOR_SITE = "end_effector"
BASE_BODY = "panda0_link0"
# Bodies of the robot, so scene code can tell robot geoms from object geoms.
ROBOT_BODY_PREFIX = "panda0_"

# The kitchen chain measures joints 6 and 7 from other zeros than Franka's (its link frames carry extra z
# rotations). Offsets (rad) with q_kitchen = q_franka + offset; folding them into the link frames gives the
# real robot's joint convention with unchanged geometry (checked: HOME_QPOS puts the hand at (0.307, 0, 0.487)).
_KITCHEN_JOINT_ZERO_OFFSETS = {"panda0_link6": -1.57, "panda0_link7": -0.7854}

_MODEL_XML = """
<mujoco model="franka_panda_hand">
  <include file="{assets}/assets.xml"/>
  <!-- After the include on purpose: assets.xml sets a meshdir relative to the main file; the later one wins.
       inertiagrouprange="3 5" makes only the collision geoms carry mass, so free objects need explicit inertials. -->
  <compiler meshdir="{assets}/meshes" inertiafromgeom="auto" inertiagrouprange="3 5"/>
  <worldbody>
    <include file="{assets}/chain.xml"/>
  </worldbody>
  <include file="{assets}/actuator.xml"/>
</mujoco>
"""


@functools.cache
def franka_assets_dir() -> Path:
    """Folder of the kitchen ``franka_assets``, found without importing gymnasium_robotics.

    Importing that package registers dozens of gym envs, prints a deprecation warning and takes seconds; only
    its data files are needed, so the package is located with ``importlib.util.find_spec`` alone.
    """
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError(
            "The Franka model's MJCF and meshes come from the 'gymnasium-robotics' package, which is not installed: "
            "pip install 'gymnasium-robotics==1.4.2'."
        )
    directory = Path(spec.submodule_search_locations[0]) / "envs" / "assets" / "kitchen_franka" / "franka_assets"
    if not (directory / "chain.xml").is_file():
        raise FileNotFoundError(f"gymnasium-robotics is installed but has no Franka assets at {directory}.")
    return directory


def franka_spec(gravity_compensation: bool = True) -> mujoco.MjSpec:
    """Return an editable ``MjSpec`` of the Franka Panda + Franka hand with its base at the world origin.

    Args:
        gravity_compensation: Compensate gravity on the robot links (like Franka's own controller does), so the
            stiff position actuators track their targets without a sag that depends on the pose.
    """
    spec = mujoco.MjSpec.from_string(_MODEL_XML.format(assets=franka_assets_dir()))
    _use_franka_joint_convention(spec)
    if gravity_compensation:
        for body in spec.bodies:
            if body.name.startswith(ROBOT_BODY_PREFIX):
                body.gravcomp = 1.0
    return spec


def _use_franka_joint_convention(spec: mujoco.MjSpec) -> None:
    """Rotate the link frames by the zero offsets and set Franka's joint limits on joints and actuators."""
    kitchen = spec.compile()  # resolves the chain's Euler angles into quaternions
    for body_name, offset in _KITCHEN_JOINT_ZERO_OFFSETS.items():
        body = spec.body(body_name)
        twist = np.zeros(4)
        mujoco.mju_axisAngle2Quat(twist, np.array([0.0, 0.0, 1.0]), offset)
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, kitchen.body(body_name).quat, twist)
        body.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
        body.quat = quat
    for joint_name, actuator_name, limits in zip(ARM_JOINT_NAMES, ARM_ACTUATOR_NAMES, JOINT_LIMITS, strict=True):
        spec.joint(joint_name).range = limits
        spec.actuator(actuator_name).ctrlrange = limits


@dataclass(frozen=True)
class FrankaIndices:
    """Addresses of the Franka's joints, actuators and end-effector site inside a compiled model.

    Args:
        arm_qpos: qpos addresses of joints 1..7.
        arm_dofs: dof (qvel) addresses of joints 1..7, the Jacobian columns IK uses.
        finger_qpos: qpos addresses of the two finger slides.
        finger_dofs: dof addresses of the two finger slides.
        arm_actuators: actuator ids of joints 1..7.
        finger_actuators: actuator ids of the two finger slides.
        end_effector_site: site id of the point between the fingertips.
    """

    arm_qpos: np.ndarray
    arm_dofs: np.ndarray
    finger_qpos: np.ndarray
    finger_dofs: np.ndarray
    arm_actuators: np.ndarray
    finger_actuators: np.ndarray
    end_effector_site: int

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> "FrankaIndices":
        def joint_ids(names):
            return [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in names]

        def actuator_ids(names):
            return np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in names])

        arm, fingers = joint_ids(ARM_JOINT_NAMES), joint_ids(GRIPPER_JOINT_NAMES)
        return cls(
            arm_qpos=model.jnt_qposadr[arm].copy(),
            arm_dofs=model.jnt_dofadr[arm].copy(),
            finger_qpos=model.jnt_qposadr[fingers].copy(),
            finger_dofs=model.jnt_dofadr[fingers].copy(),
            arm_actuators=actuator_ids(ARM_ACTUATOR_NAMES),
            finger_actuators=actuator_ids(GRIPPER_ACTUATOR_NAMES),
            end_effector_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, END_EFFECTOR_SITE),
        )


def _check_vector(name: str, vector: np.ndarray) -> np.ndarray:
    vector = np.asarray(vector, dtype=np.float64)
    if vector.shape != (8,):
        raise ValueError(
            f"'{name}' must have shape (8,) = 7 joint positions (rad) + gripper width (m), got {vector.shape}."
        )
    return vector


def set_action(data: mujoco.MjData, indices: FrankaIndices, action: np.ndarray) -> None:
    """Write an 8-vector action (7 joint targets in rad + gripper width in m) to the position actuators.

    Joint targets are clipped to :data:`JOINT_LIMITS` and the width to [0, :data:`GRIPPER_MAX_WIDTH`].
    """
    action = _check_vector("action", action)
    data.ctrl[indices.arm_actuators] = np.clip(action[:7], JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])
    data.ctrl[indices.finger_actuators] = np.clip(action[7], 0.0, GRIPPER_MAX_WIDTH) / 2.0


def read_state(data: mujoco.MjData, indices: FrankaIndices) -> np.ndarray:
    """Return the 8-vector state: 7 joint positions (rad) + gripper opening width (m), float32."""
    joints = data.qpos[indices.arm_qpos]
    width = data.qpos[indices.finger_qpos].sum()
    return np.append(joints, width).astype(np.float32)


def set_joint_positions(model: mujoco.MjModel, data: mujoco.MjData, indices: FrankaIndices, state: np.ndarray) -> None:
    """Teleport the robot to an 8-vector state (zero velocity), hold it there with the actuators, and run forward."""
    state = _check_vector("state", state)
    data.qpos[indices.arm_qpos] = state[:7]
    data.qpos[indices.finger_qpos] = state[7] / 2.0
    data.qvel[indices.arm_dofs] = 0.0
    data.qvel[indices.finger_dofs] = 0.0
    set_action(data, indices, state)
    mujoco.mj_forward(model, data)
