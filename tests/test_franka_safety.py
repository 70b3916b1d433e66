"""The Franka safety layer: per-model joint limits, the start-offset check, the workspace box and table plane
(with the forward kinematics checked against franky's model), and configurable collision thresholds."""

import time

import numpy as np
import pytest

from lerobot_vgdp.franka_conventions import (
    FR3_JOINT_LIMITS,
    GRIPPER_MAX_WIDTH,
    HOME_QPOS,
    MOTOR_NAMES,
    PANDA_JOINT_LIMITS,
)
from lerobot_vgdp.robots.franka import FrankaConfig, UnsafeActionError
from lerobot_vgdp.robots.franka.command_log import read_command_log
from lerobot_vgdp.robots.franka.franka import Franka
from lerobot_vgdp.robots.franka.kinematics import checked_points, tcp_pose
from lerobot_vgdp.robots.franka.safety import Workspace, keep_in_workspace, limit_targets

# Simulated hardware answers in real time from a thread: two devices on 2 cores starve each other
# (tests/conftest.py, "simulated_hardware").
pytestmark = pytest.mark.xdist_group("simulated_hardware")

BOX = Workspace(box_min=np.array([0.2, -0.4, 0.1]), box_max=np.array([0.6, 0.4, 0.8]), table_z=0.005)


def _action(vector) -> dict[str, float]:
    return dict(zip(MOTOR_NAMES, map(float, vector), strict=True))


def test_datasheet_joint_limits_per_model():
    # Franka's datasheets: the FR3's joint 6 starts at 0.5445 rad, the Panda's at -0.0175; joint 4 tops out at
    # -0.1518 (FR3) and -0.0698 (Panda).
    np.testing.assert_allclose(FR3_JOINT_LIMITS[5], [0.5445, 4.5169])
    np.testing.assert_allclose(FR3_JOINT_LIMITS[3], [-3.0421, -0.1518])
    np.testing.assert_allclose(PANDA_JOINT_LIMITS[5], [-0.0175, 3.7525])
    measured = np.append(HOME_QPOS, 0.0)
    measured[5] = 0.6
    requested = measured.copy()
    requested[5] = 0.0
    fr3 = limit_targets(requested, measured, 0.2, 0.01, FR3_JOINT_LIMITS)
    panda = limit_targets(requested, measured, 0.2, 0.01, PANDA_JOINT_LIMITS)
    assert fr3[5] == pytest.approx(0.5545) and panda[5] == pytest.approx(0.4)


def test_the_robot_uses_its_models_limits():
    fr3 = Franka(FrankaConfig(backend="franky", robot_ip="172.16.0.2", model="fr3", cameras={}))
    panda = Franka(FrankaConfig(backend="franky", robot_ip="172.16.0.2", model="panda", cameras={}))
    np.testing.assert_array_equal(fr3.joint_limits, FR3_JOINT_LIMITS)
    np.testing.assert_array_equal(panda.joint_limits, PANDA_JOINT_LIMITS)
    # No model given: only what both arms can reach, e.g. joint 6 from the FR3's low end to the Panda's high end.
    unknown = Franka(FrankaConfig(backend="franky", robot_ip="172.16.0.2", cameras={})).joint_limits
    np.testing.assert_allclose(unknown[5], [0.5445, 3.7525])
    assert np.all(unknown[:, 0] >= np.maximum(FR3_JOINT_LIMITS[:, 0], PANDA_JOINT_LIMITS[:, 0]))
    assert np.all(unknown[:, 1] <= np.minimum(FR3_JOINT_LIMITS[:, 1], PANDA_JOINT_LIMITS[:, 1]))


def test_forward_kinematics_matches_frankys_model():
    franky = pytest.importorskip("franky")
    pytest.importorskip("franky_sim")
    from lerobot_vgdp.robots.franka.simulated_franka import SimulatedFranka
    from lerobot_vgdp.scheduling import thread_scheduling_kept

    rng = np.random.default_rng(0)
    with SimulatedFranka() as sim:
        with thread_scheduling_kept():  # else this test's thread, and all later tests', ran at SCHED_FIFO 99
            robot = franky.Robot(sim.hostname, realtime_config=franky.RealtimeConfig.Ignore)
        flange_to_ee = franky.Affine(np.array(robot.state.F_T_EE.matrix))
        for _ in range(5):
            joints = FR3_JOINT_LIMITS[:, 0] + rng.random(7) * np.ptp(FR3_JOINT_LIMITS, axis=1)
            theirs = robot.model.pose(franky.Frame.EndEffector, joints.tolist(), flange_to_ee, franky.Affine())
            np.testing.assert_allclose(tcp_pose(joints), np.array(theirs.matrix), atol=1e-6)


def _joints_with_tcp_z(z: float, x: float = 0.45) -> np.ndarray:
    """The home pose with shoulder and elbow (joints 2 and 4) moved so that the TCP is at (x, 0, z)."""
    joints = HOME_QPOS.copy()
    for _ in range(50):
        error = tcp_pose(joints)[[0, 2], 3] - [x, z]
        if np.abs(error).max() < 1e-5:
            return joints
        jacobian = np.empty((2, 2))
        for column, index in enumerate((1, 3)):
            nudged = joints.copy()
            nudged[index] += 1e-6
            jacobian[:, column] = (tcp_pose(nudged)[[0, 2], 3] - tcp_pose(joints)[[0, 2], 3]) / 1e-6
        joints[[1, 3]] -= np.linalg.solve(jacobian, error)
    raise AssertionError(f"no pose puts the TCP at x={x}, z={z}")


