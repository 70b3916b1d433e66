"""Configuration of the GELLO leader arm for the Franka (``--teleop.type=gello``)."""

from dataclasses import dataclass, field

from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_vgdp.franka_conventions import HOME_QPOS

# Joint signs (+1: the servo turns with the Franka joint, -1: against it) of the common GELLO builds. The signs
# belong to the GELLO's mechanics, not to the arm: Panda and FR3 share their kinematics. From gello_software:
# "standard" is the GELLO for the Franka built from gello_mechanical, its ``gello_get_offset.py --joint-signs
# 1 1 1 1 1 -1 1`` example (labelled "Franka FER (Panda)" in older READMEs, "Franka FR3" now, and its ros2
# example_fr3_config.yaml); "standard_j2_reversed" the "Panda" row of its joint-signs reference table (joint 2's
# servo mounted the other way); "franka_gello" the pre-assembled Franka GELLO by Franka Robotics (its ros2
# franka_gello_single.yaml).
JOINT_SIGN_PRESETS: dict[str, tuple[int, ...]] = {
    "standard": (1, 1, 1, 1, 1, -1, 1),
    "standard_j2_reversed": (1, -1, 1, 1, 1, -1, 1),
    "franka_gello": (1, -1, 1, -1, 1, 1, 1),
}
# Baud rates the XL330 servos support (Dynamixel X-series control table, address 8), and their factory rate.
SUPPORTED_BAUDRATES = (9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)
FACTORY_BAUDRATE = 57_600


@TeleoperatorConfig.register_subclass("gello")
@dataclass(kw_only=True)
class GelloConfig(TeleoperatorConfig):
    """A GELLO for the Franka: 7 × XL330-M288 joint servos and 1 × XL330-M077 trigger on one Dynamixel bus.

    Args:
        port: Serial port of the U2D2 / OpenRB adapter, e.g. ``/dev/ttyUSB0`` (find it with ``lerobot-find-port``).
        baudrate: Bus speed (bit/s). 57,600 is the XL330's factory default and what gello_software uses;
            ``lerobot-setup-motors --teleop.type=gello`` writes this rate into every servo.
        joint_ids: Dynamixel ids of the joint servos, base to wrist.
        gripper_id: Dynamixel id of the trigger servo.
        build: Which GELLO build, for its joint signs: ``standard`` (built from gello_mechanical),
            ``standard_j2_reversed`` or ``franka_gello`` (Franka Robotics' pre-assembled one); see
            ``JOINT_SIGN_PRESETS``. If a joint moves the wrong way in ``lerobot-teleoperate``, pass ``joint_signs``
            instead.
        joint_signs: +1 or -1 per joint, overriding ``build``: whether the servo turns the same way as the
            Franka joint. Used by ``calibrate()`` and stored in the calibration file, which wins afterwards.
        joint_offsets: gello_software's ``joint_offsets`` (rad, multiples of π/2) of this GELLO, e.g. from its
            ``scripts/gello_get_offset.py``; ``calibrate()`` then takes them instead of finding the quarter
            turns itself (it still checks them against ``calibration_pose`` and asks for the trigger).
            Both use gello_software's mapping ``angle = sign · (raw − offset)``.
        calibration_pose: The Franka joint angles (rad) at which GELLO is held during calibration (the Franka
            home pose by default).
        max_calibration_error_rad: How far (rad) a joint may be from ``calibration_pose`` when calibrating; a
            larger error means GELLO was not held at the pose and the offsets would be a quarter turn off.
        joint_limit_margin_rad: How far (rad) a reading may go beyond the Franka joint limits before it is
            treated as a fault (a slipped horn, a wrong calibration) instead of being clamped by the robot.
        trigger_margin_ticks: How far (ticks) the trigger may go beyond its calibrated open/closed positions.
    """

    port: str
    baudrate: int = FACTORY_BAUDRATE
    joint_ids: list[int] = field(default_factory=lambda: [1, 2, 3, 4, 5, 6, 7])
    gripper_id: int = 8
    build: str = "standard"
    joint_signs: list[int] | None = None
    joint_offsets: list[float] | None = None
    calibration_pose: list[float] = field(default_factory=lambda: HOME_QPOS.tolist())
    max_calibration_error_rad: float = 0.35
    joint_limit_margin_rad: float = 0.2
    trigger_margin_ticks: int = 150

    def __post_init__(self):
        _require(self.baudrate in SUPPORTED_BAUDRATES, "baudrate", f"one of {SUPPORTED_BAUDRATES}", self.baudrate)
        _require(self.build in JOINT_SIGN_PRESETS, "build", f"one of {tuple(JOINT_SIGN_PRESETS)}", self.build)
        if self.joint_signs is None:
            self.joint_signs = list(JOINT_SIGN_PRESETS[self.build])
        for key in ("joint_ids", "joint_signs", "calibration_pose"):
            _require(len(getattr(self, key)) == 7, key, "7 values (one per Franka joint)", getattr(self, key))
        _require(all(sign in (-1, 1) for sign in self.joint_signs), "joint_signs", "+1 or -1 each",
                 self.joint_signs)
        if self.joint_offsets is not None:
            _require(len(self.joint_offsets) == 7, "joint_offsets", "7 values (rad, gello_software's)",
                     self.joint_offsets)
        ids = [*self.joint_ids, self.gripper_id]
        _require(len(set(ids)) == len(ids) and all(0 <= motor_id <= 252 for motor_id in ids),
                 "joint_ids / gripper_id", "8 distinct Dynamixel ids in [0, 252]", ids)


def _require(condition: bool, key: str, expected: str, received) -> None:
    if not condition:
        raise ValueError(f"--teleop.{key} must be {expected}; got {received!r}.")
