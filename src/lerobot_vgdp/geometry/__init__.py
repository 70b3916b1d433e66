"""Depth → metric point cloud in the robot base frame → workspace crop → FPS, and the camera parameters.

This package never imports ``lerobot_vgdp.policy``, ``lerobot_vgdp.envs`` or ``lerobot_vgdp.sim``; they import it.
Its modules load on first use of a name below, so that the camera-parameter tools (``vgdp-set-camera``) import
neither torch nor LeRobot.
"""

import importlib

_EXPORTS = {
    "PointCloudCache": "cache",
    **dict.fromkeys(("CameraIntrinsics", "MissingCameraParamsError", "camera_feature_info", "camera_name",
                     "extrinsics_key", "look_at_extrinsics", "read_camera_params", "validate_extrinsics",
                     "write_camera_params"), "camera"),
    "DepthToMetresStep": "depth",
    "MissingObservationError": "depth",
    "EmptyPointCloudError": "pointcloud",
    "depth_to_pointcloud": "pointcloud",
    "DepthToPointCloudStep": "processor_step",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
