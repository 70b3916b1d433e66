"""MuJoCo camera frames and the data contract's OpenCV camera → base transforms, in one place.

MuJoCo cameras look along their -z axis with y up; OpenCV cameras look along +z with y down. The robot base sits
at the world origin in every scene of this package, so world poses are base-frame poses.
"""

import mujoco
import numpy as np

from lerobot_vgdp.geometry.camera import look_at_extrinsics

MUJOCO_TO_OPENCV = np.diag([1.0, -1.0, -1.0])


def camera_quaternion_looking_at(position, target) -> np.ndarray:
    """The MuJoCo orientation (w, x, y, z) of a camera at ``position`` looking at ``target``, world z up."""
    rotation = look_at_extrinsics(position, target)[:3, :3] @ MUJOCO_TO_OPENCV
    quaternion = np.zeros(4)
    mujoco.mju_mat2Quat(quaternion, rotation.ravel())
    return quaternion


def camera_extrinsics(data: mujoco.MjData, camera_id: int) -> np.ndarray:
    """4x4 OpenCV camera → base transform of a MuJoCo camera (valid once its pose is computed)."""
    transform = np.eye(4)
    transform[:3, :3] = data.cam_xmat[camera_id].reshape(3, 3) @ MUJOCO_TO_OPENCV
    transform[:3, 3] = data.cam_xpos[camera_id]
    return transform
