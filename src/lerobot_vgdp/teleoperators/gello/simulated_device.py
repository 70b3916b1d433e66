"""A simulated GELLO: eight Dynamixel servos answering on a pseudo-terminal, for tests and dry runs.

LeRobot's Dynamixel bus (the Dynamixel SDK under it on LeRobot 0.6, rustypot on 0.7) talks to this device exactly
as it talks to a real U2D2 adapter: it opens the pty's path as a serial port and exchanges Dynamixel Protocol 2.0
packets. Nothing above the serial line is faked, so the teleoperator, the bus, the SDK's packet
handling, byte stuffing and CRC all run for real. Because a pty path is a file, another process can open
it too: a test creates the device and passes ``--teleop.port=/dev/pts/N`` to ``lerobot-record``.

Like real XL330s, each servo keeps its id (control table address 7) and baud rate (address 8) in its memory,
answers only packets for its id sent at its baud rate (the line speed the host set on the pty), and takes new
values of both by WRITE, as ``lerobot-setup-motors`` sends them. ``connected_slots`` models which servos are
plugged in (the setup connects one at a time); a servo's slot is its place in the arm, 1 (base) to 8 (trigger).

Run it standalone for a dry run without hardware (prints the port, moves gently around the home pose)::

    python -m lerobot_vgdp.teleoperators.gello.simulated_device
"""

import fcntl
import gc
import math
import os
import pty
import select
import struct
import sys
import termios
import threading
import time
import tty
from collections.abc import Callable

import numpy as np
from dynamixel_sdk import port_handler
from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

from lerobot_vgdp.franka_conventions import GRIPPER_MAX_WIDTH, HOME_QPOS

HEADER = bytes([0xFF, 0xFF, 0xFD, 0x00])
BROADCAST_ID = 0xFE
INSTRUCTION_PING, INSTRUCTION_READ, INSTRUCTION_WRITE = 0x01, 0x02, 0x03
INSTRUCTION_SYNC_READ, INSTRUCTION_SYNC_WRITE, INSTRUCTION_STATUS = 0x82, 0x83, 0x55
MODEL_NUMBER_ADDRESS, ID_ADDRESS, BAUD_RATE_ADDRESS, PRESENT_POSITION_ADDRESS = 0, 7, 8, 132
# The X-series Baud_Rate register value of each rate (the XL330 leaves the factory at 57,600, id 1).
BAUD_RATE_VALUES = {9_600: 0, 57_600: 1, 115_200: 2, 1_000_000: 3, 2_000_000: 4, 3_000_000: 5, 4_000_000: 6}
FACTORY_BAUDRATE = 57_600
FIRMWARE_VERSION = 52
TICKS_PER_TURN = 4096
QUARTER_TURN_TICKS = TICKS_PER_TURN // 4
XL330_M288, XL330_M077 = 1200, 1190
# A line speed given in numbers rather than as a B<rate> constant (Linux's BOTHER): what rustypot's serial library
# (LeRobot 0.7) sets, pyserial (the Dynamixel SDK, LeRobot 0.6) sets the constants. Linux's TCGETS2 ioctl reads
# struct termios2, whose c_ispeed (after 4 flag words, c_line and 19 control characters) holds the number.
BOTHER = 0o010000
TCGETS2, TERMIOS2_SIZE, TERMIOS2_ISPEED_OFFSET = 0x802C542A, 44, 36
# The servos answer from a Python thread, not within a USB adapter's latency. While the device runs, for a host in
# the same process (the tests): Python switches threads at least this often (s), as the Dynamixel SDK (LeRobot 0.6)
# busy-waits for an answer holding the GIL; the SDK allows this much latency (ms, its LATENCY_TIMER, 16 for a U2D2)
# twice per packet, so that a thread the CPU scheduler holds back a while (other tests and trainings on the same two
# cores) still answers in time; start() returns once the thread is serving; and the objects that
# exist when the device starts are left out of garbage collections (gc.freeze): a full collection of a process that
# has torch, MuJoCo and LeRobot loaded stops every thread for ~0.4 s, longer than a host waits for an answer.
SWITCH_INTERVAL_S = 0.0005
SDK_LATENCY_ALLOWANCE_MS = 150

