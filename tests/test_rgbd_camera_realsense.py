"""RealSense RGB-D camera logic with ``pyrealsense2`` faked at its objects (pipeline, frames, align, intrinsics).

The fake device streams a raw (unaligned) depth image and a different, aligned one that only ``rs.align``
returns, so a test can tell which path the camera used.
"""

import sys
import types

import numpy as np
import pytest
from test_franka import FakeFrankyRobot, franky  # noqa: F401  (franky: the fixture faking the arm's library)

from lerobot_vgdp.cameras import CameraFrameError, RealSenseRGBDCameraConfig
from lerobot_vgdp.cameras.realsense_rgbd import RealSenseRGBDCamera
from lerobot_vgdp.geometry.camera import camera_feature_info
from lerobot_vgdp.robots.franka import FrankaConfig
from lerobot_vgdp.robots.franka.franka import Franka

WIDTH, HEIGHT, SERIAL = 8, 6, "123456789"
EXTRINSICS = [[1, 0, 0, 0.5], [0, -1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]]


class FakeFrame:
    def __init__(self, data: np.ndarray):
        self.data = data

    def get_data(self):
        return self.data

    def __bool__(self):
        return True


class FakeFrameSet:
    def __init__(self, color, depth):
        self.color, self.depth = color, depth

    def get_color_frame(self):
        return self.color

    def get_depth_frame(self):
        return self.depth


class FakeRealSenseDevice:
    """One camera: what it streams, its depth scale and colour intrinsics, and faults to inject."""

    def __init__(self, depth_scale: float):
        self.depth_scale = depth_scale
        self.color = np.full((HEIGHT, WIDTH, 3), 7, np.uint8)
        self.raw_depth = np.full((HEIGHT, WIDTH), 1, np.uint16)
        self.aligned_depth = np.arange(HEIGHT * WIDTH, dtype=np.uint16).reshape(HEIGHT, WIDTH) * 1000
        self.intrinsics = types.SimpleNamespace(fx=390.5, fy=391.25, ppx=4.2, ppy=2.9, width=WIDTH, height=HEIGHT)
        self.timeout_next_read = False
        self.drop_depth_next_read = False
        self.enabled_streams: list[tuple] = []
        self.align_targets: list = []
        self.wait_timeouts: list[int] = []
        self.stopped = False

    def module(self) -> types.ModuleType:
        device, rs = self, types.ModuleType("pyrealsense2")
        rs.stream = types.SimpleNamespace(color="stream.color", depth="stream.depth")
        rs.format = types.SimpleNamespace(rgb8="format.rgb8", z16="format.z16")
        rs.camera_info = types.SimpleNamespace(serial_number="info.serial", name="info.name")
        infos = {"info.serial": SERIAL, "info.name": "Intel RealSense D435"}
        hardware = types.SimpleNamespace(get_info=infos.__getitem__)
        rs.context = lambda: types.SimpleNamespace(query_devices=lambda: [hardware])

        class Config:
            def enable_device(self, serial):
                device.enabled_serial = serial

            def enable_stream(self, *stream):
                device.enabled_streams.append(stream)

        class Pipeline:
            def start(self, config):
                sensor = types.SimpleNamespace(get_depth_scale=lambda: device.depth_scale)
                color_profile = types.SimpleNamespace(get_intrinsics=lambda: device.intrinsics)
                video = types.SimpleNamespace(as_video_stream_profile=lambda: color_profile)
                return types.SimpleNamespace(
                    get_device=lambda: types.SimpleNamespace(first_depth_sensor=lambda: sensor),
                    get_stream=lambda stream: video if stream == rs.stream.color else None,
                )

            def wait_for_frames(self, timeout_ms):
                device.wait_timeouts.append(timeout_ms)
                if device.timeout_next_read:
                    raise RuntimeError(f"Frame didn't arrive within {timeout_ms}")
                return FakeFrameSet(FakeFrame(device.color), FakeFrame(device.raw_depth))

            def stop(self):
                device.stopped = True

        class Align:
            def __init__(self, target):
                device.align_targets.append(target)

            def process(self, frames):
                depth = None if device.drop_depth_next_read else FakeFrame(device.aligned_depth)
                return FakeFrameSet(frames.get_color_frame(), depth)

        rs.config, rs.pipeline, rs.align = Config, Pipeline, Align
        return rs


