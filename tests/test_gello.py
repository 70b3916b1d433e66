"""GELLO teleoperator against a simulated Dynamixel chain on a pty (LeRobot's real bus and SDK on top)."""

import builtins
import math

import numpy as np
import pytest

from lerobot_vgdp.franka_conventions import GRIPPER_MAX_WIDTH, HOME_QPOS
from lerobot_vgdp.teleoperators.gello import GelloConfig
from lerobot_vgdp.teleoperators.gello.gello import Gello, GelloReadingError
from lerobot_vgdp.teleoperators.gello.simulated_device import (
    SIMULATED_JOINT_SIGNS,
    SIMULATED_QUARTER_TURNS,
    SimulatedGelloDevice,
    home_pose_ticks,
    ticks_for_pose,
)

# Simulated hardware answers in real time from a thread: two devices on 2 cores starve each other
# (tests/conftest.py, "simulated_hardware").
pytestmark = pytest.mark.xdist_group("simulated_hardware")

TICK = 2 * math.pi / 4096


@pytest.fixture
def device():
    with SimulatedGelloDevice() as simulated:
        yield simulated


def _scripted_input(monkeypatch, device, second_ticks):
    """Answers calibrate()'s two prompts; before the second one the trigger is squeezed."""
    prompts = []

    def answer(prompt):
        prompts.append(prompt)
        if len(prompts) == 2:
            device.set_ticks(second_ticks)
        return ""

    monkeypatch.setattr(builtins, "input", answer)
    return prompts


def _calibrated_gello(device, monkeypatch, tmp_path) -> Gello:
    _scripted_input(monkeypatch, device, ticks_for_pose(HOME_QPOS, 0.0))
    gello = Gello(GelloConfig(port=device.port, id="test", calibration_dir=tmp_path))
    gello.connect()
    device.set_ticks(home_pose_ticks())
    return gello


def test_calibration_recovers_the_build_offsets_and_is_reloaded(device, monkeypatch, tmp_path):
    gello = _calibrated_gello(device, monkeypatch, tmp_path)
    gello.disconnect()
    for index, name in enumerate(f"joint_{i}" for i in range(1, 8)):
        assert gello.calibration[name].homing_offset == SIMULATED_QUARTER_TURNS[index] * 1024
        assert gello.calibration[name].drive_mode == int(SIMULATED_JOINT_SIGNS[index] < 0)
    assert (gello.calibration["gripper"].range_min, gello.calibration["gripper"].range_max) == (2300, 2800)
    assert not list(tmp_path.glob(".*.tmp")), "atomic write left a temp file"

    reloaded = Gello(GelloConfig(port=device.port, id="test", calibration_dir=tmp_path))
    assert reloaded.is_calibrated
    reloaded.connect(calibrate=False)
    np.testing.assert_allclose([reloaded.get_action()[f"joint_{i}.pos"] for i in range(1, 8)], HOME_QPOS, atol=TICK)
    reloaded.disconnect()


def test_calibration_pose_rounding_absorbs_holding_error(device, monkeypatch, tmp_path):
    # Held 0.2 rad off on joint 1: the offset is still the mounted quarter turn, not the holding error.
    held = HOME_QPOS + np.array([0.2, 0, 0, 0, 0, 0, 0])
    device.set_ticks(ticks_for_pose(held, GRIPPER_MAX_WIDTH))
    _scripted_input(monkeypatch, device, ticks_for_pose(held, 0.0))
    gello = Gello(GelloConfig(port=device.port, id="held", calibration_dir=tmp_path))
    gello.connect()
    assert gello.calibration["joint_1"].homing_offset == SIMULATED_QUARTER_TURNS[0] * 1024
    assert gello.get_action()["joint_1.pos"] == pytest.approx(0.2, abs=TICK)
    gello.disconnect()


def test_calibration_refuses_a_pose_far_from_home(device, monkeypatch, tmp_path):
    device.set_ticks(ticks_for_pose(HOME_QPOS + np.array([0, 0, 0, 0.6, 0, 0, 0]), GRIPPER_MAX_WIDTH))
    _scripted_input(monkeypatch, device, ticks_for_pose(HOME_QPOS, 0.0))
    gello = Gello(GelloConfig(port=device.port, id="far", calibration_dir=tmp_path))
    with pytest.raises(RuntimeError, match="joint_4 is .* away from the calibration pose"):
        gello.connect()
    assert not (tmp_path / "far.json").exists()
    gello.disconnect()


