"""Rigid transforms for calibration (4x4 numpy matrices, metres) and the Franka's forward kinematics.

The flange pose comes from Franka's published Denavit-Hartenberg parameters (Craig's convention, as in the Franka
Control Interface documentation) evaluated on the measured joints: the ``franka`` robot's observation has the
joints of both backends, and the simulated arm (``lerobot_vgdp.sim.franka_model``) follows the same kinematics
(its ``panda0_link7`` body is the flange frame moved 0.107 m back along z, within 0.3 mm and 0.05 degrees).
"""

import math

import numpy as np

from lerobot_vgdp.franka_conventions import joint_frames


def franka_flange_pose(joints: np.ndarray) -> np.ndarray:
    """4x4 flange → robot base transform of a Franka Panda / FR3 at the 7 joint angles ``joints`` (rad).

    Args:
        joints: Joint positions 1..7 (rad), in Franka's convention (the ``franka`` robot's ``joint_i.pos``).
    """
    joints = np.asarray(joints, dtype=np.float64)
    if joints.shape != (7,):
        raise ValueError(f"Expected 7 joint angles, got shape {joints.shape}.")
    return joint_frames(joints)[-1]


def make_transform(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = np.ravel(translation)
    return transform


def invert(transform: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform (transpose the rotation, no general matrix inverse)."""
    rotation = transform[:3, :3]
    return make_transform(rotation.T, -rotation.T @ transform[:3, 3])


def pose_from_xyz_rpy(pose: list[float]) -> np.ndarray:
    """``[x, y, z, roll, pitch, yaw]`` (m, degrees) → 4x4, rotation Rz(yaw) @ Ry(pitch) @ Rx(roll).

    Args:
        pose: Position (m) and fixed-axis roll/pitch/yaw (degrees) of a frame in the base frame.
    """
    if len(pose) != 6 or not all(isinstance(v, int | float) and math.isfinite(v) for v in pose):
        raise ValueError(f"A pose is 6 finite numbers [x, y, z, roll, pitch, yaw] (m, degrees); got {pose}.")
    roll, pitch, yaw = (math.radians(value) for value in pose[3:])
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), \
        math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return make_transform(rz @ ry @ rx, pose[:3])


def rotation_angle_deg(rotation: np.ndarray) -> float:
    """Angle (degrees) of a 3x3 rotation; clipped so round-off near 0 or 180 degrees gives no NaN."""
    return math.degrees(math.acos(float(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0))))


def mean_transform(transforms: list[np.ndarray]) -> np.ndarray:
    """Average of nearby rigid transforms: mean translation, rotation = SVD projection of the mean rotation."""
    u, _, vt = np.linalg.svd(np.mean([t[:3, :3] for t in transforms], axis=0))
    rotation = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    return make_transform(rotation, np.mean([t[:3, 3] for t in transforms], axis=0))


def transform_error(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """(translation error in mm, rotation error in degrees) between two 4x4 transforms."""
    difference = invert(truth) @ estimate
    return float(np.linalg.norm(estimate[:3, 3] - truth[:3, 3]) * 1000), rotation_angle_deg(difference[:3, :3])
