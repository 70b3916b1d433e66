"""GELLO as gello_software sets it up: baud rate, motor setup (ids, baud), sign presets and its offsets.

Against the simulated Dynamixel chain on a pty, whose servos answer only at their own baud rate and keep id and
baud in their memory like real XL330s; LeRobot's bus and the Dynamixel SDK run on top, unmodified.
"""

import builtins
import json
import math

import numpy as np
import pytest

from lerobot_vgdp.franka_conventions import GRIPPER_MAX_WIDTH, HOME_QPOS, JOINT_LIMITS
from lerobot_vgdp.teleoperators.gello import GelloConfig
from lerobot_vgdp.teleoperators.gello.config_gello import JOINT_SIGN_PRESETS
from lerobot_vgdp.teleoperators.gello.gello import Gello
from lerobot_vgdp.teleoperators.gello.simulated_device import (
    SIMULATED_JOINT_SIGNS,
    SIMULATED_QUARTER_TURNS,
    SimulatedGelloDevice,
    ticks_for_pose,
)

# Simulated hardware answers in real time from a thread: two devices on 2 cores starve each other
# (tests/conftest.py, "simulated_hardware").
pytestmark = pytest.mark.xdist_group("simulated_hardware")

TICK = 2 * math.pi / 4096
POSE = np.array([0.5, -0.3, -1.0, -1.8, 0.4, 2.2, -0.6])


def _answer_prompts(monkeypatch, before_each_answer):
    """Answers ``input()`` prompts; ``before_each_answer(n, prompt)`` acts first (e.g. moves GELLO)."""
    prompts = []

    def answer(prompt):
        prompts.append(prompt)
        before_each_answer(len(prompts), prompt)
        return ""

    monkeypatch.setattr(builtins, "input", answer)
    return prompts


def _calibrate(device, monkeypatch, config: GelloConfig) -> Gello:
    squeezed = {**ticks_for_pose(np.asarray(config.calibration_pose), 0.0, signs=tuple(config.joint_signs))}
    _answer_prompts(monkeypatch, lambda n, prompt: device.set_ticks(squeezed) if n == 2 else None)
    gello = Gello(config)
    gello.connect()
    return gello


def test_the_default_baud_rate_is_gello_softwares():
    assert GelloConfig(port="x").baudrate == 57_600


def test_a_gello_at_another_baud_rate_is_named_and_reachable(tmp_path):
    with SimulatedGelloDevice(baudrate=1_000_000) as device:
        hint = r"at 57600 baud.*answer at 1000000 baud: pass --teleop.baudrate=1000000"
        with pytest.raises(ConnectionError, match=hint):
            Gello(GelloConfig(port=device.port, calibration_dir=tmp_path)).connect()
        gello = Gello(GelloConfig(port=device.port, baudrate=1_000_000, calibration_dir=tmp_path))
        gello.connect(calibrate=False)
        assert set(gello.bus.sync_read("Present_Position", normalize=False)) == set(gello.bus.motors)
        gello.disconnect()


def test_setup_motors_writes_ids_and_baud_one_servo_at_a_time(monkeypatch, tmp_path, capsys):
    # Eight factory-new XL330s: every one is id 1 at 57,600 baud. As LeRobot's setup asks, one is plugged in at a time.
    with SimulatedGelloDevice(factory_new=True) as device:
        config = GelloConfig(port=device.port, baudrate=115_200, calibration_dir=tmp_path)
        gello = Gello(config)
        order = list(reversed(list(gello.bus.motors)))  # LeRobot's order: gripper first
        slot_of = {name: slot for slot, name in enumerate(gello.bus.motors, start=1)}

        def plug_in_only(n, prompt):
            assert f"'{order[n - 1]}' servo only" in prompt
            device.connected_slots = {slot_of[order[n - 1]]}

        prompts = _answer_prompts(monkeypatch, plug_in_only)
        gello.setup_motors()
        assert len(prompts) == 8
        assert [device.servo_settings(slot) for slot in range(1, 9)] == [(slot, 115_200) for slot in range(1, 9)]
        assert "'gripper' servo: id 8, 115200 baud." in capsys.readouterr().out
        device.connected_slots = None
        gello = Gello(config)
        gello.connect(calibrate=False)  # the assembled chain answers at the new ids and rate
        gello.disconnect()


def test_lerobot_setup_motors_knows_gello():
    from lerobot.scripts.lerobot_setup_motors import SetupConfig

    assert SetupConfig(teleop=GelloConfig(port="/dev/null")).device.type == "gello"
    assert callable(Gello.setup_motors)


def test_offsets_are_gello_softwares(monkeypatch, tmp_path, capsys):
    with SimulatedGelloDevice() as device:
        gello = _calibrate(device, monkeypatch, GelloConfig(port=device.port, id="g", calibration_dir=tmp_path))
        printed = capsys.readouterr().out
        offsets = [turns * math.pi / 2 for turns in SIMULATED_QUARTER_TURNS]
        assert f"joint_offsets (rad): {[round(offset, 4) for offset in offsets]}" in printed
        ticks = ticks_for_pose(POSE, 0.03)
        device.set_ticks(ticks)
        action = gello.get_action()
        # gello_software's DynamixelRobot.get_joint_state: (raw - offset) * sign, raw in rad.
        theirs = [(ticks[i + 1] * TICK - offsets[i]) * SIMULATED_JOINT_SIGNS[i] for i in range(7)]
        np.testing.assert_allclose([action[f"joint_{i}.pos"] for i in range(1, 8)], theirs, atol=1e-9)
        gello.disconnect()


