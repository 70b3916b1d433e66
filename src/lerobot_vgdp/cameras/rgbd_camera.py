"""The RGB-D camera interface the Franka robot records from, with the camera parameters the dataset needs.

LeRobot's own ``Camera`` has no notion of intrinsics or extrinsics, and its RealSense camera neither aligns
depth to colour nor applies the device's depth scale. An :class:`RGBDCamera` returns
colour and depth *of the same pixels* (depth registered to the colour image), depth as uint16 millimetres
(what ``lerobot-record`` stores as a native depth feature), and knows its pinhole intrinsics (of the
returned resolution) and its camera→robot-base transform (OpenCV camera frame), so the robot can write
them into the dataset's ``meta/info.json`` (the data contract in the README).
"""

import abc
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_vgdp.geometry.camera import CameraIntrinsics, validate_extrinsics

# uint16 millimetres hold up to 65.535 m; depth beyond this (or invalid) is stored as 0 = "no depth".


class CameraFrameError(RuntimeError):
    """A camera did not deliver a (fresh) frame."""


@dataclass(frozen=True)
class RGBDFrame:
    """One registered colour + depth capture.

    Args:
        color: (H, W, 3) uint8 RGB.
        depth_mm: (H, W, 1) uint16 depth along the optical axis in millimetres; 0 where there is no depth.
        timestamp: ``time.monotonic()`` when the frame reached the host.
    """

    color: np.ndarray
    depth_mm: np.ndarray
    timestamp: float


def load_extrinsics(extrinsics: list[list[float]] | None, extrinsics_path: Path | None, camera: str) -> np.ndarray:
    """The camera→base transform from a config value or a JSON file (a hand-eye calibration result)."""
    if (extrinsics is None) == (extrinsics_path is None):
        raise ValueError(
            f"Camera '{camera}': give exactly one of 'extrinsics' (4x4 camera→robot-base, OpenCV frame) or "
            f"'extrinsics_path' (a JSON file holding that matrix, e.g. a hand-eye calibration result)."
        )
    if extrinsics_path is not None:
        path = Path(extrinsics_path)
        if not path.is_file():
            raise FileNotFoundError(f"Camera '{camera}': extrinsics file {path} does not exist.")
        with open(path) as file:
            content = json.load(file)
        extrinsics = content.get("camera_extrinsics", content) if isinstance(content, dict) else content
    try:
        return validate_extrinsics(extrinsics)
    except ValueError as error:
        raise ValueError(f"Camera '{camera}': {error}") from error


class RGBDCamera(abc.ABC):
    """A colour + registered-depth camera with known intrinsics and camera→base extrinsics."""

    def __init__(self, name: str, width: int, height: int, fps: int):
        self.name = name
        self.width = width
        self.height = height
        self.fps = fps

    @property
    @abc.abstractmethod
    def is_connected(self) -> bool: ...

    @property
    @abc.abstractmethod
    def intrinsics(self) -> CameraIntrinsics:
        """Pinhole intrinsics of the returned (colour = registered depth) images."""

    @property
    @abc.abstractmethod
    def extrinsics(self) -> np.ndarray:
        """4x4 transform from the OpenCV camera frame to the robot base frame."""

    @abc.abstractmethod
    def connect(self) -> None: ...

    @abc.abstractmethod
    def read(self) -> RGBDFrame:
        """Blocks for the next frame; raises :class:`CameraFrameError` when none arrives in time."""

    @abc.abstractmethod
    def disconnect(self) -> None: ...

    def _check_frame(self, color: np.ndarray, depth_mm: np.ndarray) -> RGBDFrame:
        expected = (self.height, self.width)
        if color.shape != (*expected, 3) or depth_mm.shape != (*expected, 1):
            raise CameraFrameError(
                f"Camera '{self.name}' delivered colour {color.shape} / depth {depth_mm.shape}, expected "
                f"{(*expected, 3)} / {(*expected, 1)} (height, width, channels)."
            )
        return RGBDFrame(color=color, depth_mm=depth_mm, timestamp=time.monotonic())
