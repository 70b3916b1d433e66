"""A simulated Franka on 127.0.0.1 that speaks libfranka's network protocol, for tests and dry runs.

It is franky-sim (``pip install franky-sim``, by franky's author): a MuJoCo FR3 behind the robot (port 1337)
and gripper (port 1338) servers of libfranka's protocol, so ``franky.Robot("127.0.0.1")`` and
``franky.Gripper("127.0.0.1")`` connect to it exactly as to a control box and everything from franky down to
libfranka's sockets runs for real. franky-sim leaves out what the real controller does on errors; this module
adds it on the server side, as the libfranka sources describe the real robot:

- **Reflexes.** :meth:`SimulatedFranka.trigger_reflex` aborts the running motion like a collision reflex: the
  Move command is answered ``kReflexAborted``, the state reports robot mode Reflex with the error flags, new
  Move commands are rejected ``kCommandNotPossibleRejected`` until an automatic error recovery (franky's
  ``recover_from_errors``) clears them.
- **A blocking gripper.** With an object between the fingers (:meth:`SimulatedFranka.place_object`) the
  fingers stop at its width; a ``move`` to a narrower width is then never answered (the real hand's ``move``
  blocks until the width is reached), a ``grasp`` succeeds when the width is within its epsilons.
- **Stop answers the running gripper command** (``kAborted``), and grasp requests are read in libfranka's
  field order (width, epsilon inner, epsilon outer, speed, force); franky-sim 1.0.4 does neither.

Dry run without hardware (prints the address; then ``--robot.backend=franky --robot.robot_ip=127.0.0.1
--robot.model=fr3 --robot.realtime=false``)::

    python -m lerobot_vgdp.robots.franka.simulated_franka
"""

import struct
import time
from types import SimpleNamespace

import numpy as np

from lerobot_vgdp.franka_conventions import GRIPPER_MAX_WIDTH, HOME_QPOS

INSTALL_HINT = "pip install franky-sim  (the simulated Franka used by the tests and the dry run)"
# A move whose fingers settled this far from the requested width was stopped by an object.
BLOCKED_TOLERANCE_M = 0.001
# Indices into libfranka's franka::Errors flags (include/franka/errors.h, 41 in robot server version 10).
ERROR_FLAG_INDEX = {"joint_reflex": 6, "cartesian_reflex": 7}


def _import_franky_sim():
    """franky-sim's modules, by short name."""
    try:
        import franky_sim
        from franky_sim import (
            franka_gripper_protocol,
            franka_gripper_server,
            franka_robot_protocol,
            franka_robot_server,
            mujoco_simulator,
        )
    except ImportError as error:
        raise ImportError(
            f"The simulated Franka needs franky-sim ({error}). Install it with:\n  {INSTALL_HINT}"
        ) from error
    return SimpleNamespace(package=franky_sim, gripper_protocol=franka_gripper_protocol,
                           gripper_server=franka_gripper_server, protocol=franka_robot_protocol,
                           robot_server=franka_robot_server, mujoco=mujoco_simulator)


def _server_classes():
    """The simulation server whose robot and gripper servers behave as the real controller does on errors (module
    docstring)."""
    sim = _import_franky_sim()
    return _simulation_server_class(sim, _robot_commands(sim.protocol), _gripper_server_class(sim))


