"""The calibration procedure behind ``vgdp-calibrate-camera`` (its usage: ``lerobot_vgdp.cli.calibrate_camera``).

Drives a LeRobot robot (``--robot.type=franka``) through board poses, detects the board in each image and solves
the camera → base transform; the entry point (and its ``--help``, which must not import torch) lives in the CLI.
"""

import dataclasses
import json
import sys
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import draccus
import numpy as np
from draccus.utils import ParsingError
from lerobot.robots.config import RobotConfig
from lerobot.robots.utils import make_robot_from_config

from lerobot_vgdp.calibration.board import BoardSpec, BoardView, detect_board, write_board_image
from lerobot_vgdp.calibration.solve import (
    HAND_EYE_METHODS,
    Calibration,
    CalibrationError,
    solve_board_on_table,
    solve_eye_to_hand,
)
from lerobot_vgdp.calibration.transforms import franka_flange_pose, pose_from_xyz_rpy, transform_error
from lerobot_vgdp.franka_conventions import JOINT_LIMITS, MOTOR_NAMES
from lerobot_vgdp.geometry.atomic_io import write_json_atomically

MODES = ("eye_to_hand", "board_on_table")
SIM_BOARD_PLACES = ("gripper", "table")
# A target counts as reached within this (rad), and the arm as still when no joint moved more than STILL_RAD
# between two observations: an image taken while the arm moves pairs the board with the wrong joints.
REACHED_RAD = 0.005
STILL_RAD = 2e-4
CONTROL_PERIOD_S = 1 / 30
# Generated poses stay this far (rad) inside the joint limits, beyond the robot's own clamp margin.
POSE_LIMIT_MARGIN_RAD = 0.1
# Spread per joint, relative to --pose_spread_rad: the wrist joints (5-7) turn the board most per radian of
# shoulder motion avoided, and the shoulder moves the board farthest through the image.
JOINT_SPREAD_WEIGHTS = np.array([0.5, 0.5, 0.5, 0.7, 1.0, 1.0, 1.0])


@dataclass
class CalibrateCameraConfig:
    """Options of ``vgdp-calibrate-camera`` (usage: ``lerobot_vgdp.cli.calibrate_camera``).

    Args:
        robot: The robot with the camera (``--robot.type=franka``); not needed with ``--print_board`` alone.
        camera: Name of the camera in ``--robot.cameras`` (default: the only one).
        mode: ``eye_to_hand`` (board held by the hand) or ``board_on_table`` (board at ``--board_pose``).
        output: hand_eye.json to write.
        board: The ChArUco board (``--board.squares_x``, ``--board.square_m``, ...).
        board_pose: board_on_table: ``[x, y, z, roll, pitch, yaw]`` (m, degrees) of the board frame in the base.
        print_board: Write the printable board (``.png``, or ``.pdf`` at true size) to this file.
        num_poses: eye_to_hand: poses to visit (generated around the start pose).
        pose_spread_rad: eye_to_hand: largest offset of a generated pose from the start pose, per joint (rad).
        poses_path: eye_to_hand: JSON list of 7-joint poses (rad) to visit instead of generated ones.
        seed: Seed of the generated poses.
        min_poses: eye_to_hand: fewest poses the board must be found in.
        frames: board_on_table: images to average over.
        method: ``cv2.calibrateHandEye`` method (park, tsai, horaud, andreff, daniilidis).
        max_residual_mm: Refuse to write when the position residual exceeds this (mm).
        max_residual_deg: Refuse to write when the orientation residual exceeds this (degrees).
        move_timeout_s: Give up on a pose the arm has not settled at after this long (s).
        sim_board: ``--robot.backend=mujoco`` only: put the board into the scene, ``gripper`` or ``table``.
        sim_board_pose: Pose of the simulated table board (same format as ``board_pose``).
    """

    robot: RobotConfig | None = None
    camera: str | None = None
    mode: str = "eye_to_hand"
    output: Path = Path("hand_eye.json")
    board: BoardSpec = field(default_factory=BoardSpec)
    board_pose: list[float] | None = None
    print_board: Path | None = None
    num_poses: int = 12
    pose_spread_rad: float = 0.25
    poses_path: Path | None = None
    seed: int = 0
    min_poses: int = 8
    frames: int = 3
    method: str = "park"
    max_residual_mm: float = 5.0
    max_residual_deg: float = 1.0
    move_timeout_s: float = 30.0
    sim_board: str | None = None
    sim_board_pose: list[float] = field(default_factory=lambda: [0.3, -0.05, 0.004, 180.0, 0.0, 0.0])

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"--mode must be one of {MODES}, got {self.mode!r}.")
        if self.method not in HAND_EYE_METHODS:
            raise ValueError(f"--method must be one of {sorted(HAND_EYE_METHODS)}, got {self.method!r}.")
        if self.robot is not None and self.mode == "board_on_table" and self.board_pose is None:
            raise ValueError("--mode=board_on_table needs --board_pose='[x, y, z, roll, pitch, yaw]' (m, degrees).")
        if self.sim_board is not None and (self.sim_board not in SIM_BOARD_PLACES
                                           or getattr(self.robot, "backend", None) != "mujoco"):
            raise ValueError(f"--sim_board must be one of {SIM_BOARD_PLACES} and needs --robot.backend=mujoco.")
        if self.min_poses < 3 or self.num_poses < 1 or self.frames < 1:
            raise ValueError("Need --min_poses >= 3, --num_poses >= 1 and --frames >= 1.")
        for name in ("board_pose", "sim_board_pose"):  # before the robot is connected, let alone a file written
            pose = getattr(self, name)
            if pose is not None:
                try:
                    pose_from_xyz_rpy(pose)
                except ValueError as error:
                    raise ValueError(f"--{name}: {error}") from error


