"""Franka robot: safety layer, config and the franky backend, driven through franky against the simulated Franka.

The simulated Franka (:mod:`lerobot_vgdp.robots.franka.simulated_franka`, franky-sim) serves libfranka's
protocol on a loopback address, so franky, libfranka and their sockets run for real; only the arm is simulated.
The ``franky`` fixture (a fake franky module) is kept for tests/test_rgbd_camera_realsense.py, which tests the
camera path on an arm that does not move; no test here uses it.
"""

import os
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest

from lerobot_vgdp.cameras.configs import MujocoRGBDCameraConfig
from lerobot_vgdp.franka_conventions import FR3_JOINT_LIMITS, GRIPPER_MAX_WIDTH, HOME_QPOS, MOTOR_NAMES
from lerobot_vgdp.lerobot_compat import is_lerobot_07
from lerobot_vgdp.robots.franka import FrankaConfig, StaleObservationError, UnsafeActionError
from lerobot_vgdp.robots.franka.command_log import read_command_log
from lerobot_vgdp.robots.franka.franka import Franka
from lerobot_vgdp.robots.franka.simulated_franka import SimulatedFranka

# Simulated hardware answers in real time from a thread: two devices on 2 cores starve each other
# (tests/conftest.py, "simulated_hardware").
pytestmark = pytest.mark.xdist_group("simulated_hardware")


class FakeJointState:
    def __init__(self, position):
        self.position = np.array(position)


class FakeFrankyRobot:
    """Stands in for ``franky.Robot`` where no simulated arm is wanted (tests/test_rgbd_camera_realsense.py
    drives the camera path with it): joints stay where they are, motions are recorded, joins counted."""

    instances: list["FakeFrankyRobot"] = []

    def __init__(self, ip, realtime_config=None):
        self.ip, self.motions, self.joined, self.has_errors = ip, [], 0, False
        self.relative_dynamics_factor = 1.0
        self.current_joint_state = FakeJointState(HOME_QPOS)
        self.state = types.SimpleNamespace(last_motion_errors=[])
        FakeFrankyRobot.instances.append(self)

    def recover_from_errors(self):
        return True

    def set_collision_behavior(self, torques, forces):
        self.collision_behavior = (torques, forces)

    def move(self, motion, asynchronous=False):
        self.motions.append(motion)

    def join_motion(self, timeout=None):  # franky's signature: True when the motion ended within the timeout
        self.joined += 1
        return True


class FakeGripper:
    """``franky.Gripper`` at rest: its commands block for as long as the fingers travel (speed 0 = not at all)."""

    def __init__(self, ip):
        self.width = GRIPPER_MAX_WIDTH

    def move(self, width, speed):
        time.sleep(abs(self.width - width) / max(speed, 1e-3))
        self.width = width
        return True

    def grasp(self, width, speed, force, epsilon_inner=0.005, epsilon_outer=0.005):
        return self.move(width, speed)

    def stop(self):
        return True


@pytest.fixture
def franky(monkeypatch):
    module = types.ModuleType("franky")
    module.Robot, module.Gripper = FakeFrankyRobot, FakeGripper
    module.JointMotion = lambda target: types.SimpleNamespace(target=target)
    module.JointStopMotion = lambda: types.SimpleNamespace(target=None)
    module.RealtimeConfig = types.SimpleNamespace(Enforce="enforce", Ignore="ignore")
    module.Exception = type("FrankyException", (Exception,), {})
    module.RealtimeException = module.IncompatibleVersionException = type("FrankyRealtime", (module.Exception,), {})
    monkeypatch.setitem(sys.modules, "franky", module)
    FakeFrankyRobot.instances.clear()
    return module


def _action(vector) -> dict[str, float]:
    return dict(zip(MOTOR_NAMES, map(float, vector), strict=True))


def _wait_until_still(sim: SimulatedFranka, timeout_s: float = 5.0, moved_from: np.ndarray | None = None) -> np.ndarray:
    """The joint positions once the arm has not moved for 0.3 s (a jerk-limited start is slow to show).

    With ``moved_from``, only once it has also left that pose: on a loaded machine the simulated arm may not
    have started within 0.3 s of the command.
    """
    previous, still_since, deadline = sim.joint_positions, time.monotonic(), time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        time.sleep(0.05)
        current = sim.joint_positions
        if np.abs(current - previous).max() > 2e-4:
            previous, still_since = current, time.monotonic()
        elif time.monotonic() - still_since > 0.3 and (moved_from is None or np.abs(current - moved_from).max() > 2e-4):
            return current
    raise AssertionError(f"the arm still moves (or never left {moved_from}) after {timeout_s} s")


