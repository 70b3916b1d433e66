"""A simulated GELLO: eight Dynamixel servos answering on a pseudo-terminal, for tests and dry runs.

LeRobot's ``DynamixelMotorsBus`` (and the Dynamixel SDK under it) talks to this device exactly as it talks
to a real U2D2 adapter: it opens the pty's path as a serial port and exchanges Dynamixel Protocol 2.0
packets. Nothing above the serial line is faked, so the teleoperator, the bus, the SDK's packet
handling, byte stuffing and CRC all run for real. Because a pty path is a file, another process can open
it too: a test creates the device and passes ``--teleop.port=/dev/pts/N`` to ``lerobot-record``.

Run it standalone for a dry run without hardware (prints the port, moves gently around the home pose)::

    python -m lerobot_vgdp.teleoperators.gello.simulated_device
"""

import math
import os
import pty
import select
import threading
import time
import tty
from collections.abc import Callable

import numpy as np
from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

from lerobot_vgdp.franka_conventions import GRIPPER_MAX_WIDTH, HOME_QPOS

HEADER = bytes([0xFF, 0xFF, 0xFD, 0x00])
BROADCAST_ID = 0xFE
INSTRUCTION_PING, INSTRUCTION_READ, INSTRUCTION_WRITE = 0x01, 0x02, 0x03
INSTRUCTION_SYNC_READ, INSTRUCTION_SYNC_WRITE, INSTRUCTION_STATUS = 0x82, 0x83, 0x55
MODEL_NUMBER_ADDRESS, PRESENT_POSITION_ADDRESS = 0, 132
FIRMWARE_VERSION = 52
TICKS_PER_TURN = 4096
QUARTER_TURN_TICKS = TICKS_PER_TURN // 4
XL330_M288, XL330_M077 = 1200, 1190

# The mechanical build of the simulated GELLO: how many quarter turns each servo horn is rotated from the
# Franka joint zero, the joint directions, and the trigger's raw travel.
SIMULATED_QUARTER_TURNS = (2, 2, 2, 3, 2, -3, 2)
SIMULATED_JOINT_SIGNS = (1, 1, 1, 1, 1, -1, 1)
SIMULATED_TRIGGER_OPEN_TICKS = 2800
SIMULATED_TRIGGER_CLOSED_TICKS = 2300


def ticks_for_pose(
    joint_angles: np.ndarray,
    gripper_width: float,
    quarter_turns: tuple[int, ...] = SIMULATED_QUARTER_TURNS,
    signs: tuple[int, ...] = SIMULATED_JOINT_SIGNS,
) -> dict[int, int]:
    """Raw servo ticks (ids 1..8) of a GELLO held at Franka joint angles (rad) with the trigger at a width (m).

    Inverts GELLO's mapping ``angle = sign * ticks * 2π/4096 - offset`` with ``offset = quarter_turns * π/2``.
    """
    ticks = {}
    for index, (angle, turns, sign) in enumerate(zip(joint_angles, quarter_turns, signs, strict=True)):
        raw_angle = angle + turns * math.pi / 2
        ticks[index + 1] = int(round(sign * raw_angle * TICKS_PER_TURN / (2 * math.pi)))
    closed_fraction = 1.0 - gripper_width / GRIPPER_MAX_WIDTH
    travel = SIMULATED_TRIGGER_CLOSED_TICKS - SIMULATED_TRIGGER_OPEN_TICKS
    ticks[8] = int(round(SIMULATED_TRIGGER_OPEN_TICKS + closed_fraction * travel))
    return ticks


def home_pose_ticks() -> dict[int, int]:
    """Ticks of the simulated GELLO at the Franka home pose with the trigger released."""
    return ticks_for_pose(HOME_QPOS, GRIPPER_MAX_WIDTH)


def gentle_motion(elapsed_s: float) -> dict[int, int]:
    """A slow sinusoid around the home pose (±0.15 rad, 0.25 Hz) with the trigger opening and closing."""
    phase = 2 * math.pi * 0.25 * elapsed_s
    angles = HOME_QPOS + 0.15 * math.sin(phase) * np.array([1.0, 0.5, 1.0, 0.5, 1.0, 0.5, 1.0])
    width = GRIPPER_MAX_WIDTH * (0.5 + 0.5 * math.cos(phase))
    return ticks_for_pose(angles, width)


