"""The franky backend's gripper and error handling, through franky and libfranka against the simulated Franka.

The simulated Franka blocks like the real hand (a ``move`` against an object never returns) and aborts motions
by reflex like the real controller (see :mod:`lerobot_vgdp.robots.franka.simulated_franka`), so these tests
see what a fake that returns at once cannot: a stalled control loop, a buried error, a cleanup that raises.
"""

import logging
import os
import sys
import time

import numpy as np
import pytest

from lerobot_vgdp.franka_conventions import GRIPPER_MAX_WIDTH, HOME_QPOS, MOTOR_NAMES
from lerobot_vgdp.robots.franka import FrankaMotionError, GripperError
from lerobot_vgdp.robots.franka.franka import Franka

pytest.importorskip("franky", reason="the franky backend's tests need franky-control (test extra)")
pytest.importorskip("franky_sim", reason="the simulated Franka needs franky-sim (test extra)")

from test_rgbd_camera_realsense import realsense  # noqa: E402, F401  (the fixture faking pyrealsense2)

from lerobot_vgdp.robots.franka.simulated_franka import SimulatedFranka  # noqa: E402

# A stalled control loop fails the test, not hangs the suite ("signal" cannot interrupt a blocked libfranka call);
# simulated hardware runs on one xdist worker at a time (tests/conftest.py, "simulated_hardware").
pytestmark = [pytest.mark.timeout(90, method="thread"), pytest.mark.xdist_group("simulated_hardware")]
FPS = 30
PERIOD_S = 1 / FPS
OBJECT_WIDTH = 0.03
# The gripper tests hold the arm still, and on a loaded machine franky's planner now and then fails to plan that
# (Ruckig error -111, raised as a motion error): they go on from it, as it is not what they test.
ARM_ERRORS_GO_ON = {"on_motion_error": "recover"}


def _step(robot: Franka, joints: np.ndarray, width: float) -> float:
    """One control-loop step as LeRobot's loops do it: observe, then act. Returns its duration (s)."""
    start = time.perf_counter()
    robot.get_observation()
    robot.send_action(dict(zip(MOTOR_NAMES, np.append(joints, width).tolist(), strict=True)))
    return time.perf_counter() - start


def _run_loop(robot: Franka, seconds: float, width_at, joints_at=lambda t: HOME_QPOS, until=None) -> list[float]:
    """Steps at 30 Hz for ``seconds``; with ``until``, only until it holds, and fails if it never does.

    Whatever the simulated hardware must reach is awaited with ``until`` and a generous ``seconds``: on a loaded
    machine (a torch test on the other xdist worker) the simulator runs slower than the wall clock.
    """
    durations, start = [], time.monotonic()
    while (elapsed := time.monotonic() - start) < seconds:
        if until is not None and until():
            return durations
        durations.append(_step(robot, joints_at(elapsed), width_at(elapsed)))
        time.sleep(max(0.0, PERIOD_S - durations[-1]))
    if until is not None:
        raise AssertionError(f"not reached within {seconds} s of the control loop: {until.__doc__ or until}")
    return durations


