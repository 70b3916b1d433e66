"""Forward kinematics of the Franka arm + hand, for the safety layer's workspace box and table plane.

Pure numpy, so the check costs microseconds per step and needs no robot library. Panda and FR3 share the
kinematic chain: Franka's published Denavit-Hartenberg parameters (Craig's convention), the flange 0.107 m
past joint 7 and the Franka hand's tool centre point (between the fingertips) 0.1034 m past the flange, the
hand turned by -45 degrees.
``tests/test_franka_safety.py`` checks these poses against franky's own end-effector pose.
"""

import numpy as np

from lerobot_vgdp.franka_conventions import craig_transform, joint_frames

HAND_TCP_DISTANCE_M = 0.1034
# The hand is mounted turned -45 degrees about the flange's z axis.
HAND_ROTATION_RAD = -np.pi / 4
# The points the table plane is checked at: the elbow (joint 4), the wrist (joint 7), flange and fingertips.
CHECKED_POINT_NAMES = ("elbow", "wrist", "flange", "tcp")


def _hand_transform() -> np.ndarray:
    return craig_transform(0.0, HAND_TCP_DISTANCE_M, 0.0, HAND_ROTATION_RAD)


def tcp_pose(joints: np.ndarray) -> np.ndarray:
    """4x4 pose of the hand's tool centre point (between the fingertips) in the base frame."""
    return _chain(joints)["tcp"]


def checked_points(joints: np.ndarray) -> dict[str, np.ndarray]:
    """Base-frame positions (m) of :data:`CHECKED_POINT_NAMES` for 7 joint angles (rad)."""
    return {name: pose[:3, 3] for name, pose in _chain(joints).items()}


def _chain(joints: np.ndarray) -> dict[str, np.ndarray]:
    frames = joint_frames(np.asarray(joints, dtype=np.float64)[:7])
    return {"elbow": frames[3], "wrist": frames[6], "flange": frames[7], "tcp": frames[7] @ _hand_transform()}
