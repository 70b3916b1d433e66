"""Franka robot: safety layer and the franky backend, with the franky library faked at its objects."""

import sys
import time
import types

import numpy as np
import pytest

from lerobot_vgdp.franka_conventions import GRIPPER_MAX_WIDTH, HOME_QPOS, JOINT_LIMITS, MOTOR_NAMES
from lerobot_vgdp.robots.franka import FrankaConfig, StaleObservationError, UnsafeActionError
from lerobot_vgdp.robots.franka.command_log import read_command_log
from lerobot_vgdp.robots.franka.franka import Franka


class FakeJointState:
    def __init__(self, position):
        self.position = np.array(position)


class FakeFrankyRobot:
    """Stands in for ``franky.Robot``: joints jump to each commanded target."""

    instances: list["FakeFrankyRobot"] = []

    def __init__(self, ip):
        self.ip, self.motions, self.joined, self.recovered = ip, [], 0, False
        self.relative_dynamics_factor = 1.0
        self.current_joint_state = FakeJointState(HOME_QPOS)
        self.fail_next_move: BaseException | None = None
        FakeFrankyRobot.instances.append(self)

    def recover_from_errors(self):
        self.recovered = True

    def move(self, motion, asynchronous=False):
        if self.fail_next_move is not None:
            error, self.fail_next_move = self.fail_next_move, None
            raise error
        self.motions.append(np.array(motion.target))

    def join_motion(self):
        self.joined += 1


class FakeGripper:
    def __init__(self, ip):
        self.width, self.commands = GRIPPER_MAX_WIDTH, []

    def move_async(self, width, speed):
        self.commands.append((width, speed))


@pytest.fixture
def franky(monkeypatch):
    module = types.ModuleType("franky")
    module.Robot, module.Gripper = FakeFrankyRobot, FakeGripper
    module.JointMotion = lambda target: types.SimpleNamespace(target=target)
    monkeypatch.setitem(sys.modules, "franky", module)
    FakeFrankyRobot.instances.clear()
    return module


def _robot(**overrides) -> Franka:
    config = FrankaConfig(backend="franky", robot_ip="172.16.0.2", cameras={}, **overrides)
    robot = Franka(config)
    robot.connect()
    return robot


def _action(vector) -> dict[str, float]:
    return dict(zip(MOTOR_NAMES, map(float, vector), strict=True))


def test_first_move_ramps_and_targets_are_clamped(franky):
    robot = _robot(max_joint_step_rad=0.05)
    arm = FakeFrankyRobot.instances[0]
    assert arm.recovered and arm.relative_dynamics_factor == 0.1
    far = np.append(HOME_QPOS + 1.0, 0.5)
    robot.get_observation()
    sent = robot.send_action(_action(far))
    np.testing.assert_allclose(arm.motions[-1], HOME_QPOS + 0.05)
    assert sent["gripper.pos"] == GRIPPER_MAX_WIDTH
    # Near a limit the limit wins over the step.
    arm.current_joint_state = FakeJointState(np.append(JOINT_LIMITS[0, 1] - 0.005, HOME_QPOS[1:]))
    robot.get_observation()
    robot.send_action(_action(np.append(JOINT_LIMITS[:, 1] + 1.0, 0.0)))
    assert arm.motions[-1][0] == pytest.approx(JOINT_LIMITS[0, 1] - 0.01)
    robot.disconnect()


def test_nan_and_missing_actions_are_refused_and_the_arm_holds(franky):
    robot = _robot()
    arm = FakeFrankyRobot.instances[0]
    robot.get_observation()
    with pytest.raises(UnsafeActionError, match=r"non-finite values for \['joint_3.pos'\]"):
        robot.send_action(_action([0, 0, np.nan, 0, 0, 0, 0, 0]))
    np.testing.assert_allclose(arm.motions[-1], HOME_QPOS)  # hold = move to the current pose
    assert arm.joined == 1
    with pytest.raises(UnsafeActionError, match="lacks \\['gripper.pos'\\]"):
        robot.send_action(dict.fromkeys(MOTOR_NAMES[:7], 0.0))
    robot.disconnect()


def test_stale_observation_stops_the_arm(franky):
    robot = _robot(max_observation_age_s=0.05)
    arm = FakeFrankyRobot.instances[0]
    with pytest.raises(StaleObservationError, match="before any get_observation"):
        robot.send_action(_action(np.append(HOME_QPOS, 0.04)))
    robot.get_observation()
    time.sleep(0.08)
    with pytest.raises(StaleObservationError, match="observation is 0.0[0-9]+ s old"):
        robot.send_action(_action(np.append(HOME_QPOS, 0.04)))
    assert arm.joined == 2
    robot.disconnect()


def test_ctrl_c_mid_command_holds_and_disconnect_stops(franky):
    robot = _robot()
    arm = FakeFrankyRobot.instances[0]
    robot.get_observation()
    arm.fail_next_move = KeyboardInterrupt()
    with pytest.raises(KeyboardInterrupt):
        robot.send_action(_action(np.append(HOME_QPOS, 0.04)))
    assert arm.joined == 1
    robot.disconnect()
    assert arm.joined == 2 and not robot.is_connected


def test_connection_failure_and_missing_library_are_clear(franky, monkeypatch):
    def unreachable(ip):
        raise RuntimeError("libfranka: Connection timeout")

    monkeypatch.setattr(franky, "Robot", unreachable)
    with pytest.raises(ConnectionError, match="could not connect to the control box at 172.16.0.2"):
        _robot()
    monkeypatch.setitem(sys.modules, "franky", None)
    with pytest.raises(ImportError, match=r"pip install 'lerobot_policy_vgdp\[real\]'"):
        _robot()


def test_config_rejects_inconsistent_backends():
    with pytest.raises(ValueError, match="needs --robot.robot_ip"):
        FrankaConfig(backend="franky", cameras={})
    with pytest.raises(ValueError, match="simulated \\(mujoco_rgbd\\) but the backend is franky"):
        FrankaConfig(backend="franky", robot_ip="1.2.3.4")
    with pytest.raises(ValueError, match="must be one of"):
        FrankaConfig(backend="ros")


def test_lerobot_makes_the_robot_from_its_config():
    from lerobot.robots.utils import make_robot_from_config

    # The package exports only the config (cheap to import); LeRobot finds the class in franka.franka.
    robot = make_robot_from_config(FrankaConfig(backend="franky", robot_ip="172.16.0.2", cameras={}))
    assert type(robot) is Franka


def test_command_log_records_what_reached_the_arm(franky, tmp_path):
    log_path = tmp_path / "logs" / "commands.jsonl"
    robot = _robot(max_joint_step_rad=0.05, command_log_path=log_path)
    robot.get_observation()
    robot.send_action(_action(np.append(HOME_QPOS + 1.0, 0.5)))
    with pytest.raises(UnsafeActionError):
        robot.send_action(_action([np.nan] * 8))
    robot.disconnect()
    with open(log_path, "a") as file:
        file.write('{"t": 1.0, "meas')  # a crash mid-write
    (record,) = read_command_log(log_path)
    np.testing.assert_allclose(record["measured"][:7], HOME_QPOS)
    np.testing.assert_allclose(record["requested"], np.append(HOME_QPOS + 1.0, 0.5))
    np.testing.assert_allclose(record["sent"], np.append(HOME_QPOS + 0.05, GRIPPER_MAX_WIDTH))
    log_path.write_text('{"t": 1.0}\nnot json\n{"t": 2.0}\n')
    with pytest.raises(ValueError, match="line 2 is not JSON"):
        read_command_log(log_path)
