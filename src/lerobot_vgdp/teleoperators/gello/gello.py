"""GELLO leader arm for the Franka, read through LeRobot's own ``DynamixelMotorsBus``.

Mapping (GELLO's convention): ``angle = sign * (ticks * 2π/4096) - offset`` per joint, and the trigger's
raw position is interpolated linearly between its calibrated open (0.08 m) and closed (0 m) positions.

Calibration (``lerobot-calibrate --teleop.type=gello --teleop.port=...``): hold GELLO at the Franka home
pose, then squeeze the trigger. Each joint offset is the multiple of π/2 nearest to ``sign * reading -
home_angle``. This is GELLO's approach: the servo horns are mounted in quarter-turn steps, so rounding
removes the few degrees by which a hand-held pose misses the home pose, instead of baking that error into
every later reading (what the exact difference would do). A joint further than
``max_calibration_error_rad`` from the pose is refused, because then the rounding could pick the wrong
quarter turn.

The calibration is stored in LeRobot's format (``MotorCalibration`` per servo, under
``HF_LEROBOT_CALIBRATION/teleoperators/gello/<id>.json``): ``homing_offset`` holds the offset in ticks (a
multiple of 1024), ``drive_mode`` the sign (0 = +1, 1 = -1) and ``range_min``/``range_max`` the ticks of the
Franka joint limits (for the trigger: its open/closed ticks), i.e. the calibrated range.
"""

import logging
import math

import draccus
import numpy as np
from lerobot.motors import Motor, MotorCalibration, MotorNormMode
from lerobot.motors.dynamixel import DynamixelMotorsBus
from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_vgdp.franka_conventions import GRIPPER_MAX_WIDTH, JOINT_LIMITS, MOTOR_NAMES
from lerobot_vgdp.geometry.atomic_io import write_json_atomically

from .config_gello import GelloConfig

logger = logging.getLogger(__name__)

TICKS_PER_TURN = 4096
RAD_PER_TICK = 2 * math.pi / TICKS_PER_TURN
QUARTER_TURN_TICKS = TICKS_PER_TURN // 4
JOINT_MOTOR_NAMES = [f"joint_{index}" for index in range(1, 8)]
GRIPPER_MOTOR_NAME = "gripper"
# A trigger whose open and closed positions are closer than this was not squeezed during calibration.
MIN_TRIGGER_TRAVEL_TICKS = 50


class GelloReadingError(RuntimeError):
    """A GELLO servo reported a position outside its calibrated range."""