def test_calibration_refuses_an_unsqueezed_trigger(device, monkeypatch, tmp_path):
    _scripted_input(monkeypatch, device, home_pose_ticks())
    gello = Gello(GelloConfig(port=device.port, id="lazy", calibration_dir=tmp_path))
    with pytest.raises(RuntimeError, match="trigger moved only 0 ticks"):
        gello.connect()
    gello.disconnect()


def test_action_maps_ticks_to_franka_joints_and_gripper_width(device, monkeypatch, tmp_path):
    gello = _calibrated_gello(device, monkeypatch, tmp_path)
    pose = np.array([0.5, -0.3, -1.0, -1.8, 0.4, 2.2, -0.6])
    for width in (GRIPPER_MAX_WIDTH, 0.03, 0.0):
        device.set_ticks(ticks_for_pose(pose, width))
        action = gello.get_action()
        assert list(action) == [f"joint_{i}.pos" for i in range(1, 8)] + ["gripper.pos"]
        np.testing.assert_allclose([action[f"joint_{i}.pos"] for i in range(1, 8)], pose, atol=TICK)
        assert action["gripper.pos"] == pytest.approx(width, abs=GRIPPER_MAX_WIDTH / 500 + 1e-4)
    gello.disconnect()


def test_reading_outside_the_calibrated_range_is_a_clear_error(device, monkeypatch, tmp_path):
    gello = _calibrated_gello(device, monkeypatch, tmp_path)
    # Joint 2's limit is 1.7628 rad; a slipped horn reads half a turn further.
    device.set_ticks(ticks_for_pose(HOME_QPOS + np.array([0, math.pi, 0, 0, 0, 0, 0]), GRIPPER_MAX_WIDTH))
    with pytest.raises(GelloReadingError, match="joint_2 reads .* outside its calibrated range"):
        gello.get_action()
    device.set_ticks({**home_pose_ticks(), 8: 1500})
    with pytest.raises(GelloReadingError, match="trigger reads 1500 ticks"):
        gello.get_action()
    gello.disconnect()


def test_missing_port_and_unplugged_servo_give_clear_errors(tmp_path):
    with pytest.raises(ConnectionError, match="GELLO: no Dynamixel bus answering on port '/dev/does-not-exist'"):
        Gello(GelloConfig(port="/dev/does-not-exist", calibration_dir=tmp_path)).connect()
    with SimulatedGelloDevice(unplugged_ids=(8,)) as unplugged:
        gello = Gello(GelloConfig(port=unplugged.port, calibration_dir=tmp_path))
        with pytest.raises(ConnectionError, match="Missing motor IDs"):
            gello.connect()
        assert not gello.is_connected, "the port stayed open behind the failed connect"


def test_connect_without_calibration_names_the_calibrate_command(device, tmp_path):
    gello = Gello(GelloConfig(port=device.port, id="new", calibration_dir=tmp_path))
    gello.connect(calibrate=False)  # what lerobot-calibrate does before calling calibrate()
    with pytest.raises(RuntimeError, match="no calibration at .*new.json. Run `lerobot-calibrate --teleop.type=gello"):
        gello.get_action()
    gello.disconnect()


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match=r"--teleop.joint_signs must be \+1 or -1 each; got \[1, 1, 1, 1, 1, 0, 1\]"):
        GelloConfig(port="x", joint_signs=[1, 1, 1, 1, 1, 0, 1])
    with pytest.raises(ValueError, match=r"--teleop.joint_ids must be 7 values .*; got \[1, 2, 3\]"):
        GelloConfig(port="x", joint_ids=[1, 2, 3])
    with pytest.raises(ValueError, match="--teleop.baudrate must be one of .*; got 12345"):
        GelloConfig(port="x", baudrate=12345)
    builds = r"\('standard', 'standard_j2_reversed', 'franka_gello'\)"
    with pytest.raises(ValueError, match=rf"--teleop.build must be one of {builds}; got 'ur5'"):
        GelloConfig(port="x", build="ur5")
    with pytest.raises(ValueError, match="8 distinct Dynamixel ids"):
        GelloConfig(port="x", gripper_id=7)


def test_lerobot_makes_the_teleoperator_from_its_config(tmp_path):
    from lerobot.teleoperators.utils import make_teleoperator_from_config

    # The package exports only the config (cheap to import); LeRobot finds the class in gello.gello.
    assert type(make_teleoperator_from_config(GelloConfig(port="/dev/null", calibration_dir=tmp_path))) is Gello
