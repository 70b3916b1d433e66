"""The Franka hand, driven off the control loop: width targets in, blocking gripper commands in a thread.

Why a thread of its own: libfranka's gripper ``move`` blocks until the fingers reach the width, and against an
object it blocks for as long as the object is there; franky's ``move_async`` first waits for the previous
gripper command to finish. Called from ``send_action``, either stalls LeRobot's 30 Hz loop. So
``request(width)`` only stores the latest target and returns; a worker thread sends one command at a time,
always for the newest target, and a monitor thread reads the width, stops commands that must give way and
reports what went wrong.

The rule from a width target to a command (``choose_command``):

- a target narrower than the fingers are now (by more than the deadband) **grasps**:
  ``grasp(target, speed, force, epsilon_inner, epsilon_outer)``. The fingers close until they reach the
  target or meet an object, then hold it with ``force``; with the default ``epsilon_outer`` (the hand's full
  width) any object wider than the target counts as grasped, so squeezing GELLO's trigger grasps whatever is
  between the fingers;
- a target wider than the fingers **moves** there (``move(target, speed)``): opening releases a grasp;
- a target within the deadband of the last command sends nothing.

A target in the other direction than the running command (open while grasping, close while opening) stops it
first (``stop()``, from the monitor thread). A command running longer than ``command_timeout_s`` is stopped and
reported as a warning. A gripper error (franky / libfranka exception that was not caused by our own stop) is
logged when it happens and raised by :meth:`GripperController.raise_if_failed`, which the robot calls every
step, so the session stops instead of recording commands the hand does not carry out; an unsuccessful grasp
(nothing between the fingers) is only logged.
"""

import logging
import threading
import time
from dataclasses import dataclass

logger = logging.getLogger(__name__)

# A width older than this means the gripper's state stream stopped.
MAX_WIDTH_AGE_S = 2.0
MONITOR_PERIOD_S = 0.005


class GripperError(RuntimeError):
    """The Franka hand failed a command or stopped answering."""


@dataclass(frozen=True)
class GripperSettings:
    """How width targets become gripper commands (see the module docstring).

    Args:
        speed: Finger speed (m/s) of moves and grasps.
        force: Grasping force (N).
        epsilon_inner: A grasp succeeds down to this much narrower than its target (m).
        epsilon_outer: ... and up to this much wider (m).
        deadband: Target changes (m) smaller than this send no command.
        command_timeout_s: A command still running after this long is stopped (s).
    """

    speed: float
    force: float
    epsilon_inner: float
    epsilon_outer: float
    deadband: float
    command_timeout_s: float


@dataclass(frozen=True)
class GripperCommand:
    kind: str  # "move" or "grasp"
    width: float

    def __str__(self) -> str:
        return f"{self.kind}({self.width:.4f} m)"


def choose_command(target: float, current_width: float, settings: GripperSettings) -> GripperCommand:
    """``grasp`` when the target is narrower than the fingers now, else ``move``."""
    return GripperCommand("grasp" if target < current_width - settings.deadband else "move", target)