def _gripper_server_class(sim):
    """The gripper server: libfranka's grasp field order, a hand an object blocks, stop answering the command."""
    protocol, gripper_protocol = sim.protocol, sim.gripper_protocol
    gripper_command = gripper_protocol.GripperCommand
    settle_steps = getattr(sim.gripper_server, "_SETTLE_STEPS", 100)  # ticks of a still hand before it answers

    class LibfrankaOrderGrasp(gripper_protocol.GripperGraspCommand):
        @classmethod
        def from_bytes(cls, data, command_id, client_socket):
            width, epsilon_inner, epsilon_outer, speed, force = struct.unpack_from("<ddddd", data)
            return cls(command_id, client_socket, width, epsilon_inner, epsilon_outer, speed, force)

    class GripperServer(sim.gripper_server.FrankaGripperServer):
        object_width: float | None = None

        def __init__(self, robot, hostname):
            super().__init__(robot, hostname)
            self.commands: list[tuple] = []  # what reached the hand, for tests
            self._FrankaServer__command_class_map[gripper_command.kGrasp] = LibfrankaOrderGrasp

        def _reachable(self, width: float) -> float:
            # The fingers cannot close past the object; the command keeps its requested width.
            return width if self.object_width is None else max(width, self.object_width)

        def start_move(self, width, speed, command_id, tcp_socket):
            self.commands.append(("move", width, speed))
            super().start_move(self._reachable(width), speed, command_id, tcp_socket)
            self._goal_width = width

        def start_grasp(self, width, speed, force, epsilon_inner, epsilon_outer, command_id, tcp_socket):
            self.commands.append(("grasp", width, speed, force, epsilon_inner, epsilon_outer))
            super().start_grasp(self._reachable(width), speed, force, epsilon_inner, epsilon_outer, command_id,
                                tcp_socket)
            self._goal_width = width

        def _check_motion_state(self):
            about_to_answer = self._settling_steps >= settle_steps - 1
            blocked = abs(self._robot.hand_width - self._goal_width) > BLOCKED_TOLERANCE_M
            if self._pending_command_type == gripper_command.kMove and about_to_answer and blocked:
                return  # the real hand's move never reports while an object holds the fingers apart
            super()._check_motion_state()

        def stop(self, command_id, tcp_socket):
            if self._pending_command_id is not None:
                protocol.BaseCommand.send_response(self._pending_tcp_socket, self._pending_command_type,
                                                   self._pending_command_id,
                                                   gripper_protocol.GripperCommandStatus.kAborted,
                                                   command_type_struct="H", status_type_struct="H")
            super().stop(command_id, tcp_socket)

    return GripperServer


def _robot_commands(protocol) -> dict:
    """Robot commands as the real controller answers them: no motion in reflex, recovery clears the reflex."""
    move_status, robot_command = protocol.MoveStatus, protocol.RobotCommand

    class RejectingMove(protocol.MoveCommand):
        def handle(self, server):
            if server.reflex_errors:
                self.reply(move_status.kCommandNotPossibleRejected)
            else:
                super().handle(server)

    class ClearingRecovery(protocol.AutomaticErrorRecoveryCommand):
        def handle(self, server):
            if server.refuse_recovery:  # e.g. a joint at its limit: the real robot needs guiding by hand
                self.reply(protocol.AutomaticErrorRecoveryStatus.kManualErrorRecoveryRequiredRejected)
                return
            # The errors clear now; the reply follows on the next tick, after a state without them went out.
            server.reflex_errors = ()
            server.pending_replies.append(super().handle)

    class RecordedCollisionBehavior(protocol.SetCollisionBehaviorCommand):
        def handle(self, server):
            server.collision_thresholds = (self.upper_torque_thresholds_nominal, self.upper_force_thresholds_nominal)
            super().handle(server)

    return {robot_command.kMove: RejectingMove, robot_command.kAutomaticErrorRecovery: ClearingRecovery,
            robot_command.kSetCollisionBehavior: RecordedCollisionBehavior}


def _simulation_server_class(sim, commands: dict, gripper_server_class):
    """The simulation server with robot servers that raise reflexes and use ``commands`` and the gripper server."""
    protocol = sim.protocol
    move_status, robot_command = protocol.MoveStatus, protocol.RobotCommand

    class RobotServer(sim.robot_server.FrankaRobotServer):
        def __init__(self, robot, hostname_candidates):
            self.reflex_errors: tuple[str, ...] = ()
            self.pending_reflex: tuple[str, ...] = ()
            self.pending_replies: list = []
            self.collision_thresholds: tuple[list[float], list[float]] | None = None
            self.refuse_recovery = False
            super().__init__(robot, hostname_candidates)
            self._FrankaServer__command_class_map.update(commands)

        def _bind_children(self, hostname):
            gripper = gripper_server_class(self.robot, hostname)
            gripper.init()
            self._FrankaRobotServer__gripper_server = gripper

        def _pre_process_commands(self):
            replies, self.pending_replies = self.pending_replies, []
            for reply in replies:
                reply(self)
            super()._pre_process_commands()

        def _post_process_commands(self):
            if self.pending_reflex and self.current_motion_id:
                # As the controller does: answer the Move, stop generating, report Reflex in the state.
                protocol.BaseCommand.send_response(self._tcp_socket, robot_command.kMove, self.current_motion_id,
                                                   move_status.kReflexAborted)
                self.stop_motion(send_preemption_signal=False)
                self.reset_current_motion_id()
                self.reflex_errors, self.pending_reflex = self.pending_reflex, ()
            super()._post_process_commands()

        @property
        def robot_state(self):
            state = super().robot_state
            if not self.reflex_errors:
                return state
            flags = [False] * len(state.errors)
            for name in self.reflex_errors:
                flags[ERROR_FLAG_INDEX[name]] = True
            return state.replace(robot_mode=protocol.RobotMode.kReflex, errors=tuple(flags), reflex_reason=tuple(flags))

    class SimulationServer(sim.package.SimulationServer):
        def init(self):
            for robot in self.sim.robots:
                server = RobotServer(robot, self._remaining_hostname_candidates)
                server.init()
                self.robot_servers.append(server)
            self.sim.start()

    return SimulationServer