def generated_poses(start: np.ndarray, count: int, spread: float, seed: int) -> list[np.ndarray]:
    """``count`` joint poses around ``start``, each joint within ``spread`` (weighted) and inside the limits.

    Args:
        start: The 7 start joints (rad), where the board is seen well.
        count: Poses to generate.
        spread: Largest offset per joint (rad), scaled by :data:`JOINT_SPREAD_WEIGHTS`.
        seed: Random seed (the same seed visits the same poses).
    """
    rng = np.random.default_rng(seed)
    lower, upper = JOINT_LIMITS[:, 0] + POSE_LIMIT_MARGIN_RAD, JOINT_LIMITS[:, 1] - POSE_LIMIT_MARGIN_RAD
    offsets = rng.uniform(-1.0, 1.0, size=(count, 7)) * spread * JOINT_SPREAD_WEIGHTS
    return [np.clip(start + offset, lower, upper) for offset in offsets]


def _joints(observation: dict) -> np.ndarray:
    return np.array([observation[name] for name in MOTOR_NAMES[:7]], dtype=np.float64)


def move_to(robot, target: np.ndarray, gripper_width: float, timeout_s: float) -> dict:
    """Drives the arm to ``target`` through the robot's safety layer; returns the first still observation there.

    Args:
        robot: A connected ``franka`` robot.
        target: 7 joint targets (rad).
        gripper_width: Gripper target (m): the width it holds the board at.
        timeout_s: Raise :class:`CalibrationError` when the arm has not settled by then.
    """
    action = dict(zip(MOTOR_NAMES, [*target.tolist(), gripper_width], strict=True))
    deadline, previous = time.monotonic() + timeout_s, None
    while True:
        started = time.monotonic()
        observation = robot.get_observation()
        joints = _joints(observation)
        reached = np.abs(joints - target).max() < REACHED_RAD
        if reached and previous is not None and np.abs(joints - previous).max() < STILL_RAD:
            return observation
        if started > deadline:
            raise CalibrationError(
                f"The arm did not settle at {np.round(target, 3).tolist()} within {timeout_s} s (at "
                f"{np.round(joints, 3).tolist()}); is the pose reachable and the arm free to move?"
            )
        robot.send_action(action)
        previous = joints
        time.sleep(max(0.0, CONTROL_PERIOD_S - (time.monotonic() - started)))


