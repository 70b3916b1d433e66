"""RGB-D cameras with intrinsics/extrinsics for the Franka robot (simulated in MuJoCo, Intel RealSense)."""

from lerobot_vgdp.geometry.depth import depth_to_millimetres

from .configs import MujocoRGBDCameraConfig, RealSenseRGBDCameraConfig
from .rgbd_camera import CameraFrameError, RGBDCamera, RGBDFrame

__all__ = [
    "CameraFrameError",
    "MujocoRGBDCameraConfig",
    "RGBDCamera",
    "RGBDFrame",
    "RealSenseRGBDCameraConfig",
    "depth_to_millimetres",
]