def test_first_move_ramps_and_targets_are_clamped(sim, connect):
    robot = connect(max_joint_step_rad=0.05)
    assert sim.collision_thresholds == ([20.0] * 7, [30.0] * 6)  # franky's defaults, set explicitly
    robot.get_observation()
    sent = robot.send_action(_action(np.append(HOME_QPOS + 0.3, 0.5)))
    np.testing.assert_allclose(list(sent.values())[:7], HOME_QPOS + 0.05, atol=1e-3)
    assert sent["gripper.pos"] == GRIPPER_MAX_WIDTH
    reached = _wait_until_still(sim, timeout_s=20.0, moved_from=HOME_QPOS)
    np.testing.assert_allclose(reached, HOME_QPOS + 0.05, atol=0.01)  # the arm went there, and no further
    robot.disconnect()


def test_joint_limits_win_over_the_step_near_a_limit():
    pytest.importorskip("franky_sim", reason="the simulated Franka needs franky-sim (test extra)")
    start = HOME_QPOS.copy()
    start[0] = FR3_JOINT_LIMITS[0, 1] - 0.005
    with SimulatedFranka(initial_joints=start) as sim:
        robot = Franka(FrankaConfig(backend="franky", robot_ip=sim.hostname, model="fr3", realtime=False, cameras={}))
        robot.connect()
        try:
            robot.get_observation()
            sent = robot.send_action(_action(np.append(start + 0.04, 0.0)))
            assert sent["joint_1.pos"] == pytest.approx(FR3_JOINT_LIMITS[0, 1] - 0.01)
        finally:
            robot.disconnect()


def test_nan_and_missing_actions_are_refused_and_the_arm_holds(sim, connect):
    robot = connect()
    robot.get_observation()
    robot.send_action(_action(np.append(HOME_QPOS + 0.05, 0.08)))
    time.sleep(0.05)  # moving
    robot.get_observation()
    with pytest.raises(UnsafeActionError, match=r"non-finite values for \['joint_3.pos'\]"):
        robot.send_action(_action([0, 0, np.nan, 0, 0, 0, 0, 0]))
    held = _wait_until_still(sim)
    assert np.abs(held - (HOME_QPOS + 0.05)).max() > 0.005, "the arm kept driving to the old target"
    with pytest.raises(UnsafeActionError, match="lacks \\['gripper.pos'\\]"):
        robot.send_action(dict.fromkeys(MOTOR_NAMES[:7], 0.0))
    robot.disconnect()


def test_stale_observation_stops_the_arm(sim, connect):
    robot = connect(max_observation_age_s=0.05)
    with pytest.raises(StaleObservationError, match="before any get_observation"):
        robot.send_action(_action(np.append(HOME_QPOS, 0.04)))
    robot.get_observation()
    time.sleep(0.08)
    with pytest.raises(StaleObservationError, match=r"observation is [0-9]+\.[0-9]{3} s old"):
        robot.send_action(_action(np.append(HOME_QPOS, 0.04)))
    np.testing.assert_allclose(_wait_until_still(sim), HOME_QPOS, atol=1e-3)
    robot.disconnect()


def test_ctrl_c_mid_command_holds_and_disconnect_stops(sim, connect, monkeypatch):
    robot = connect(max_joint_step_rad=0.2)
    command = robot.backend.command

    def command_then_ctrl_c(targets):
        command(targets)
        raise KeyboardInterrupt  # Ctrl-C arrives right after the target went out

    monkeypatch.setattr(robot.backend, "command", command_then_ctrl_c)
    robot.get_observation()
    with pytest.raises(KeyboardInterrupt):
        robot.send_action(_action(np.append(HOME_QPOS + 0.2, 0.08)))
    held = _wait_until_still(sim)
    assert np.abs(held - (HOME_QPOS + 0.2)).max() > 0.05, "the arm went on to the interrupted target"
    robot.disconnect()
    assert not robot.is_connected


def test_lerobot_07_rollout_holds_the_arm_through_the_robots_hold(sim, connect):
    # LeRobot 0.7's rollout wraps the robot and calls hold() while no action is due (the policy still computing).
    if not is_lerobot_07():
        pytest.skip("LeRobot 0.6's rollout never holds the arm")
    from lerobot.rollout import robot_wrapper

    robot = connect(max_joint_step_rad=0.2)
    wrapper = robot_wrapper.ThreadSafeRobot(robot)
    wrapper.configure_hold()  # what lerobot-rollout does first; raises for a robot that cannot hold
    assert wrapper.supports_command_hold
    wrapper.get_observation()
    wrapper.send_action(_action(np.append(HOME_QPOS + 0.2, GRIPPER_MAX_WIDTH)))
    time.sleep(0.1)  # moving
    wrapper.hold()
    held = _wait_until_still(sim)
    assert np.abs(held - (HOME_QPOS + 0.2)).max() > 0.05, "the arm went on to its target instead of holding"
    assert wrapper.hardware_failure is None
    robot.disconnect()