def _wait_for(condition, timeout_s: float = 5.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def _scheduling() -> tuple[int, int]:
    return os.sched_getscheduler(0), os.sched_getparam(0).sched_priority


def test_realtime_false_gives_the_connecting_thread_its_scheduling_back(connect):
    # franky's Robot raises its caller to SCHED_FIFO 99 wherever it may, with RealtimeConfig.Ignore too.
    before = _scheduling()
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except PermissionError:
        pytest.skip("no right to real-time scheduling here, so libfranka cannot raise the thread either")
    os.sched_setscheduler(0, before[0], os.sched_param(before[1]))
    connect()  # realtime=False
    assert _scheduling() == before


def test_a_gripper_command_never_delays_a_30_hz_step(sim, connect):
    # Slow fingers (8 s for the full stroke) and a trigger that flips every 0.4 s against an object: each new
    # command finds the previous one running, which is where franky's move_async waits and libfranka blocks.
    robot = connect(gripper_speed=0.01)
    sim.place_object(OBJECT_WIDTH)
    durations = _run_loop(robot, 3.0, lambda t: 0.0 if int(t / 0.4) % 2 == 0 else GRIPPER_MAX_WIDTH,
                          joints_at=lambda t: HOME_QPOS + np.array([0.1 * np.sin(t), 0, 0, 0, 0, 0, 0]))
    # At least the first grasp and the opening that had to stop it (more where the machine keeps up).
    assert [command[0] for command in sim.gripper_commands[:2]] == ["grasp", "move"], sim.gripper_commands
    assert max(durations) < PERIOD_S, f"a step took {max(durations) * 1e3:.1f} ms (> {PERIOD_S * 1e3:.1f} ms)"
    robot.disconnect()


def test_closing_grasps_with_the_force_limit_and_opening_moves(sim, connect):
    robot = connect(gripper_force_n=35.0, **ARM_ERRORS_GO_ON)
    sim.place_object(OBJECT_WIDTH)

    def closed_on_the_object():
        """the fingers closed on the object"""
        return robot.get_observation()["gripper.pos"] == pytest.approx(OBJECT_WIDTH, abs=0.002)

    durations = _run_loop(robot, 15.0, lambda t: 0.0, until=closed_on_the_object)  # trigger squeezed
    assert sim.gripper_commands[-1] == ("grasp", 0.0, 0.05, 35.0, 0.005, GRIPPER_MAX_WIDTH)
    durations += _run_loop(robot, 0.5, lambda t: 0.0)  # held squeezed: the grasp stays on the object
    assert closed_on_the_object()
    sim.remove_object()
    durations += _run_loop(robot, 1.5, lambda t: GRIPPER_MAX_WIDTH)  # released: the hand opens
    assert sim.gripper_commands[-1] == ("move", GRIPPER_MAX_WIDTH, 0.05)
    _wait_for(lambda: robot.get_observation()["gripper.pos"] > GRIPPER_MAX_WIDTH - 0.002, what="the hand to open")
    assert max(durations) < PERIOD_S
    robot.disconnect()


def test_a_running_grasp_gives_way_to_an_opening_target(sim, connect):
    # At 5 mm/s a full grasp takes 16 s; releasing the trigger after 0.5 s must stop it and open the hand now.
    robot = connect(gripper_speed=0.005, **ARM_ERRORS_GO_ON)
    durations = _run_loop(robot, 0.5, lambda t: 0.0)
    closed_to = sim.finger_width
    assert closed_to < GRIPPER_MAX_WIDTH - 0.001, "the grasp did not start"
    durations += _run_loop(robot, 1.0, lambda t: GRIPPER_MAX_WIDTH)
    assert sim.gripper_commands[-1] == ("move", GRIPPER_MAX_WIDTH, 0.005)
    assert sim.finger_width > closed_to, "the hand kept closing instead of opening"
    assert max(durations) < PERIOD_S
    robot.disconnect()


def test_a_gripper_command_that_runs_too_long_is_stopped_once(sim, connect, caplog):
    robot = connect(gripper_speed=0.005, gripper_command_timeout_s=0.4, **ARM_ERRORS_GO_ON)
    _run_loop(robot, 1.5, lambda t: 0.0)
    warnings = [r.getMessage() for r in caplog.records if "still running after 0.4 s" in r.getMessage()]
    assert len(warnings) == 1, warnings  # stopped, and not sent again for the same target
    assert len(sim.gripper_commands) == 1
    width = sim.finger_width
    time.sleep(0.3)
    assert sim.finger_width == pytest.approx(width, abs=2e-4), "the stopped hand still moves"
    robot.disconnect()


def test_gripper_errors_are_reported_not_dropped(sim, connect, caplog):
    # With a narrow outer epsilon, a grasp that stops on the object fails (libfranka: "Command failed!").
    robot = connect(gripper_epsilon_outer_m=0.005, **ARM_ERRORS_GO_ON)
    sim.place_object(OBJECT_WIDTH)
    with pytest.raises(GripperError, match=r"grasp\(0.0000 m\) failed: libfranka gripper: Command failed"):
        _run_loop(robot, 20.0, lambda t: 0.0)  # the error ends the loop; 20 s is for a loaded machine
    assert [r for r in caplog.records if r.levelno == logging.ERROR and "Command failed" in r.getMessage()]
    robot.disconnect()


def _ramp_and_reflex(sim: SimulatedFranka, robot: Franka) -> None:
    """Starts a motion, then the controller aborts it by a reflex (a collision), and franky has seen it: its
    control loop has ended with the error (else, on a loaded machine, the next step may still find the motion
    running and the error would surface a step later)."""
    _step(robot, HOME_QPOS + np.array([0.05, 0, 0, 0, 0, 0, 0]), GRIPPER_MAX_WIDTH)
    sim.trigger_reflex(("cartesian_reflex",))
    arm = robot.backend._robot
    _wait_for(lambda: arm.has_errors and not arm.is_in_control, what="franky to see the reflex")


def test_a_reflex_mid_motion_is_reported_once_and_the_session_stops_cleanly(sim, connect, caplog):
    robot = connect()
    _ramp_and_reflex(sim, robot)
    with pytest.raises(FrankaMotionError, match=r"(?s)motion aborted by reflex.*cartesian_reflex.*recovered") as raised:
        _step(robot, HOME_QPOS + np.array([0.1, 0, 0, 0, 0, 0, 0]), GRIPPER_MAX_WIDTH)
    assert "franky" in type(raised.value.__cause__).__module__  # franky's own ControlException, chained
    assert not sim.in_reflex, "the controller was left in the reflex state"
    robot.disconnect()  # LeRobot's cleanup: must return
    # The hold after the error did not start a motion in the reflex state (which raises "command not possible"
    # and buries the reflex), and nothing else was reported: the error was raised once.
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR], [r.getMessage() for r in caplog.records]