@pytest.fixture
def realsense(monkeypatch):
    device = FakeRealSenseDevice(depth_scale=0.00025)  # an L515 / custom preset: 0.25 mm per count
    monkeypatch.setitem(sys.modules, "pyrealsense2", device.module())
    return device


def _camera(**overrides) -> RealSenseRGBDCamera:
    config = RealSenseRGBDCameraConfig(
        serial_number_or_name=SERIAL, extrinsics=EXTRINSICS, width=WIDTH, height=HEIGHT, **overrides
    )
    return RealSenseRGBDCamera("wrist", config)


def test_depth_is_aligned_to_colour_and_converted_to_millimetres(realsense):
    camera = _camera()
    camera.connect()
    assert realsense.enabled_serial == SERIAL
    assert ("stream.depth", WIDTH, HEIGHT, "format.z16", 30) in realsense.enabled_streams
    assert ("stream.color", WIDTH, HEIGHT, "format.rgb8", 30) in realsense.enabled_streams
    assert realsense.align_targets == ["stream.color"]
    frame = camera.read()
    assert frame.depth_mm.dtype == np.uint16 and frame.depth_mm.shape == (HEIGHT, WIDTH, 1)
    # The aligned image, not the raw one (all 1s), at 0.25 mm per count: 1000 counts = 250 mm.
    np.testing.assert_array_equal(frame.depth_mm[..., 0], realsense.aligned_depth // 4)
    assert frame.depth_mm[0, 1, 0] == 250 and frame.depth_mm[0, 0, 0] == 0
    np.testing.assert_array_equal(frame.color, realsense.color)
    camera.disconnect()
    assert realsense.stopped and not camera.is_connected


def test_colour_intrinsics_are_exposed_in_the_contract_format(realsense):
    camera = _camera()
    with pytest.raises(RuntimeError, match="connect\\(\\) first"):
        _ = camera.intrinsics
    camera.connect()
    info = camera_feature_info(camera.intrinsics, camera.extrinsics)
    assert info["camera_intrinsics"] == {"fx": 390.5, "fy": 391.25, "cx": 4.2, "cy": 2.9, "width": 8, "height": 6}
    assert info["camera_extrinsics"] == EXTRINSICS
    assert camera.depth_scale == 0.00025


def test_frame_timeout_and_missing_depth_are_clear_errors(realsense):
    camera = _camera(frame_timeout_ms=200)
    camera.connect()
    realsense.timeout_next_read = True
    with pytest.raises(CameraFrameError, match="Camera 'wrist': no frame within 200 ms .*unplugged"):
        camera.read()
    assert realsense.wait_timeouts == [200]
    realsense.timeout_next_read, realsense.drop_depth_next_read = False, True
    with pytest.raises(CameraFrameError, match="lacks its colour or depth frame"):
        camera.read()


def test_missing_pyrealsense2_and_unknown_serial_are_clear(realsense, monkeypatch):
    config = RealSenseRGBDCameraConfig(serial_number_or_name="nope", extrinsics=EXTRINSICS)
    unknown = RealSenseRGBDCamera("wrist", config)
    with pytest.raises(ConnectionError, match="no RealSense matches 'nope'.*D435 \\(serial 123456789\\)"):
        unknown.connect()
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    with pytest.raises(ImportError, match="pip install 'lerobot_policy_vgdp\\[real\\]'"):
        _camera().connect()


def test_a_dropped_frame_mid_episode_stops_the_real_arm(realsense, franky):  # noqa: F811  (the fixture)
    cameras = {"wrist": RealSenseRGBDCameraConfig(serial_number_or_name=SERIAL, extrinsics=EXTRINSICS,
                                                  width=WIDTH, height=HEIGHT)}
    robot = Franka(FrankaConfig(backend="franky", robot_ip="172.16.0.2", cameras=cameras))
    robot.connect()
    arm = FakeFrankyRobot.instances[0]
    observation = robot.get_observation()
    assert observation["wrist_depth"].shape == (HEIGHT, WIDTH, 1)
    robot.send_action({**{f"joint_{i}.pos": float(q) for i, q in enumerate(arm.current_joint_state.position, 1)},
                       "gripper.pos": 0.08})
    realsense.timeout_next_read = True
    with pytest.raises(CameraFrameError, match="Camera 'wrist': no frame within 500 ms"):
        robot.get_observation()
    assert arm.joined == 1, "the arm was not held after the dropped frame"
    robot.disconnect()
    assert realsense.stopped and not robot.is_connected
