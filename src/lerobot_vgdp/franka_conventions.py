"""The Franka's joint/gripper conventions, shared by the simulated env, the MuJoCo and real robot backends and GELLO.

Pure numpy on purpose: the robot and teleoperator configs need these numbers at ``import lerobot_policy_vgdp``
(which every LeRobot CLI does), and importing :mod:`lerobot_vgdp.sim.franka_model` would load MuJoCo there.

- state ``observation.state`` (8): 7 joint positions (rad) + gripper opening width (m, 0 closed … 0.08 open);
- action (8): 7 absolute joint-position targets (rad) + gripper target width (m).
"""

import numpy as np

# Feature names of the 8-vector state and action (same on the real robot).
MOTOR_NAMES: tuple[str, ...] = tuple(f"joint_{i}.pos" for i in range(1, 8)) + ("gripper.pos",)

# Joint ranges (rad), rows = joints 1..7, columns = (low, high), from Franka's datasheets ("Robot and interface
# specifications", q_min / q_max) of each arm model.
PANDA_JOINT_LIMITS = np.array(
    [
        [-2.8973, 2.8973],
        [-1.7628, 1.7628],
        [-2.8973, 2.8973],
        [-3.0718, -0.0698],
        [-2.8973, 2.8973],
        [-0.0175, 3.7525],
        [-2.8973, 2.8973],
    ]
)
FR3_JOINT_LIMITS = np.array(
    [
        [-2.7437, 2.7437],
        [-1.7837, 1.7837],
        [-2.9007, 2.9007],
        [-3.0421, -0.1518],
        [-2.8065, 2.8065],
        [0.5445, 4.5169],
        [-3.0159, 3.0159],
    ]
)
# --robot.model values: "panda" is the Franka Emika Panda (FER), "fr3" the Franka Research 3.
JOINT_LIMITS_BY_MODEL: dict[str, np.ndarray] = {"panda": PANDA_JOINT_LIMITS, "fr3": FR3_JOINT_LIMITS}
ROBOT_MODELS: tuple[str, ...] = tuple(JOINT_LIMITS_BY_MODEL)
# The simulated Panda's ranges (the MuJoCo backend and the vgdp_franka env): the Panda's, with joint 4 kept
# further from its stretched-out upper limit.
JOINT_LIMITS = np.array(
    [
        [-2.8973, 2.8973],
        [-1.7628, 1.7628],
        [-2.8973, 2.8973],
        [-3.0718, -0.4],
        [-2.8973, 2.8973],
        [-0.0175, 3.7525],
        [-2.8973, 2.8973],
    ]
)
# Neither model's ranges contain the other's (the FR3's joint 6 runs from 0.5445 to 4.5169 rad, the Panda's from
# -0.0175 to 3.7525). What any Franka arm can reach: GELLO (which does not know the arm model) treats readings
# beyond it as faults. What every Franka arm can reach: the real robot's limits when its model is not given.
_LOWS, _HIGHS = (np.stack([limits[:, column] for limits in JOINT_LIMITS_BY_MODEL.values()]) for column in (0, 1))
ANY_MODEL_JOINT_LIMITS = np.stack([_LOWS.min(axis=0), _HIGHS.max(axis=0)], axis=1)
SHARED_JOINT_LIMITS = np.stack([_LOWS.max(axis=0), _HIGHS.min(axis=0)], axis=1)
# Franka's usual "ready" pose: hand 0.49 m above the base, 0.31 m in front of it, pointing down, fingers along y.
HOME_QPOS = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
# Each finger slides 0..0.04 m, the opening width is the sum of both.
GRIPPER_MAX_WIDTH = 0.08

# Franka's published Denavit-Hartenberg parameters (Craig's convention), shared by Panda and FR3: (a_{i-1}, d_i,
# alpha_{i-1}) of joints 1..7 (m, m, rad); the flange sits 0.107 m along joint 7's z axis.
FRANKA_DH = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
)
FLANGE_OFFSET_M = 0.107


def craig_transform(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """The 4x4 transform of one Denavit-Hartenberg link in Craig's convention."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array([
        [ct, -st, 0.0, a],
        [st * ca, ct * ca, -sa, -d * sa],
        [st * sa, ct * sa, ca, d * ca],
        [0.0, 0.0, 0.0, 1.0],
    ])


def joint_frames(joints: np.ndarray) -> list[np.ndarray]:
    """Base-frame 4x4 poses of joints 1..7 at the 7 joint angles ``joints`` (rad), then the flange's."""
    pose, frames = np.eye(4), []
    for (a, d, alpha), theta in zip(FRANKA_DH, np.asarray(joints, dtype=np.float64), strict=True):
        pose = pose @ craig_transform(a, d, alpha, theta)
        frames.append(pose)
    return [*frames, pose @ craig_transform(0.0, FLANGE_OFFSET_M, 0.0, 0.0)]