def _camera_name(config: CalibrateCameraConfig, robot) -> str:
    names = sorted(robot.cameras)
    if config.camera is None and len(names) == 1:
        return names[0]
    if config.camera not in names:
        raise ValueError(f"--camera={config.camera!r}: the robot's cameras are {names}; pick one with --camera.")
    return config.camera


def _detect(config: CalibrateCameraConfig, observation: dict, camera: str, matrix: np.ndarray,
            label: str) -> BoardView | None:
    view = detect_board(config.board, observation[camera], matrix)
    seen = f"{view.num_corners} corners, {view.reprojection_px:.2f} px" if view else "board not found"
    print(f"{label}: {seen}", flush=True)
    return view


def _pose_list(config: CalibrateCameraConfig, start: np.ndarray) -> list[np.ndarray]:
    if config.poses_path is None:
        return generated_poses(start, config.num_poses, config.pose_spread_rad, config.seed)
    poses = [np.asarray(pose, dtype=np.float64) for pose in json.loads(Path(config.poses_path).read_text())]
    bad = [index for index, pose in enumerate(poses) if pose.shape != (7,)]
    if bad:
        raise ValueError(f"--poses_path {config.poses_path}: poses {bad} do not have 7 joint angles.")
    # The robot would clamp such a pose and then never reach it: refuse it up front instead of timing out.
    outside = [index for index, pose in enumerate(poses)
               if ((pose < JOINT_LIMITS[:, 0]) | (pose > JOINT_LIMITS[:, 1])).any()]
    if outside:
        raise ValueError(f"--poses_path {config.poses_path}: poses {outside} are outside Franka's joint limits "
                         f"{JOINT_LIMITS.tolist()} (rad).")
    return poses


def calibrate_eye_to_hand(config: CalibrateCameraConfig, robot, camera: str) -> Calibration:
    """Visits the poses, detects the board in each, solves; the arm returns to its start pose at the end.

    Args:
        config: The CLI options.
        robot: The connected ``franka`` robot holding the board.
        camera: Name of the fixed camera.
    """
    if robot.name != "franka":
        raise ValueError(f"eye_to_hand uses Franka's kinematics; --robot.type={robot.name} is not a franka.")
    matrix = robot.cameras[camera].intrinsics.matrix()
    first = robot.get_observation()
    start, width = _joints(first), float(first[MOTOR_NAMES[7]])
    poses = _pose_list(config, start)
    flanges, views = [], []
    for index, target in enumerate(poses):
        observation = move_to(robot, target, width, config.move_timeout_s)
        view = _detect(config, observation, camera, matrix, f"pose {index + 1}/{len(poses)}")
        if view is not None:
            flanges.append(franka_flange_pose(_joints(observation)))
            views.append(view)
    # Back only after a complete sweep: on an error or Ctrl-C the robot's disconnect holds the arm where it is.
    move_to(robot, start, width, config.move_timeout_s)
    if len(views) < config.min_poses:
        raise CalibrationError(
            f"The board was found in {len(views)} of {len(poses)} poses, fewer than --min_poses={config.min_poses}. "
            "Start from a pose where the whole board faces the camera, reduce --pose_spread_rad, or add light."
        )
    return solve_eye_to_hand(config.board, flanges, views, matrix, config.method)


def calibrate_board_on_table(config: CalibrateCameraConfig, robot, camera: str) -> Calibration:
    """Detects the board in ``--frames`` images and solves the camera pose from its known pose.

    Args:
        config: The CLI options (``board_pose`` set).
        robot: The connected robot with the camera.
        camera: Name of the camera.
    """
    matrix = robot.cameras[camera].intrinsics.matrix()
    views = [
        view for index in range(config.frames)
        if (view := _detect(config, robot.get_observation(), camera, matrix, f"frame {index + 1}/{config.frames}"))
    ]
    if not views:
        raise CalibrationError(
            f"The board was not found in any of {config.frames} images from camera '{camera}'; check that it is "
            f"the board of --board ({config.board.squares_x}x{config.board.squares_y} {config.board.dictionary}), "
            "fully in view and lit."
        )
    return solve_board_on_table(pose_from_xyz_rpy(config.board_pose), views, matrix)