class GripperController:
    """Runs gripper commands for the latest width target in a worker thread (module docstring).

    Its threads catch every exception (franky's ``CommandException`` / ``NetworkException`` and anything
    else) and report it, so neither can die silently.

    Args:
        gripper: A connected ``franky.Gripper``.
        settings: The command rule's parameters.
    """

    def __init__(self, gripper, settings: GripperSettings):
        self._gripper, self._settings = gripper, settings
        self._condition = threading.Condition()
        self._target: float | None = None
        self._last_commanded: float | None = None
        self._running: GripperCommand | None = None
        self._running_since = 0.0
        self._stopping = False  # a stop of the running command was requested (its abort is expected)
        self._stop_in_flight = False  # no new command may start until the stop has been answered
        self._stop_sent = False  # the running command was sent its stop (it is sent once)
        self._failure: GripperError | None = None
        self._closing = False
        self._width, self._width_time = float(gripper.width), time.monotonic()
        self._threads = [threading.Thread(target=self._work, name="franka-gripper-commands", daemon=True),
                         threading.Thread(target=self._monitor, name="franka-gripper-monitor", daemon=True)]
        for thread in self._threads:
            thread.start()

    @property
    def width(self) -> float:
        """The latest measured finger opening (m); never blocks."""
        age = time.monotonic() - self._width_time
        if age > MAX_WIDTH_AGE_S:
            raise GripperError(f"Franka hand: no gripper state for {age:.1f} s; the gripper connection is lost.")
        return self._width

    def request(self, width: float) -> None:
        """Makes ``width`` the target; returns at once (a running command in the other direction is stopped)."""
        with self._condition:
            self._target = width
            running = self._running
            reverses = running is not None and choose_command(width, self._width, self._settings).kind != running.kind
            if reverses and not self._stopping:
                self._stopping = True
            self._condition.notify_all()

    def raise_if_failed(self) -> None:
        """Raises the first gripper error since the last call, once."""
        with self._condition:
            failure, self._failure = self._failure, None
        if failure is not None:
            raise failure

    def close(self, timeout_s: float = 2.0) -> None:
        """Stops the threads; a running command is stopped, so the hand halts where it is."""
        with self._condition:
            self._closing = True
            self._stopping = self._running is not None
            self._condition.notify_all()
        for thread in self._threads:
            thread.join(timeout=timeout_s)

    def _next_command(self) -> GripperCommand | None:
        with self._condition:
            while not self._closing:
                target = self._target
                reference = self._width if self._last_commanded is None else self._last_commanded
                due = target is not None and abs(target - reference) > self._settings.deadband
                if due and not self._stop_in_flight:
                    command = choose_command(target, self._width, self._settings)
                    self._running, self._running_since = command, time.monotonic()
                    self._stopping = self._stop_sent = False
                    self._last_commanded = target
                    return command
                self._condition.wait()
        return None

    def _work(self) -> None:
        while (command := self._next_command()) is not None:
            settings = self._settings
            try:
                if command.kind == "grasp":
                    succeeded = self._gripper.grasp(command.width, settings.speed, settings.force,
                                                    settings.epsilon_inner, settings.epsilon_outer)
                else:
                    succeeded = self._gripper.move(command.width, settings.speed)
                error = None
            except Exception as raised:
                succeeded, error = False, raised
            self._finish(command, succeeded, error)

    def _finish(self, command: GripperCommand, succeeded: bool, error: BaseException | None) -> None:
        with self._condition:
            stopped, self._running, self._stopping = self._stopping, None, False
            if error is not None and not stopped:
                self._failure = self._failure or GripperError(f"Franka hand: {command} failed: {error}")
                logger.error(f"Franka hand: {command} failed: {error}")
            elif stopped:
                # Stopped for a newer target (sent next), a timeout (not repeated until the target changes) or
                # the end of the session.
                logger.debug(f"Franka hand: {command} stopped.")
            elif not succeeded:
                logger.info(f"Franka hand: {command} ended at {self._width:.4f} m without grasping anything.")
            self._condition.notify_all()

    def _monitor(self) -> None:
        reading_fails = False
        while True:
            try:
                width = float(self._gripper.width)
                with self._condition:
                    self._width, self._width_time = width, time.monotonic()
                reading_fails = False
            except Exception as error:  # franky's, or anything else: this thread must not die silently
                if not reading_fails:  # reported once per outage, not every poll
                    self._record_failure(GripperError(f"Franka hand: reading the gripper state failed: {error}"))
                reading_fails = True
                time.sleep(0.1)
            if self._stop_is_due():
                self._stop_running_command()
            with self._condition:
                if self._closing and self._running is None:
                    return
            time.sleep(MONITOR_PERIOD_S)

    def _stop_is_due(self) -> bool:
        with self._condition:
            if self._running is None:
                return False
            overdue = time.monotonic() - self._running_since > self._settings.command_timeout_s
            if overdue and not self._stopping:
                logger.warning(f"Franka hand: {self._running} still running after "
                               f"{self._settings.command_timeout_s} s (blocked?); stopping it.")
                self._stopping = True
            self._stop_in_flight = self._stopping and not self._stop_sent
            return self._stop_in_flight

    def _stop_running_command(self) -> None:
        try:
            self._gripper.stop()
        except Exception as error:
            self._record_failure(GripperError(f"Franka hand: stop failed: {error}"))
        with self._condition:
            self._stop_in_flight, self._stop_sent = False, True
            self._condition.notify_all()

    def _record_failure(self, failure: GripperError) -> None:
        logger.error(str(failure))
        with self._condition:
            self._failure = self._failure or failure