class SimulatedFranka:
    """franky-sim's MuJoCo FR3 with a Franka hand, served on ``hostname`` at real-time pace in a thread.

    Args:
        hostname: Loopback address to serve on (ports 1337 and 1338); ``None``: the first free one of
            127.0.0.1, 127.0.0.2, ... (so several simulated arms, e.g. of parallel tests, can run at once).
        initial_joints: Joint positions (rad) the arm starts at.
        initial_width: Finger opening (m) the hand starts at.
    """

    def __init__(self, hostname: str | None = None, initial_joints=HOME_QPOS,
                 initial_width: float = GRIPPER_MAX_WIDTH):
        sim = _import_franky_sim()
        self._simulator = sim.mujoco.MujocoSimulator(enable_visualization=False)
        self._model = self._simulator.add_robot(initial_q=tuple(initial_joints), initial_hand_width=initial_width)
        candidates = sim.package.LocalHostnames() if hostname is None else [hostname]
        self._server = _server_classes()(self._simulator, hostname_candidates=candidates)

    def start(self) -> "SimulatedFranka":
        self._simulator.__enter__()
        self._server.init()
        self._server.run_async()
        return self

    def stop(self) -> None:
        self._server.cleanup()
        self._simulator.__exit__(None, None, None)

    def __enter__(self) -> "SimulatedFranka":
        return self.start()

    def __exit__(self, *exc_info) -> None:
        self.stop()

    @property
    def hostname(self) -> str:
        return self._robot_server.hostname

    @property
    def _robot_server(self):
        return self._server.robot_servers[0]

    @property
    def joint_positions(self) -> np.ndarray:
        # The raw simulator state: ``state`` (the protocol's) must only be read by the server thread.
        return np.array(self._model.inner_state.q)

    @property
    def finger_width(self) -> float:
        return float(self._model.hand_width)

    @property
    def collision_thresholds(self) -> tuple[list[float], list[float]] | None:
        """The (upper nominal) joint torque and Cartesian force thresholds last set by the client."""
        return self._robot_server.collision_thresholds

    @property
    def in_reflex(self) -> bool:
        return bool(self._robot_server.reflex_errors)

    def trigger_reflex(self, errors: tuple[str, ...] = ("cartesian_reflex",), timeout_s: float = 5.0) -> None:
        """Aborts the running motion by a reflex (waits until a motion runs and the reflex is in effect)."""
        unknown = set(errors) - set(ERROR_FLAG_INDEX)
        if unknown:
            raise ValueError(f"Unknown reflex errors {sorted(unknown)}; expected some of {sorted(ERROR_FLAG_INDEX)}.")
        self._robot_server.pending_reflex = tuple(errors)
        deadline = time.monotonic() + timeout_s
        while not self.in_reflex:
            if time.monotonic() > deadline:
                raise TimeoutError(f"No motion ran within {timeout_s} s, so no reflex could abort one.")
            time.sleep(0.001)

    @property
    def gripper_commands(self) -> list[tuple]:
        """Every gripper command received: ``("move", width, speed)`` or ``("grasp", width, speed, force,
        epsilon_inner, epsilon_outer)``."""
        return list(self._robot_server.gripper_server.commands)

    def refuse_recovery(self, refuse: bool = True) -> None:
        """Makes automatic error recovery fail, as on a robot that needs a manual recovery."""
        self._robot_server.refuse_recovery = refuse

    def place_object(self, width_m: float) -> None:
        """Puts an object of ``width_m`` between the fingers: they stop there when closing."""
        self._robot_server.gripper_server.object_width = width_m

    def remove_object(self) -> None:
        self._robot_server.gripper_server.object_width = None


def main() -> None:
    with SimulatedFranka() as franka:
        print(f"Simulated Franka on {franka.hostname} (Ctrl-C to stop). Use --robot.robot_ip={franka.hostname} "
              "--robot.model=fr3 --robot.realtime=false", flush=True)
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()
