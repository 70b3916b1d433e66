"""GELLO leader arm for the Franka, read through LeRobot's own Dynamixel bus (``SerialMotorsBus`` on LeRobot 0.7,
``DynamixelMotorsBus`` on 0.6; see :func:`lerobot_vgdp.lerobot_compat.dynamixel_bus`).

Mapping: gello_software's ``angle = sign · (raw − offset)`` per joint (see :mod:`.mapping`), and the trigger's
raw position interpolated linearly between its calibrated open (0.08 m) and closed (0 m) positions.

Setup (``lerobot-setup-motors --teleop.type=gello --teleop.port=...``): LeRobot's motor setup, one servo at a
time, gripper first: each gets its id and ``--teleop.baudrate`` (default 57,600, gello_software's and the
XL330's factory rate) written into its EEPROM.

Calibration (``lerobot-calibrate --teleop.type=gello --teleop.port=...``): hold GELLO at the calibration pose
(the Franka home pose by default), then squeeze the trigger. Each joint offset is the multiple of π/2 that
makes the reading closest to the pose angle, as gello_software's ``gello_get_offset.py`` finds it: the servo
horns are mounted in quarter-turn steps, so rounding removes the few degrees by which a hand-held pose misses
the pose instead of baking that error into every later reading. A joint further than
``max_calibration_error_rad`` from the pose is refused (the rounding could pick the wrong quarter turn).
With ``--teleop.joint_offsets`` (gello_software's values) those offsets are checked against the pose and used.
"""

import logging

import draccus
import numpy as np
from lerobot.motors import Motor, MotorCalibration, MotorNormMode
from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_vgdp.franka_conventions import ANY_MODEL_JOINT_LIMITS, GRIPPER_MAX_WIDTH, MOTOR_NAMES
from lerobot_vgdp.geometry.atomic_io import write_json_atomically
from lerobot_vgdp.lerobot_compat import dynamixel_bus

from .config_gello import FACTORY_BAUDRATE, SUPPORTED_BAUDRATES, GelloConfig
from .mapping import (
    RAD_PER_TICK,
    gello_software_offsets,
    joint_angle,
    joint_calibration,
    quarter_turn_offset,
    upgrade_legacy_calibration,
)

logger = logging.getLogger(__name__)

JOINT_MOTOR_NAMES = [f"joint_{index}" for index in range(1, 8)]
GRIPPER_MOTOR_NAME = "gripper"
# A trigger whose open and closed positions are closer than this was not squeezed during calibration.
MIN_TRIGGER_TRAVEL_TICKS = 50
READ_RETRIES = 2
# How many servos the baud rate probe pings at each rate before moving on.
PROBE_MOTORS = 2


class GelloReadingError(RuntimeError):
    """A GELLO servo reported a position outside its calibrated range."""