def test_offsets_from_gello_software_are_taken_and_checked(monkeypatch, tmp_path):
    offsets = [turns * math.pi / 2 for turns in SIMULATED_QUARTER_TURNS]
    with SimulatedGelloDevice() as device:
        config = GelloConfig(port=device.port, id="given", joint_offsets=offsets, calibration_dir=tmp_path)
        gello = _calibrate(device, monkeypatch, config)
        device.set_ticks(ticks_for_pose(POSE, GRIPPER_MAX_WIDTH))
        np.testing.assert_allclose([gello.get_action()[f"joint_{i}.pos"] for i in range(1, 8)], POSE, atol=TICK)
        gello.disconnect()
        wrong = [*offsets[:3], offsets[3] + math.pi / 2, *offsets[4:]]
        device.set_ticks(ticks_for_pose(HOME_QPOS, GRIPPER_MAX_WIDTH))
        with pytest.raises(RuntimeError, match=r"joint_4 is -1.57 rad away .* with the given --teleop.joint_offsets"):
            _calibrate(device, monkeypatch, GelloConfig(port=device.port, id="wrong", joint_offsets=wrong,
                                                        calibration_dir=tmp_path))


def test_a_whole_turn_after_power_up_reads_the_same_angle(monkeypatch, tmp_path):
    # An XL330 reports its position within one turn after power-up: the same pose can read 4096 ticks apart.
    with SimulatedGelloDevice() as device:
        gello = _calibrate(device, monkeypatch, GelloConfig(port=device.port, id="turn", calibration_dir=tmp_path))
        ticks = ticks_for_pose(POSE, GRIPPER_MAX_WIDTH)
        device.set_ticks({slot: value + (4096 if slot in (1, 6) else -4096 if slot == 4 else 0)
                          for slot, value in ticks.items()})
        np.testing.assert_allclose([gello.get_action()[f"joint_{i}.pos"] for i in range(1, 8)], POSE, atol=TICK)
        gello.disconnect()


def test_sign_presets_fit_their_builds(monkeypatch, tmp_path):
    assert GelloConfig(port="x").joint_signs == list(SIMULATED_JOINT_SIGNS)  # the simulated GELLO: a standard build
    assert GelloConfig(port="x", build="franka_gello").joint_signs == [1, -1, 1, -1, 1, 1, 1]
    assert GelloConfig(port="x", build="franka_gello", joint_signs=[1] * 7).joint_signs == [1] * 7
    franka_gello_signs = JOINT_SIGN_PRESETS["franka_gello"]
    with SimulatedGelloDevice() as device:
        franka_gello_ticks = ticks_for_pose(HOME_QPOS, GRIPPER_MAX_WIDTH, signs=franka_gello_signs)
        device.set_ticks(franka_gello_ticks)
        config = GelloConfig(port=device.port, id="franka_gello", build="franka_gello", calibration_dir=tmp_path)
        gello = _calibrate(device, monkeypatch, config)
        device.set_ticks(ticks_for_pose(POSE, GRIPPER_MAX_WIDTH, signs=franka_gello_signs))
        np.testing.assert_allclose([gello.get_action()[f"joint_{i}.pos"] for i in range(1, 8)], POSE, atol=TICK)
        gello.disconnect()
        # The same build read with the default (standard) preset: joints 2, 4 and 6 turn the wrong way.
        device.set_ticks(franka_gello_ticks)
        standard = _calibrate(device, monkeypatch, GelloConfig(port=device.port, id="wrong", calibration_dir=tmp_path))
        device.set_ticks(ticks_for_pose(POSE, GRIPPER_MAX_WIDTH, signs=franka_gello_signs))
        read = [standard.get_action()[f"joint_{i}.pos"] for i in range(1, 8)]
        assert all(abs(read[index] - POSE[index]) > 0.5 for index in (1, 3, 5))
        standard.disconnect()


def test_a_calibration_file_of_the_old_convention_is_converted(tmp_path):
    # The first version stored offset_old = sign * offset (angle = sign * raw - offset_old) and the ranges of the
    # simulated Panda's limits. Read with today's formula, joint 6 (sign -1) would turn the wrong way.
    file = {}
    for index, (turns, sign) in enumerate(zip(SIMULATED_QUARTER_TURNS, SIMULATED_JOINT_SIGNS, strict=True)):
        old_offset = sign * turns * 1024
        limit_ticks = [sign * (limit / TICK + old_offset) for limit in JOINT_LIMITS[index]]
        file[f"joint_{index + 1}"] = {"id": index + 1, "drive_mode": int(sign < 0), "homing_offset": old_offset,
                                      "range_min": math.floor(min(limit_ticks)),
                                      "range_max": math.ceil(max(limit_ticks))}
    file["gripper"] = {"id": 8, "drive_mode": 1, "homing_offset": 0, "range_min": 2300, "range_max": 2800}
    (tmp_path / "old.json").write_text(json.dumps(file))
    with SimulatedGelloDevice() as device:
        gello = Gello(GelloConfig(port=device.port, id="old", calibration_dir=tmp_path))
        assert json.loads((tmp_path / "old.json").read_text())["joint_6"]["homing_offset"] == 3 * 1024
        gello.connect(calibrate=False)
        device.set_ticks(ticks_for_pose(POSE, GRIPPER_MAX_WIDTH))
        np.testing.assert_allclose([gello.get_action()[f"joint_{i}.pos"] for i in range(1, 8)], POSE, atol=TICK)
        gello.disconnect()