def test_connection_failure_and_missing_library_are_clear(monkeypatch):
    pytest.importorskip("franky", reason="the franky backend's tests need franky-control (test extra)")
    # Nothing listens on this loopback address: libfranka's connect is refused at once.
    with pytest.raises(ConnectionError, match="could not connect to the control box at 127.0.99.1"):
        Franka(FrankaConfig(backend="franky", robot_ip="127.0.99.1", model="fr3", realtime=False, cameras={})).connect()
    monkeypatch.setitem(sys.modules, "franky", None)
    with pytest.raises(ImportError, match=r"pip install 'lerobot_policy_vgdp\[real\]'"):
        Franka(FrankaConfig(backend="franky", robot_ip="127.0.99.1", model="fr3", cameras={})).connect()


def test_realtime_is_enforced_by_default(sim):
    # libfranka refuses a kernel without real-time capabilities (its check: /sys/kernel/realtime or PREEMPT_RT).
    if Path("/sys/kernel/realtime").exists() or "PREEMPT_RT" in os.uname().version:
        pytest.skip("this machine runs a real-time kernel, so franky connects")
    with pytest.raises(ConnectionError, match="real-time scheduling.*'realtime' group"):
        Franka(FrankaConfig(backend="franky", robot_ip=sim.hostname, model="fr3", cameras={})).connect()


def test_config_rejects_inconsistent_backends():
    with pytest.raises(ValueError, match="--robot.robot_ip must be the FCI address"):
        FrankaConfig(backend="franky", cameras={})
    with pytest.raises(ValueError, match="simulated \\(mujoco_rgbd\\) but the backend is franky"):
        FrankaConfig(backend="franky", robot_ip="1.2.3.4", cameras={"front": MujocoRGBDCameraConfig()})
    # No camera unless given on the real arm (teleoperation and replay need none); the simulated arm renders one.
    assert FrankaConfig(backend="franky", robot_ip="1.2.3.4").cameras == {}
    assert list(FrankaConfig().cameras) == ["front"]
    with pytest.raises(ValueError, match=r"--robot.model must be one of \('panda', 'fr3'\).*; got 'fer'"):
        FrankaConfig(backend="franky", robot_ip="1.2.3.4", cameras={}, model="fer")
    # A real arm's model may be left out (the safety layer then keeps to the limits both share); the simulated arm
    # is a Panda.
    assert FrankaConfig(backend="franky", robot_ip="1.2.3.4", cameras={}).model is None
    assert FrankaConfig().model == "panda"
    with pytest.raises(ValueError, match="--robot.model must be 'panda' \\(the mujoco backend simulates a Panda\\)"):
        FrankaConfig(model="fr3")
    with pytest.raises(ValueError, match="--robot.backend must be one of"):
        FrankaConfig(backend="ros")
    with pytest.raises(ValueError, match=r"--robot.collision_torque_thresholds_nm must be 7 positive values; got \[5"):
        FrankaConfig(collision_torque_thresholds_nm=[5.0] * 6)
    with pytest.raises(ValueError, match=r"--robot.on_motion_error must be one of \('stop', 'recover'\); got 'x'"):
        FrankaConfig(on_motion_error="x")
    with pytest.raises(ValueError, match="min < max on every axis"):
        FrankaConfig(workspace_min_m=[0.5, 0, 0], workspace_max_m=[0.4, 1, 1])


def test_lerobot_makes_the_robot_from_its_config():
    from lerobot.robots.utils import make_robot_from_config

    # The package exports only the config (cheap to import); LeRobot finds the class in franka.franka.
    config = FrankaConfig(backend="franky", robot_ip="172.16.0.2", model="fr3", cameras={})
    assert type(make_robot_from_config(config)) is Franka


def test_command_log_records_what_reached_the_arm(sim, connect, tmp_path):
    log_path = tmp_path / "logs" / "commands.jsonl"
    robot = connect(max_joint_step_rad=0.05, command_log_path=log_path)
    robot.get_observation()
    robot.send_action(_action(np.append(HOME_QPOS + 0.5, 0.5)))
    with pytest.raises(UnsafeActionError):
        robot.send_action(_action([np.nan] * 8))
    robot.disconnect()
    with open(log_path, "a") as file:
        file.write('{"t": 1.0, "meas')  # a crash mid-write
    (record,) = read_command_log(log_path)
    np.testing.assert_allclose(record["measured"][:7], HOME_QPOS, atol=1e-3)
    np.testing.assert_allclose(record["requested"], np.append(HOME_QPOS + 0.5, 0.5))
    np.testing.assert_allclose(record["sent"], np.append(np.array(record["measured"][:7]) + 0.05, GRIPPER_MAX_WIDTH))
    log_path.write_text('{"t": 1.0}\nnot json\n{"t": 2.0}\n')
    with pytest.raises(ValueError, match="line 2 is not JSON"):
        read_command_log(log_path)