# The mechanical build of the simulated GELLO: by how many quarter turns each servo's zero sits from the
# Franka joint zero (gello_software's joint_offsets / (π/2)), the joint directions (a standard build), and the
# trigger's raw travel.
SIMULATED_QUARTER_TURNS = (2, 2, 2, 3, 2, 3, 2)
SIMULATED_JOINT_SIGNS = (1, 1, 1, 1, 1, -1, 1)
SIMULATED_TRIGGER_OPEN_TICKS = 2800
SIMULATED_TRIGGER_CLOSED_TICKS = 2300


def ticks_for_pose(
    joint_angles: np.ndarray,
    gripper_width: float,
    quarter_turns: tuple[int, ...] = SIMULATED_QUARTER_TURNS,
    signs: tuple[int, ...] = SIMULATED_JOINT_SIGNS,
) -> dict[int, int]:
    """Raw servo ticks (slots 1..8) of a GELLO held at Franka joint angles (rad) with the trigger at a width (m).

    Inverts gello_software's mapping ``angle = sign * (raw - offset)``, ``raw = ticks * 2π/4096``, with
    ``offset = quarter_turns * π/2``.
    """
    ticks = {}
    for index, (angle, turns, sign) in enumerate(zip(joint_angles, quarter_turns, signs, strict=True)):
        raw_angle = sign * angle + turns * math.pi / 2
        ticks[index + 1] = int(round(raw_angle * TICKS_PER_TURN / (2 * math.pi)))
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
    """Seven XL330-M288 joint servos (slots 1..7) and one XL330-M077 trigger (slot 8) on a pty.

    Answers PING, READ, WRITE, SYNC_READ and SYNC_WRITE. ``Present_Position`` comes from ``motion`` (a
    function of the seconds since :meth:`start`) or, when it is ``None``, from :meth:`set_ticks`.

    Args:
        motion: Optional ticks-over-time function, e.g. :func:`gentle_motion`.
        unplugged_ids: Servos (slots) that stay silent, as if their cable were loose.
        baudrate: The rate every servo is set to (57,600 as a GELLO is set up by gello_software).
        factory_new: Servos as they leave the factory: all with id 1 at 57,600 baud (for ``lerobot-setup-motors``).
    """

    def __init__(
        self,
        motion: Callable[[float], dict[int, int]] | None = None,
        unplugged_ids: tuple[int, ...] = (),
        baudrate: int = FACTORY_BAUDRATE,
        factory_new: bool = False,
    ):
        self.motion = motion
        self.unplugged_ids = set(unplugged_ids)
        self.connected_slots: set[int] | None = None  # None: all plugged in
        self.models = {**dict.fromkeys(range(1, 8), XL330_M288), 8: XL330_M077}
        self.memory = {slot: bytearray(1024) for slot in self.models}
        for slot, model in self.models.items():
            self._store(slot, MODEL_NUMBER_ADDRESS, model, 2)
            self.memory[slot][ID_ADDRESS] = 1 if factory_new else slot
            self.memory[slot][BAUD_RATE_ADDRESS] = BAUD_RATE_VALUES[FACTORY_BAUDRATE if factory_new else baudrate]
        self.set_ticks(home_pose_ticks())
        self._packets = Protocol2PacketHandler()
        self._master, self._slave = pty.openpty()
        tty.setraw(self._slave)
        self._line_speeds = {getattr(termios, f"B{rate}"): rate for rate in BAUD_RATE_VALUES}
        self._running = False
        self._serving = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._start_time = time.monotonic()

    @property
    def port(self) -> str:
        return os.ttyname(self._slave)

    def start(self) -> "SimulatedGelloDevice":
        self._start_time = time.monotonic()
        self._host_settings = sys.getswitchinterval(), port_handler.LATENCY_TIMER
        sys.setswitchinterval(min(self._host_settings[0], SWITCH_INTERVAL_S))
        port_handler.LATENCY_TIMER = max(self._host_settings[1], SDK_LATENCY_ALLOWANCE_MS)
        gc.freeze()
        self._running = True
        self._thread.start()
        if not self._serving.wait(timeout=10):
            raise RuntimeError("the simulated GELLO's serving thread did not start within 10 s")
        return self

    def stop(self) -> None:
        self._running = False
        self._thread.join(timeout=2)
        sys.setswitchinterval(self._host_settings[0])
        port_handler.LATENCY_TIMER = self._host_settings[1]
        gc.unfreeze()
        os.close(self._master)
        os.close(self._slave)

    def __enter__(self) -> "SimulatedGelloDevice":
        return self.start()

    def __exit__(self, *exc_info) -> None:
        self.stop()

    def set_ticks(self, ticks: dict[int, int]) -> None:
        """Present positions by slot (1..8)."""
        for slot, value in ticks.items():
            self._store(slot, PRESENT_POSITION_ADDRESS, value, 4)

    def servo_settings(self, slot: int) -> tuple[int, int]:
        """The (id, baud rate) a servo holds in its memory."""
        memory = self.memory[slot]
        rates = {value: rate for rate, value in BAUD_RATE_VALUES.items()}
        return memory[ID_ADDRESS], rates[memory[BAUD_RATE_ADDRESS]]

    def _store(self, slot: int, address: int, value: int, length: int) -> None:
        self.memory[slot][address : address + length] = int(value).to_bytes(length, "little", signed=True)

    def _line_baudrate(self) -> int | None:
        # The host sets the speed on its end of the pty; both ends share the terminal settings.
        speed = termios.tcgetattr(self._slave)[4]
        if speed != BOTHER:
            return self._line_speeds.get(speed)
        termios2 = fcntl.ioctl(self._slave, TCGETS2, bytes(TERMIOS2_SIZE))
        rate = struct.unpack_from("<I", termios2, TERMIOS2_ISPEED_OFFSET)[0]
        return rate if rate in BAUD_RATE_VALUES else None

    def _listening_slots(self, motor_id: int) -> list[int]:
        """Slots of the plugged-in servos with ``motor_id`` (or all, for broadcast) at the line's speed."""
        line_rate = self._line_baudrate()
        return [
            slot for slot in self.models
            if (self.connected_slots is None or slot in self.connected_slots)
            and slot not in self.unplugged_ids
            and motor_id in (BROADCAST_ID, self.memory[slot][ID_ADDRESS])
            and line_rate is not None and self.memory[slot][BAUD_RATE_ADDRESS] == BAUD_RATE_VALUES[line_rate]
        ]

    def _serve(self) -> None:
        buffer = bytearray()
        self._serving.set()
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
            for slot in self._listening_slots(motor_id):
                model = self.models[slot]
                self._reply(slot, [model & 0xFF, model >> 8, FIRMWARE_VERSION])
        elif instruction == INSTRUCTION_READ:
            address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
            for slot in self._listening_slots(motor_id):
                self._reply(slot, list(self.memory[slot][address : address + length]))
        elif instruction == INSTRUCTION_WRITE:
            address = params[0] | params[1] << 8
            for slot in self._listening_slots(motor_id):
                reply_id = self.memory[slot][ID_ADDRESS]  # the status packet still carries the old id
                self.memory[slot][address : address + len(params) - 2] = bytes(params[2:])
                self._reply(slot, [], reply_id)
        elif instruction == INSTRUCTION_SYNC_READ:
            address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
            for target in params[4:]:
                for slot in self._listening_slots(target):
                    self._reply(slot, list(self.memory[slot][address : address + length]))
        elif instruction == INSTRUCTION_SYNC_WRITE:
            self._sync_write(params)

    def _sync_write(self, params: list[int]) -> None:
        address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
        for offset in range(4, len(params), length + 1):
            for slot in self._listening_slots(params[offset]):
                self.memory[slot][address : address + length] = bytes(params[offset + 1 : offset + 1 + length])

    def _reply(self, slot: int, params: list[int], motor_id: int | None = None) -> None:
        motor_id = self.memory[slot][ID_ADDRESS] if motor_id is None else motor_id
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