def test_a_reflex_met_while_holding_stops_the_session_at_the_next_step(sim, connect):
    # LeRobot 0.7's rollout holds the arm (robot.hold()) while the policy computes: the reflex surfaces there.
    robot = connect()
    _ramp_and_reflex(sim, robot)
    robot.hold()  # reports and recovers, never raises
    assert not sim.in_reflex
    with pytest.raises(FrankaMotionError, match=r"(?s)motion aborted by reflex.*met while holding the arm"):
        _step(robot, HOME_QPOS + np.array([0.1, 0, 0, 0, 0, 0, 0]), GRIPPER_MAX_WIDTH)
    _step(robot, HOME_QPOS, GRIPPER_MAX_WIDTH)  # raised once: the step after it moves the arm again
    robot.disconnect()


def test_a_hold_that_does_not_end_in_time_is_reported_and_stops_the_session(sim, connect, caplog, monkeypatch):
    # A control loop that never ends the stop motion must not hang LeRobot's loop: here any stop is "too slow".
    from lerobot_vgdp.robots.franka import franky_backend

    monkeypatch.setattr(franky_backend, "HOLD_TIMEOUT_S", 1e-4)
    robot = connect()
    _step(robot, HOME_QPOS + np.array([0.2, 0, 0, 0, 0, 0, 0]), GRIPPER_MAX_WIDTH)
    robot.hold()  # returns
    assert [r for r in caplog.records if r.levelno >= logging.ERROR and "had not ended" in r.getMessage()]
    with pytest.raises(FrankaMotionError, match=r"had not ended 0.0001 s after it started, met while holding"):
        _step(robot, HOME_QPOS, GRIPPER_MAX_WIDTH)


def test_on_motion_error_recover_logs_once_and_goes_on(sim, connect, caplog):
    robot = connect(on_motion_error="recover")
    _ramp_and_reflex(sim, robot)
    target = HOME_QPOS + np.array([0.15, 0, 0, 0, 0, 0, 0])

    def went_on():
        """the arm went on towards its target after the recovery"""
        return sim.joint_positions[0] > 0.1

    _run_loop(robot, 20.0, lambda t: GRIPPER_MAX_WIDTH, joints_at=lambda t: target, until=went_on)
    reports = [r for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(reports) == 1 and "aborted by reflex" in reports[0].getMessage()
    robot.disconnect()


def test_a_planner_failure_is_reported_like_a_reflex_and_the_session_stops_cleanly(sim, connect, caplog):
    # franky raises Ruckig's failure as a plain RuntimeError at the next move. A NaN target sent past
    # Franka.send_action's checks (which refuse it) provokes one through the real franky and libfranka.
    robot = connect()
    robot.backend.command(np.append(np.full(7, np.nan), GRIPPER_MAX_WIDTH))
    arm = robot.backend._robot
    _wait_for(lambda: not arm.is_in_control, what="franky to end the motion")
    with pytest.raises(FrankaMotionError, match=r"Motion planner failed with error code.*this session stops"):
        _step(robot, HOME_QPOS, GRIPPER_MAX_WIDTH)
    _step(robot, HOME_QPOS + np.array([0.05, 0, 0, 0, 0, 0, 0]), GRIPPER_MAX_WIDTH)  # raised once: it moves again
    robot.disconnect()
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR], [r.getMessage() for r in caplog.records]


def test_disconnect_after_an_unreported_error_returns_and_reports_it(sim, connect, caplog):
    # The reflex has not surfaced yet (no step since): disconnect's hold meets it, reports it and recovers.
    robot = connect()
    _ramp_and_reflex(sim, robot)
    robot.disconnect()
    assert not robot.is_connected and not sim.in_reflex
    reports = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(reports) == 1 and "aborted by reflex" in reports[0]


def test_disconnect_returns_when_the_robot_needs_a_manual_recovery(sim, connect, caplog):
    robot = connect()
    sim.refuse_recovery()
    _ramp_and_reflex(sim, robot)
    with pytest.raises(FrankaMotionError, match="Automatic error recovery failed: the robot needs you"):
        _step(robot, HOME_QPOS, GRIPPER_MAX_WIDTH)
    robot.disconnect()  # the robot is still in reflex: disconnect logs and returns
    assert not robot.is_connected and sim.in_reflex
    assert any("needs you" in r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR)


def test_disconnect_closes_everything_when_a_camera_fails_to_close(sim, connect, realsense, caplog,  # noqa: F811
                                                                   monkeypatch):
    # The camera's USB link drops before the session ends: pyrealsense2's stop() raises. LeRobot's cleanup goes on.
    from test_rgbd_camera_realsense import EXTRINSICS, HEIGHT, SERIAL, WIDTH

    from lerobot_vgdp.cameras import RealSenseRGBDCameraConfig

    camera = RealSenseRGBDCameraConfig(serial_number_or_name=SERIAL, extrinsics=EXTRINSICS, width=WIDTH, height=HEIGHT)
    robot = connect(cameras={"wrist": camera})
    robot.get_observation()

    def unplugged(self):
        raise RuntimeError("No device connected")

    monkeypatch.setattr(sys.modules["pyrealsense2"].pipeline, "stop", unplugged)
    robot.disconnect()
    assert not robot.is_connected and robot.backend._robot is None
    assert any("closing camera 'wrist' failed" in r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR)
