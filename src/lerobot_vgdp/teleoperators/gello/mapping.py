"""GELLO servo ticks ↔ Franka joint angles, in gello_software's convention.

``angle = sign · (raw − offset)`` with ``raw = ticks · 2π/4096`` and ``offset`` a multiple of π/2 (the servo
horns mount in quarter turns): the formula of gello_software's ``DynamixelRobot.get_joint_state`` and of its
``gello_get_offset.py``, so the ``joint_offsets`` its tools print can be used here (``--teleop.joint_offsets``)
and ours there (``lerobot-calibrate`` prints them). The angle is then wrapped into the joint's range ± π
(what gello_software's FR3 driver does too): an XL330 reports its position within one turn after power-up, so
the same pose can read a whole turn apart between sessions.

The calibration is stored in LeRobot's format (``MotorCalibration`` per servo): ``homing_offset`` holds the
offset in ticks, ``drive_mode`` the sign (0 = +1, 1 = -1) and ``range_min``/``range_max`` the ticks of the
Franka joint limits (any model), i.e. the calibrated range.
"""

import math

import numpy as np
from lerobot.motors import MotorCalibration

from lerobot_vgdp.franka_conventions import ANY_MODEL_JOINT_LIMITS, JOINT_LIMITS

TICKS_PER_TURN = 4096
RAD_PER_TICK = 2 * math.pi / TICKS_PER_TURN
QUARTER_TURN_TICKS = TICKS_PER_TURN // 4
# Stored ranges within this many ticks of the expected ones identify a calibration file's convention.
RANGE_TOLERANCE_TICKS = 2


def sign_of(calibration: MotorCalibration) -> int:
    return -1 if calibration.drive_mode else 1


def wrap_into_range(angle: float, joint_index: int) -> float:
    """``angle`` shifted by whole turns into the joint's range centre ± π."""
    centre = float(np.mean(ANY_MODEL_JOINT_LIMITS[joint_index]))
    return centre + (angle - centre + math.pi) % (2 * math.pi) - math.pi


def joint_angle(ticks: int, calibration: MotorCalibration, joint_index: int) -> float:
    """The Franka joint angle (rad) of a servo reading."""
    return wrap_into_range(sign_of(calibration) * (ticks - calibration.homing_offset) * RAD_PER_TICK, joint_index)


def quarter_turn_offset(ticks: int, sign: int, pose_angle: float) -> int:
    """The offset (ticks, a multiple of a quarter turn) that makes ``ticks`` read closest to ``pose_angle``."""
    exact = ticks - sign * pose_angle / RAD_PER_TICK
    return round(exact / QUARTER_TURN_TICKS) * QUARTER_TURN_TICKS


def joint_calibration(motor_id: int, joint_index: int, sign: int, offset_ticks: int) -> MotorCalibration:
    limit_ticks = [offset_ticks + sign * limit / RAD_PER_TICK for limit in ANY_MODEL_JOINT_LIMITS[joint_index]]
    return MotorCalibration(
        id=motor_id,
        drive_mode=int(sign < 0),
        homing_offset=int(offset_ticks),
        range_min=int(math.floor(min(limit_ticks))),
        range_max=int(math.ceil(max(limit_ticks))),
    )


def gello_software_offsets(calibration: dict[str, MotorCalibration], joint_names: list[str]) -> list[float]:
    """The joint offsets (rad) in gello_software's ``joint_offsets`` form."""
    return [calibration[name].homing_offset * RAD_PER_TICK for name in joint_names]


def _range_matches(calibration: MotorCalibration, limit_ticks: list[float]) -> bool:
    expected = (math.floor(min(limit_ticks)), math.ceil(max(limit_ticks)))
    stored = (calibration.range_min, calibration.range_max)
    return all(abs(a - b) <= RANGE_TOLERANCE_TICKS for a, b in zip(stored, expected, strict=True))


def upgrade_legacy_calibration(calibration: dict[str, MotorCalibration], joint_names: list[str]) -> bool:
    """Converts, in place, a calibration written by this plugin's first version; True if it was one.

    That version mapped ``angle = sign · raw − offset`` (offset = sign · gello_software's) and stored the
    ranges of the simulated Panda's limits; the same file read with today's formula would turn every
    sign -1 joint the wrong way, so it is recognised by its ranges and converted.
    """
    if not all(name in calibration for name in joint_names):
        return False
    old_matches, new_matches = [], []
    for index, name in enumerate(joint_names):
        entry, sign = calibration[name], sign_of(calibration[name])
        old_style = [sign * (limit / RAD_PER_TICK + entry.homing_offset) for limit in JOINT_LIMITS[index]]
        new_style = [entry.homing_offset + sign * limit / RAD_PER_TICK for limit in ANY_MODEL_JOINT_LIMITS[index]]
        old_matches.append(_range_matches(entry, old_style))
        new_matches.append(_range_matches(entry, new_style))
    # Joints whose limits are the same for both conventions match both; the others tell them apart.
    if not all(old_matches) or all(new_matches):
        return False
    for index, name in enumerate(joint_names):
        entry = calibration[name]
        calibration[name] = joint_calibration(entry.id, index, sign_of(entry), sign_of(entry) * entry.homing_offset)
    return True
