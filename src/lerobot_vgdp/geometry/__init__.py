"""Depth → metric point cloud in the robot base frame → workspace crop → FPS, and the camera parameters.

This package never imports ``lerobot_vgdp.policy``, ``lerobot_vgdp.envs`` or ``lerobot_vgdp.sim``; they import it.
"""

from lerobot_vgdp.geometry.cache import PointCloudCache
from lerobot_vgdp.geometry.camera import (
    CameraIntrinsics,
    MissingCameraParamsError,
    camera_feature_info,
    camera_name,
    extrinsics_key,
    look_at_extrinsics,
    read_camera_params,
    validate_extrinsics,
    write_camera_params,
)
from lerobot_vgdp.geometry.depth import DepthToMetresStep, MissingObservationError
from lerobot_vgdp.geometry.pointcloud import EmptyPointCloudError, depth_to_pointcloud
from lerobot_vgdp.geometry.processor_step import DepthToPointCloudStep

__all__ = [
    "CameraIntrinsics",
    "DepthToPointCloudStep",
    "EmptyPointCloudError",
    "MissingCameraParamsError",
    "MissingObservationError",
    "DepthToMetresStep",
    "PointCloudCache",
    "camera_feature_info",
    "camera_name",
    "depth_to_pointcloud",
    "extrinsics_key",
    "look_at_extrinsics",
    "read_camera_params",
    "validate_extrinsics",
    "write_camera_params",
]