class SimulatedGelloDevice:
    """Seven XL330-M288 joint servos (ids 1..7) and one XL330-M077 trigger (id 8) on a pty.

    Answers PING, READ, WRITE, SYNC_READ and SYNC_WRITE. ``Present_Position`` comes from ``motion`` (a
    function of the seconds since :meth:`start`) or, when it is ``None``, from :meth:`set_ticks`.

    Args:
        motion: Optional ticks-over-time function, e.g. :func:`gentle_motion`.
        unplugged_ids: Servo ids that stay silent, as if their cable were loose.
    """

    def __init__(
        self,
        motion: Callable[[float], dict[int, int]] | None = None,
        unplugged_ids: tuple[int, ...] = (),
    ):
        self.motion = motion
        self.unplugged_ids = set(unplugged_ids)
        self.models = {**dict.fromkeys(range(1, 8), XL330_M288), 8: XL330_M077}
        self.memory = {motor_id: bytearray(1024) for motor_id in self.models}
        for motor_id, model in self.models.items():
            self._store(motor_id, MODEL_NUMBER_ADDRESS, model, 2)
        self.set_ticks(home_pose_ticks())
        self._packets = Protocol2PacketHandler()
        self._master, self._slave = pty.openpty()
        tty.setraw(self._slave)
        self._running = False
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._start_time = time.monotonic()

    @property
    def port(self) -> str:
        return os.ttyname(self._slave)

    def start(self) -> "SimulatedGelloDevice":
        self._start_time = time.monotonic()
        self._running = True
        self._thread.start()
        return self

    def stop(self) -> None:
        self._running = False
        self._thread.join(timeout=2)
        os.close(self._master)
        os.close(self._slave)

    def __enter__(self) -> "SimulatedGelloDevice":
        return self.start()

    def __exit__(self, *exc_info) -> None:
        self.stop()

    def set_ticks(self, ticks: dict[int, int]) -> None:
        for motor_id, value in ticks.items():
            self._store(motor_id, PRESENT_POSITION_ADDRESS, value, 4)

    def _store(self, motor_id: int, address: int, value: int, length: int) -> None:
        self.memory[motor_id][address : address + length] = int(value).to_bytes(length, "little", signed=True)

    def _serve(self) -> None:
        buffer = bytearray()
        while self._running:
            # A short poll so stop() is noticed; os.read would block otherwise.
            readable, _, _ = select.select([self._master], [], [], 0.05)
            if not readable:
                continue
            try:
                buffer += os.read(self._master, 1024)
            except OSError:
                return
            buffer = self._handle_packets(buffer)

    def _handle_packets(self, buffer: bytearray) -> bytearray:
        while True:
            start = buffer.find(HEADER)
            if start < 0 or len(buffer) < start + 7:
                return buffer[start:] if start >= 0 else bytearray()
            length = buffer[start + 5] | buffer[start + 6] << 8
            end = start + 7 + length
            if len(buffer) < end:
                return buffer[start:]
            packet = list(self._packets.removeStuffing(list(buffer[start:end])))
            buffer = buffer[end:]
            self._answer(packet)

    def _answer(self, packet: list[int]) -> None:
        motor_id, instruction = packet[4], packet[7]
        params = packet[8 : 7 + (packet[5] | packet[6] << 8) - 2]
        if self.motion is not None:
            self.set_ticks(self.motion(time.monotonic() - self._start_time))
        if instruction == INSTRUCTION_PING:
            targets = sorted(self.models) if motor_id == BROADCAST_ID else [motor_id]
            for target in targets:
                model = self.models.get(target)
                if model is not None:
                    self._reply(target, [model & 0xFF, model >> 8, FIRMWARE_VERSION])
        elif instruction == INSTRUCTION_READ:
            address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
            if motor_id in self.memory:
                self._reply(motor_id, list(self.memory[motor_id][address : address + length]))
        elif instruction == INSTRUCTION_WRITE:
            address = params[0] | params[1] << 8
            if motor_id in self.memory:
                self.memory[motor_id][address : address + len(params) - 2] = bytes(params[2:])
                self._reply(motor_id, [])
        elif instruction == INSTRUCTION_SYNC_READ:
            address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
            for target in params[4:]:
                if target in self.memory:
                    self._reply(target, list(self.memory[target][address : address + length]))
        elif instruction == INSTRUCTION_SYNC_WRITE:
            self._sync_write(params)

    def _sync_write(self, params: list[int]) -> None:
        address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
        for offset in range(4, len(params), length + 1):
            target = params[offset]
            if target in self.memory:
                self.memory[target][address : address + length] = bytes(params[offset + 1 : offset + 1 + length])

    def _reply(self, motor_id: int, params: list[int]) -> None:
        if motor_id in self.unplugged_ids:
            return
        length = len(params) + 4  # instruction + error + params + 2 CRC bytes
        packet = [*HEADER, motor_id, length & 0xFF, length >> 8, INSTRUCTION_STATUS, 0, *params, 0, 0]
        packet = self._packets.addStuffing(packet)
        total = 7 + (packet[5] | packet[6] << 8)
        crc = self._packets.updateCRC(0, packet, total - 2)
        packet[total - 2], packet[total - 1] = crc & 0xFF, crc >> 8
        os.write(self._master, bytes(packet[:total]))


def main() -> None:
    with SimulatedGelloDevice(motion=gentle_motion) as device:
        print(f"Simulated GELLO on {device.port} (Ctrl-C to stop). Use --teleop.port={device.port}", flush=True)
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()
