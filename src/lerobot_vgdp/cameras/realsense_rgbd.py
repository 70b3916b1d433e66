"""Intel RealSense as an RGB-D camera: depth aligned to colour, metric millimetres, colour intrinsics.

What LeRobot's ``RealSenseCamera`` does not do and this one does:

- ``rs.align(rs.stream.color)`` re-projects every depth frame into the colour camera, so pixel (v, u) of
  the depth image and of the colour image see the same point, and the colour intrinsics are the depth's;
- raw z16 counts are multiplied by the device's depth scale (``first_depth_sensor().get_depth_scale()``;
  1 mm on a D4xx by default, 0.25 mm on an L515 or with a custom preset) instead of being assumed to be mm;
- the colour stream's intrinsics (fx, fy, ppx, ppy) are exposed for the dataset's ``meta/info.json``.

Lens distortion is not corrected: D4xx colour streams report (near-)zero distortion coefficients.
``pyrealsense2`` is imported on ``connect()`` only.
"""

import numpy as np

from lerobot_vgdp.geometry.camera import CameraIntrinsics
from lerobot_vgdp.geometry.depth import depth_to_millimetres

from .configs import RealSenseRGBDCameraConfig
from .rgbd_camera import CameraFrameError, RGBDCamera, RGBDFrame, load_extrinsics

INSTALL_HINT = "pip install 'lerobot_policy_vgdp[real]'  (installs pyrealsense2 and franky-control)"


def import_pyrealsense2():
    try:
        import pyrealsense2
    except ImportError as error:
        raise ImportError(
            f"The 'realsense_rgbd' camera needs pyrealsense2, which is not installed ({error}). Install it with:\n"
            f"  {INSTALL_HINT}"
        ) from error
    return pyrealsense2


def intrinsics_from_realsense(stream_intrinsics) -> CameraIntrinsics:
    """``rs.intrinsics`` (fx, fy, ppx, ppy, width, height) → :class:`CameraIntrinsics`."""
    return CameraIntrinsics(
        fx=float(stream_intrinsics.fx),
        fy=float(stream_intrinsics.fy),
        cx=float(stream_intrinsics.ppx),
        cy=float(stream_intrinsics.ppy),
        width=int(stream_intrinsics.width),
        height=int(stream_intrinsics.height),
    )


class RealSenseRGBDCamera(RGBDCamera):
    """Colour (rgb8) + depth (z16) streams of one RealSense, read synchronously each observation."""

    def __init__(self, name: str, config: RealSenseRGBDCameraConfig):
        super().__init__(name, config.width, config.height, config.fps)
        self.config = config
        self._extrinsics = load_extrinsics(config.extrinsics, config.extrinsics_path, name)
        self._rs = None
        self._pipeline = None
        self._align = None
        self._depth_scale: float | None = None
        self._intrinsics: CameraIntrinsics | None = None

    @property
    def is_connected(self) -> bool:
        return self._pipeline is not None

    @property
    def intrinsics(self) -> CameraIntrinsics:
        if self._intrinsics is None:
            raise RuntimeError(f"Camera '{self.name}': intrinsics are read from the device; connect() first.")
        return self._intrinsics

    @property
    def extrinsics(self) -> np.ndarray:
        return self._extrinsics

    @property
    def depth_scale(self) -> float:
        """Metres per raw z16 count, as reported by the device."""
        return self._depth_scale

    def connect(self) -> None:
        rs = import_pyrealsense2()
        stream_config = rs.config()
        stream_config.enable_device(self._resolve_serial(rs))
        stream_config.enable_stream(rs.stream.color, self.width, self.height, rs.format.rgb8, self.fps)
        stream_config.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
        pipeline = rs.pipeline()
        try:
            profile = pipeline.start(stream_config)
        except RuntimeError as error:
            raise ConnectionError(
                f"Camera '{self.name}': could not start RealSense {self.config.serial_number_or_name} at "
                f"{self.width}x{self.height}@{self.fps} (colour rgb8 + depth z16): {error}"
            ) from error
        self._depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        color_profile = profile.get_stream(rs.stream.color).as_video_stream_profile()
        self._intrinsics = intrinsics_from_realsense(color_profile.get_intrinsics())
        self._align = rs.align(rs.stream.color)
        self._rs, self._pipeline = rs, pipeline

    def _resolve_serial(self, rs) -> str:
        wanted = self.config.serial_number_or_name
        devices = [
            (device.get_info(rs.camera_info.serial_number), device.get_info(rs.camera_info.name))
            for device in rs.context().query_devices()
        ]
        matches = [serial for serial, name in devices if wanted in (serial, name)]
        if len(matches) != 1:
            found = ", ".join(f"{name} (serial {serial})" for serial, name in devices) or "none"
            problem = "no" if not matches else "more than one"
            raise ConnectionError(
                f"Camera '{self.name}': {problem} RealSense matches '{wanted}'. Connected devices: {found}. "
                "Give the serial number (see `rs-enumerate-devices`)."
            )
        return matches[0]

    def read(self) -> RGBDFrame:
        try:
            frames = self._pipeline.wait_for_frames(self.config.frame_timeout_ms)
        except RuntimeError as error:
            raise CameraFrameError(
                f"Camera '{self.name}': no frame within {self.config.frame_timeout_ms} ms ({error}); the camera "
                "may be unplugged or the USB link saturated. Stopping."
            ) from error
        aligned = self._align.process(frames)
        color_frame, depth_frame = aligned.get_color_frame(), aligned.get_depth_frame()
        if not color_frame or not depth_frame:
            raise CameraFrameError(f"Camera '{self.name}': the frame set lacks its colour or depth frame (dropped).")
        color = np.asanyarray(color_frame.get_data())
        depth_mm = depth_to_millimetres(np.asanyarray(depth_frame.get_data()), self._depth_scale)[..., None]
        return self._check_frame(np.ascontiguousarray(color), depth_mm)

    def disconnect(self) -> None:
        if self._pipeline is not None:
            self._pipeline.stop()
        self._pipeline = self._align = None