def test_a_step_out_of_the_box_stops_at_the_boundary():
    inside = _joints_with_tcp_z(0.15)
    below = _joints_with_tcp_z(0.05)  # under the box floor (0.1 m)
    sent, cut = keep_in_workspace(np.append(below, 0.04), np.append(inside, 0.04), BOX)
    assert "tool centre point z=" in cut and "outside the workspace box" in cut
    assert tcp_pose(sent[:7])[2, 3] == pytest.approx(0.1, abs=0.002)
    assert sent[7] == 0.04  # the gripper command is kept
    unchanged, cut = keep_in_workspace(np.append(inside, 0.04), np.append(inside, 0.04), BOX)
    assert cut == "" and np.array_equal(unchanged[:7], inside)


def test_from_outside_only_moves_back_towards_the_box_are_allowed():
    low, lower, higher = _joints_with_tcp_z(0.05), _joints_with_tcp_z(0.03), _joints_with_tcp_z(0.07)
    held, cut = keep_in_workspace(np.append(lower, 0.0), np.append(low, 0.0), BOX)
    np.testing.assert_array_equal(held[:7], low)
    assert cut
    back, cut = keep_in_workspace(np.append(higher, 0.0), np.append(low, 0.0), BOX)
    np.testing.assert_array_equal(back[:7], higher)
    assert cut == ""


def test_the_table_plane_guards_the_whole_arm():
    # A box reaching below the table: the table plane still stops the hand.
    table_only = Workspace(np.array([-1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.5]), table_z=0.02)
    start = _joints_with_tcp_z(0.1)
    sent, cut = keep_in_workspace(np.append(_joints_with_tcp_z(-0.05), 0.0), np.append(start, 0.0), table_only)
    assert "below the table limit 0.020 m" in cut
    assert min(point[2] for point in checked_points(sent[:7]).values()) == pytest.approx(0.02, abs=0.002)
    # The hand turned up, the elbow low: the fingertips are far above a table that the elbow is below.
    hand_up = HOME_QPOS.copy()
    hand_up[5] = 4.5
    points = checked_points(hand_up)
    assert points["tcp"][2] > 0.9 and points["elbow"][2] < 0.62
    violation, where = Workspace(table_only.box_min, table_only.box_max, table_z=0.65).violation(hand_up)
    assert violation == pytest.approx(0.65 - points["elbow"][2]) and where.startswith("elbow z=")


def test_the_first_action_must_start_near_the_arm(sim, connect):
    robot = connect()
    robot.get_observation()
    far = np.append(HOME_QPOS + np.array([0, 0, 0, 0.9, 0, 0, 0]), GRIPPER_MAX_WIDTH)
    with pytest.raises(UnsafeActionError, match=r"joint_4.pos: requested -1.456, arm at -2.356 \(0.90 rad apart\)"):
        robot.send_action(_action(far))
    assert sim.gripper_commands == []
    near = np.append(HOME_QPOS + 0.3, GRIPPER_MAX_WIDTH)
    robot.send_action(_action(near))  # within 0.8 rad: accepted, and ramped by the step limit
    robot.get_observation()
    robot.send_action(_action(far))  # only the first action is checked
    robot.disconnect()


def _lowest_point(joints) -> float:
    return min(point[2] for point in checked_points(np.asarray(joints)[:7]).values())


def test_the_arm_stops_at_the_table(sim, connect, tmp_path):
    # The TCP starts 0.487 m above the base, the table limit is at 0.45 m (0.44 m + the 0.01 m clearance), the
    # requested pose lowers the TCP to 0.34 m.
    log_path = tmp_path / "commands.jsonl"
    robot = connect(table_height_m=0.44, command_log_path=log_path)
    lowered = HOME_QPOS + np.array([0, 0.2, 0, -0.2, 0, 0, 0])
    assert tcp_pose(lowered)[2, 3] < 0.35
    for step in range(90):
        robot.get_observation()
        robot.send_action(_action(np.append(HOME_QPOS if step == 0 else lowered, GRIPPER_MAX_WIDTH)))
        time.sleep(0.03)
    # The simulated controller tracks the last target in its own thread, which a loaded machine slows: wait for it
    # to arrive (bounded) rather than for a fixed time.
    deadline = time.monotonic() + 10.0
    while _lowest_point(sim.joint_positions) >= 0.46 and time.monotonic() < deadline:
        robot.get_observation()
        time.sleep(0.05)
    robot.disconnect()
    records = read_command_log(log_path)
    # Every target the arm was sent stays above the limit, or, once the moving arm has overrun it (its braking
    # distance plus the simulated arm's tracking lag: 3-15 mm here, several cm on a loaded machine), no lower than
    # where the arm already is.
    for record in records:
        floor = min(0.45, _lowest_point(record["measured"]))
        assert _lowest_point(record["sent"]) > floor - 0.002, record
    assert min(_lowest_point(record["sent"]) for record in records) < 0.452, "the targets never reached the limit"
    assert _lowest_point(records[-1]["requested"]) < 0.35  # what was asked for lay 10 cm below it
    assert _lowest_point(sim.joint_positions) < 0.46, "the arm did not come down to the limit"


def test_collision_thresholds_reach_the_controller(sim, connect):
    robot = connect(collision_torque_thresholds_nm=[40, 40, 36, 36, 32, 28, 24],
                   collision_force_thresholds_n=[50, 50, 50, 40, 40, 40])
    assert sim.collision_thresholds == ([40, 40, 36, 36, 32, 28, 24], [50, 50, 50, 40, 40, 40])
    robot.disconnect()