def _answering_ids(bus) -> list[int]:
    """The ids of ``bus``'s servos that answer a ping at its current rate; none if the first few are silent
    (a wrong rate), so a probe of several rates stays short."""
    motors = list(bus.motors)
    if not any(bus.ping(motor) is not None for motor in motors[:PROBE_MOTORS]):
        return []
    return [bus.motors[motor].id for motor in motors if bus.ping(motor) is not None]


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
        # write homing offsets into the servos' EEPROM. The port opens at --teleop.baudrate, the rate
        # lerobot-setup-motors also writes into the servos.
        self.bus = dynamixel_bus(config.port, motors, config.baudrate)
        if upgrade_legacy_calibration(self.calibration, JOINT_MOTOR_NAMES):
            logger.warning(f"GELLO: {self.calibration_fpath} was written with the old offset convention "
                           "(sign · raw − offset); converted to gello_software's sign · (raw − offset).")
            self._save_calibration()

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
            self._close_port()
            raise ConnectionError(
                f"GELLO: no Dynamixel bus answering on port '{self.config.port}' at {self.config.baudrate} baud "
                f"with servos {self.config.joint_ids} (XL330-M288) and {self.config.gripper_id} (XL330-M077). "
                f"{self._baudrate_hint()}Check the USB cable and the servo power, find the port with "
                f"`lerobot-find-port`, and set the servos up with `lerobot-setup-motors --teleop.type=gello "
                f"--teleop.port={self.config.port}`. Cause: {error}"
            ) from error
        # calibrate=False is how lerobot-calibrate connects before calling calibrate() itself.
        if not self.is_calibrated and calibrate:
            self.calibrate()
        self.configure()
        logger.info(f"{self} connected.")

    def _close_port(self) -> None:
        # LeRobot 0.6 leaves the port open behind a failed handshake (0.7 closes it itself).
        if self.bus.is_connected:
            self.bus.disconnect(disable_torque=False)

    def _baudrate_hint(self) -> str:
        """Names the rate the servos do answer at, when one does (a GELLO set up at another speed)."""
        probe = dynamixel_bus(self.config.port, self.bus.motors, self.config.baudrate)
        try:
            probe.connect(handshake=False)
            # Not 9,600 (slow, and no GELLO runs there) and not the rate that just failed.
            for baudrate in [rate for rate in SUPPORTED_BAUDRATES if rate not in (9_600, self.config.baudrate)]:
                probe.set_baudrate(baudrate)
                found = _answering_ids(probe)
                if found:
                    return f"Servos {found} answer at {baudrate} baud: pass --teleop.baudrate={baudrate}. "
        except Exception as error:  # only a hint: the port may be absent or busy
            logger.debug(f"GELLO: baud rate probe failed: {error}")
        finally:
            if probe.is_connected:
                probe.disconnect(disable_torque=False)
        return ""

    def configure(self) -> None:
        # GELLO is moved by hand: every servo must be limp.
        self.bus.disable_torque()

    def setup_motors(self) -> None:
        """LeRobot's motor setup (``lerobot-setup-motors``): id and baud rate, one servo at a time."""
        for motor in reversed(self.bus.motors):
            input(f"Connect the controller board to the '{motor}' servo only and press ENTER.")
            self._setup_motor(motor)
            print(f"'{motor}' servo: id {self.bus.motors[motor].id}, {self.config.baudrate} baud.")
        self._close_port()

    def _setup_motor(self, motor: str) -> None:
        # The usual rates first (a full scan pings at 9,600 baud too, seconds per servo), then everything.
        for baudrate in dict.fromkeys((FACTORY_BAUDRATE, self.config.baudrate)):
            try:
                return self.bus.setup_motor(motor, initial_baudrate=baudrate)
            except RuntimeError:  # not at this rate
                continue
        self.bus.setup_motor(motor)

    def calibrate(self) -> None:
        pose = np.asarray(self.config.calibration_pose)
        input(
            f"Hold GELLO at the Franka calibration pose {np.round(pose, 3).tolist()} (rad) with the trigger "
            "released (gripper open), then press ENTER..."
        )
        ticks = self._read_ticks()
        calibration = {
            name: self._joint_calibration(name, index, ticks[name], pose[index])
            for index, name in enumerate(JOINT_MOTOR_NAMES)
        }
        calibration[GRIPPER_MOTOR_NAME] = self._trigger_calibration(ticks[GRIPPER_MOTOR_NAME])
        self.calibration = calibration
        self._save_calibration()
        offsets = [round(offset, 4) for offset in gello_software_offsets(calibration, JOINT_MOTOR_NAMES)]
        print(f"GELLO calibration saved to {self.calibration_fpath}\n"
              f"gello_software's joint_offsets (rad): {offsets}, joint_signs: {self.config.joint_signs}")

    def _trigger_calibration(self, open_ticks: int) -> MotorCalibration:
        input("Squeeze the trigger fully (gripper closed) and press ENTER...")
        closed_ticks = self._read_ticks()[GRIPPER_MOTOR_NAME]
        if abs(closed_ticks - open_ticks) < MIN_TRIGGER_TRAVEL_TICKS:
            raise RuntimeError(
                f"GELLO calibration: the trigger moved only {abs(closed_ticks - open_ticks)} ticks between "
                f"released and squeezed (at least {MIN_TRIGGER_TRAVEL_TICKS} expected). Squeeze it fully."
            )
        return MotorCalibration(
            id=self.config.gripper_id,
            drive_mode=int(closed_ticks < open_ticks),
            homing_offset=0,
            range_min=min(open_ticks, closed_ticks),
            range_max=max(open_ticks, closed_ticks),
        )

    def _joint_calibration(self, name: str, index: int, ticks: int, pose_angle: float) -> MotorCalibration:
        sign = self.config.joint_signs[index]
        if self.config.joint_offsets is None:
            offset_ticks = quarter_turn_offset(ticks, sign, pose_angle)
        else:
            offset_ticks = round(self.config.joint_offsets[index] / RAD_PER_TICK)
        calibration = joint_calibration(self.config.joint_ids[index], index, sign, offset_ticks)
        error = joint_angle(ticks, calibration, index) - pose_angle
        if abs(error) > self.config.max_calibration_error_rad:
            source = "the given --teleop.joint_offsets" if self.config.joint_offsets is not None else "its quarter turn"
            raise RuntimeError(
                f"GELLO calibration: {name} is {error:+.2f} rad away from the calibration pose angle "
                f"{pose_angle:.3f} rad with {source} (at most {self.config.max_calibration_error_rad} allowed). "
                "Hold GELLO closer to the pose, or check --teleop.build / --teleop.joint_signs."
            )
        return calibration

    def _save_calibration(self, fpath=None) -> None:
        """Writes the calibration atomically, so an interrupted save never leaves half a file."""
        write_json_atomically(fpath or self.calibration_fpath, draccus.encode(self.calibration))

    def _read_ticks(self) -> dict[str, int]:
        try:
            # A status packet lost once (USB latency, a busy host) is asked for again before the session stops.
            return self.bus.sync_read("Present_Position", normalize=False, num_retry=READ_RETRIES)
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
        action = {f"{name}.pos": self._joint_angle(name, index, ticks[name])
                  for index, name in enumerate(JOINT_MOTOR_NAMES)}
        action["gripper.pos"] = self._gripper_width(ticks[GRIPPER_MOTOR_NAME])
        return action

    def _joint_angle(self, name: str, index: int, ticks: int) -> float:
        angle = joint_angle(ticks, self.calibration[name], index)
        margin = self.config.joint_limit_margin_rad
        low, high = ANY_MODEL_JOINT_LIMITS[index]
        if not low - margin <= angle <= high + margin:
            raise GelloReadingError(
                f"GELLO {name} reads {ticks} ticks = {angle:+.3f} rad, outside its calibrated range "
                f"[{low:.3f}, {high:.3f}] ± {margin} rad (the Franka joint limits). A servo horn may have slipped "
                "or the calibration is wrong: re-run `lerobot-calibrate --teleop.type=gello`."
            )
        return angle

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