def _put_simulated_board(robot, config: CalibrateCameraConfig) -> None:
    # The Franka robot builds its MuJoCo backend from the robot config alone, which has no board: swap in a
    # backend whose scene has one before connecting (only the simulator's scene differs).
    from lerobot_vgdp.robots.franka.mujoco_backend import MujocoFrankaBackend

    robot.backend = MujocoFrankaBackend(robot.config.cameras, config.sim_board, config.sim_board_pose)
    robot.cameras = robot.backend.cameras


def result_json(config: CalibrateCameraConfig, calibration: Calibration, robot, camera: str) -> dict:
    """The hand_eye.json content: ``camera_extrinsics`` (what the camera configs read) and the provenance."""
    content = {
        "camera_extrinsics": calibration.camera_to_base.tolist(),
        "camera": camera,
        "mode": calibration.mode,
        "num_views": calibration.num_views,
        "residual_mm": calibration.residual_mm,
        "residual_deg": calibration.residual_deg,
        "reprojection_px": calibration.reprojection_px,
        "camera_intrinsics": robot.cameras[camera].intrinsics.to_dict(),
        "board": dataclasses.asdict(config.board),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    if calibration.board_to_flange is not None:
        content["board_to_flange"] = calibration.board_to_flange.tolist()
    if config.board_pose is not None and calibration.mode == "board_on_table":
        content["board_pose"] = config.board_pose
    if config.sim_board is not None:  # the simulator knows the answer: record how far the calibration is from it
        error_mm, error_deg = transform_error(calibration.camera_to_base, robot.cameras[camera].extrinsics)
        content["simulated_error"] = {"mm": error_mm, "deg": error_deg}
    return content


def run(config: CalibrateCameraConfig) -> Calibration | None:
    """Prints the board and/or calibrates and writes ``config.output``; returns the calibration (None: none run).

    Args:
        config: The parsed options.
    """
    if config.print_board is not None:
        write_board_image(config.board, str(config.print_board))
        print(f"Wrote the board ({config.board.squares_x}x{config.board.squares_y} squares of "
              f"{config.board.square_m * 1000:g} mm) to {config.print_board}; print it at 100 % scale.")
    if config.robot is None:
        if config.print_board is None:
            raise ValueError("Nothing to do: pass --robot.type=... to calibrate, or --print_board=FILE.")
        return None
    robot = make_robot_from_config(config.robot)
    if config.sim_board is not None:
        _put_simulated_board(robot, config)
    robot.connect()
    try:
        camera = _camera_name(config, robot)
        solve = calibrate_eye_to_hand if config.mode == "eye_to_hand" else calibrate_board_on_table
        calibration = solve(config, robot, camera)
        calibration.check(config.max_residual_mm, config.max_residual_deg)
        Path(config.output).parent.mkdir(parents=True, exist_ok=True)
        write_json_atomically(config.output, result_json(config, calibration, robot, camera))
    finally:
        robot.disconnect()
    print(f"{calibration.mode}: {calibration.num_views} views, residual {calibration.residual_mm:.2f} mm / "
          f"{calibration.residual_deg:.3f} deg, reprojection {calibration.reprojection_px:.2f} px. "
          f"Wrote {config.output}.")
    return calibration


def main(argv: list[str], prog: str) -> int:
    """Parses ``argv`` as ``prog``'s flags and calibrates; errors end the process with status 1 and a message
    naming the numbers."""
    try:
        config = draccus.parse(config_class=CalibrateCameraConfig, args=argv, prog=prog)
        run(config)
    except ParsingError as error:
        # draccus wraps the configs' own ValueErrors ("--mode=board_on_table needs --board_pose ..."), one
        # ParsingError per nesting level (--robot.* inside the CLI's config): report the innermost.
        while isinstance(error, ParsingError) and error.__cause__ is not None:
            error = error.__cause__
        sys.exit(f"{prog}: error: {error}")
    except (CalibrationError, ValueError, FileNotFoundError, ConnectionError) as error:
        sys.exit(f"{prog}: error: {error}")
    return 0