class Gello(Teleoperator):
    """GELLO for the Franka: produces absolute joint targets (rad) and a gripper width (m)."""

    config_class = GelloConfig
    name = "gello"

    def __init__(self, config: GelloConfig):
        super().__init__(config)
        self.config = config
        motors = {
            name: Motor(motor_id, "xl330-m288", MotorNormMode.DEGREES)
            for name, motor_id in zip(JOINT_MOTOR_NAMES, config.joint_ids, strict=True)
        }
        motors[GRIPPER_MOTOR_NAME] = Motor(config.gripper_id, "xl330-m077", MotorNormMode.RANGE_0_100)
        # No calibration is handed to the bus: it only reads raw ticks, and a bus calibration would make it
        # write homing offsets into the servos' EEPROM.
        self.bus = DynamixelMotorsBus(port=config.port, motors=motors, calibration=None)

    @property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(MOTOR_NAMES, float)

    @property
    def feedback_features(self) -> dict[str, type]:
        return {}

    @property
    def is_connected(self) -> bool:
        return self.bus.is_connected

    @property
    def is_calibrated(self) -> bool:
        return set(self.calibration) == set(self.bus.motors)

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        try:
            self.bus.connect()
        except (ConnectionError, RuntimeError) as error:
            raise ConnectionError(
                f"GELLO: no Dynamixel bus answering on port '{self.config.port}' with servos "
                f"{self.config.joint_ids} (XL330-M288) and {self.config.gripper_id} (XL330-M077). Check the USB "
                f"cable and the servo power, and find the port with `lerobot-find-port`. Cause: {error}"
            ) from error
        # calibrate=False is how lerobot-calibrate connects before calling calibrate() itself.
        if not self.is_calibrated and calibrate:
            self.calibrate()
        self.configure()
        logger.info(f"{self} connected.")

    def configure(self) -> None:
        # GELLO is moved by hand: every servo must be limp.
        self.bus.disable_torque()

    def calibrate(self) -> None:
        pose = np.asarray(self.config.calibration_pose)
        input(
            f"Hold GELLO at the Franka calibration pose {np.round(pose, 3).tolist()} (rad) with the trigger "
            "released (gripper open), then press ENTER..."
        )
        ticks = self._read_ticks()
        calibration = {
            name: self._joint_calibration(name, motor_index, ticks[name], pose[motor_index])
            for motor_index, name in enumerate(JOINT_MOTOR_NAMES)
        }
        open_ticks = ticks[GRIPPER_MOTOR_NAME]
        input("Squeeze the trigger fully (gripper closed) and press ENTER...")
        closed_ticks = self._read_ticks()[GRIPPER_MOTOR_NAME]
        if abs(closed_ticks - open_ticks) < MIN_TRIGGER_TRAVEL_TICKS:
            raise RuntimeError(
                f"GELLO calibration: the trigger moved only {abs(closed_ticks - open_ticks)} ticks between "
                f"released and squeezed (at least {MIN_TRIGGER_TRAVEL_TICKS} expected). Squeeze it fully."
            )
        calibration[GRIPPER_MOTOR_NAME] = MotorCalibration(
            id=self.config.gripper_id,
            drive_mode=int(closed_ticks < open_ticks),
            homing_offset=0,
            range_min=min(open_ticks, closed_ticks),
            range_max=max(open_ticks, closed_ticks),
        )
        self.calibration = calibration
        self._save_calibration()
        print(f"GELLO calibration saved to {self.calibration_fpath}")

    def _joint_calibration(self, name: str, index: int, ticks: int, pose_angle: float) -> MotorCalibration:
        sign = self.config.joint_signs[index]
        offset_ticks = round((sign * ticks - pose_angle / RAD_PER_TICK) / QUARTER_TURN_TICKS) * QUARTER_TURN_TICKS
        error = sign * ticks * RAD_PER_TICK - offset_ticks * RAD_PER_TICK - pose_angle
        if abs(error) > self.config.max_calibration_error_rad:
            raise RuntimeError(
                f"GELLO calibration: {name} is {error:+.2f} rad away from the calibration pose angle "
                f"{pose_angle:.3f} rad (at most {self.config.max_calibration_error_rad} allowed). Hold GELLO "
                "closer to the pose, or check joint_signs."
            )
        limit_ticks = [sign * (limit + offset_ticks * RAD_PER_TICK) / RAD_PER_TICK for limit in JOINT_LIMITS[index]]
        return MotorCalibration(
            id=self.config.joint_ids[index],
            drive_mode=int(sign < 0),
            homing_offset=int(offset_ticks),
            range_min=int(math.floor(min(limit_ticks))),
            range_max=int(math.ceil(max(limit_ticks))),
        )

    def _save_calibration(self, fpath=None) -> None:
        """Writes the calibration atomically, so an interrupted save never leaves half a file."""
        write_json_atomically(fpath or self.calibration_fpath, draccus.encode(self.calibration))

    def _read_ticks(self) -> dict[str, int]:
        try:
            return self.bus.sync_read("Present_Position", normalize=False)
        except ConnectionError as error:
            raise ConnectionError(
                f"GELLO: lost the Dynamixel bus on '{self.config.port}' ({error}). Check the cable; stopping."
            ) from error

    @check_if_not_connected
    def get_action(self) -> dict[str, float]:
        if not self.is_calibrated:
            raise RuntimeError(
                f"GELLO '{self.id}' has no calibration at {self.calibration_fpath}. Run "
                f"`lerobot-calibrate --teleop.type=gello --teleop.port={self.config.port} --teleop.id={self.id}`."
            )
        ticks = self._read_ticks()
        action = {}
        for name in JOINT_MOTOR_NAMES:
            action[f"{name}.pos"] = self._joint_angle(name, ticks[name])
        action["gripper.pos"] = self._gripper_width(ticks[GRIPPER_MOTOR_NAME])
        return action

    def _joint_angle(self, name: str, ticks: int) -> float:
        calibration = self.calibration[name]
        margin = self.config.joint_limit_margin_rad / RAD_PER_TICK
        if not calibration.range_min - margin <= ticks <= calibration.range_max + margin:
            raise GelloReadingError(
                f"GELLO {name} reads {ticks} ticks, outside its calibrated range [{calibration.range_min}, "
                f"{calibration.range_max}] ± {margin:.0f} ticks (the Franka joint limits ± "
                f"{self.config.joint_limit_margin_rad} rad). A servo horn may have slipped or the calibration "
                "is wrong: re-run `lerobot-calibrate --teleop.type=gello`."
            )
        sign = -1 if calibration.drive_mode else 1
        return float(sign * ticks * RAD_PER_TICK - calibration.homing_offset * RAD_PER_TICK)

    def _gripper_width(self, ticks: int) -> float:
        calibration = self.calibration[GRIPPER_MOTOR_NAME]
        margin = self.config.trigger_margin_ticks
        if not calibration.range_min - margin <= ticks <= calibration.range_max + margin:
            raise GelloReadingError(
                f"GELLO trigger reads {ticks} ticks, outside its calibrated range [{calibration.range_min}, "
                f"{calibration.range_max}] ± {margin} ticks. Re-run `lerobot-calibrate --teleop.type=gello`."
            )
        open_ticks = calibration.range_max if calibration.drive_mode else calibration.range_min
        travel = calibration.range_max - calibration.range_min
        closed_fraction = abs(ticks - open_ticks) / travel
        if (ticks - open_ticks) * (1 if calibration.drive_mode else -1) > 0:
            closed_fraction = 0.0  # pushed past "open": fully open
        return float(np.clip(1.0 - closed_fraction, 0.0, 1.0) * GRIPPER_MAX_WIDTH)

    def send_feedback(self, feedback: dict[str, float]) -> None:
        # GELLO has no actuated feedback (its servos are limp); the robot's state is not sent back.
        return None

    @check_if_not_connected
    def disconnect(self) -> None:
        # The servos are limp already (configure); writing to them again would fail on an unplugged bus.
        self.bus.disconnect(disable_torque=False)
        logger.info(f"{self} disconnected.")
