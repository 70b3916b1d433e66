"""Configuration of the GELLO leader arm for the Franka (``--teleop.type=gello``)."""

from dataclasses import dataclass, field

from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_vgdp.franka_conventions import HOME_QPOS


@TeleoperatorConfig.register_subclass("gello")
@dataclass(kw_only=True)
class GelloConfig(TeleoperatorConfig):
    """A GELLO for the Franka: 7 × XL330-M288 joint servos and 1 × XL330-M077 trigger on one Dynamixel bus.

    Args:
        port: Serial port of the U2D2 / OpenRB adapter, e.g. ``/dev/ttyUSB0`` (find it with ``lerobot-find-port``).
        joint_ids: Dynamixel ids of the joint servos, base to wrist.
        gripper_id: Dynamixel id of the trigger servo.
        joint_signs: +1 or -1 per joint: whether the servo turns the same way as the Franka joint. A property of
            the build (GELLO's Franka design has ``1, 1, 1, 1, 1, -1, 1``); used by ``calibrate()`` and stored in
            the calibration file, which wins afterwards.
        calibration_pose: The Franka joint angles (rad) at which GELLO is held during calibration (the Franka
            home pose by default).
        max_calibration_error_rad: How far (rad) a joint may be from ``calibration_pose`` when calibrating; a
            larger error means GELLO was not held at the pose and the offsets would be a quarter turn off.
        joint_limit_margin_rad: How far (rad) a reading may go beyond the Franka joint limits before it is
            treated as a fault (a slipped horn, a wrong calibration) instead of being clamped by the robot.
        trigger_margin_ticks: How far (ticks) the trigger may go beyond its calibrated open/closed positions.
    """

    port: str
    joint_ids: list[int] = field(default_factory=lambda: [1, 2, 3, 4, 5, 6, 7])
    gripper_id: int = 8
    joint_signs: list[int] = field(default_factory=lambda: [1, 1, 1, 1, 1, -1, 1])
    calibration_pose: list[float] = field(default_factory=lambda: HOME_QPOS.tolist())
    max_calibration_error_rad: float = 0.35
    joint_limit_margin_rad: float = 0.2
    trigger_margin_ticks: int = 150

    def __post_init__(self):
        if len(self.joint_ids) != 7 or len(self.joint_signs) != 7 or len(self.calibration_pose) != 7:
            raise ValueError(
                "GELLO for the Franka needs 7 joint_ids, 7 joint_signs and a 7-joint calibration_pose; got "
                f"{len(self.joint_ids)}, {len(self.joint_signs)} and {len(self.calibration_pose)}."
            )
        if any(sign not in (-1, 1) for sign in self.joint_signs):
            raise ValueError(f"joint_signs must each be +1 or -1, got {self.joint_signs}.")
        if self.gripper_id in self.joint_ids:
            raise ValueError(f"gripper_id {self.gripper_id} is also a joint id ({self.joint_ids}).")
