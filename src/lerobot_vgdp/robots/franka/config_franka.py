"""Configuration of the Franka robot (``--robot.type=franka``)."""

from dataclasses import dataclass, field
from pathlib import Path

from lerobot.cameras.configs import CameraConfig
from lerobot.robots.config import RobotConfig

from lerobot_vgdp.cameras.configs import MujocoRGBDCameraConfig
from lerobot_vgdp.franka_conventions import GRIPPER_MAX_WIDTH, ROBOT_MODELS
from lerobot_vgdp.lerobot_compat import is_lerobot_07

BACKENDS = ("mujoco", "franky")
DEPTH_FORMATS = ("mm", "packed")
MOTION_ERROR_ACTIONS = ("stop", "recover")


@RobotConfig.register_subclass("franka")
@dataclass(kw_only=True)
class FrankaConfig(RobotConfig):
    """Franka Panda or FR3 with the Franka hand and RGB-D cameras, real (franky) or simulated (MuJoCo).

    Args:
        backend: ``mujoco`` (simulated Panda + ``mujoco_rgbd`` cameras, for tests and dry runs) or ``franky``
            (the real arm over FCI; cameras of type ``realsense_rgbd``).
        robot_ip: FCI address of the control box (``franky`` backend).
        model: ``panda`` (Franka Emika Panda / FER) or ``fr3`` (Franka Research 3): selects the joint limits of
            the safety layer (Franka's datasheets; neither model's ranges contain the other's). Not given with
            ``franky``: the limits both models share, within either arm's. The ``mujoco`` backend simulates a
            Panda.
        realtime: ``franky``: require a real-time kernel, as franky does by default (libfranka's 1 kHz loop
            misses deadlines without one). ``false`` only for the simulated Franka or a bench test.
        cameras: RGB-D cameras by name; each gives observation ``<name>`` (H,W,3) and ``<name>_depth`` (H,W,1).
            Default: one simulated ``front`` camera with ``mujoco``, none with ``franky`` (teleoperation and
            replay need none; recording and a policy do).
        depth_format: ``mm``: each camera's depth as ``<name>_depth``, (H,W,1) uint16 millimetres, what datasets
            store and a policy on this computer reads. ``packed``: as ``<name>_depth_packed``, (H,W,3) uint8 (high
            byte, low byte, validity; ``geometry/packed_depth.py``), for LeRobot 0.7's remote inference
            (``lerobot-rollout --inference.type=remote``), which carries no uint16 image; the checkpoint's
            preprocessor unpacks it exactly. Not for recording: a dataset would encode it as lossy video.
        max_joint_step_rad: Largest change of a joint target per ``send_action`` relative to the measured
            joint position (rad). Bounds the speed (≈ step × control rate) and makes moves ramp.
        joint_limit_margin_rad: Targets are clamped this far inside the model's joint limits (rad).
        max_start_offset_rad: The first action after connecting is refused when a joint target is further than
            this from the measured pose (rad), as gello_software refuses to start above 0.8 rad: GELLO (or the
            policy's first action) and the arm must start close together.
        workspace_min_m, workspace_max_m: Corners (x, y, z, m, robot base frame) of the box the hand's tool
            centre point (between the fingertips) must stay in. A target leaving it stops the arm at the
            boundary; from outside, only moves back towards the box are allowed.
        table_height_m: z (m, base frame) of the table plane; the elbow, wrist, flange and tool centre point
            must stay ``table_clearance_m`` above it. 0 for an arm standing on the table.
        table_clearance_m: See ``table_height_m`` (m). The targets stop at the limit; the moving arm overruns it
            by its braking distance (3-15 mm at the default speed on the simulated Franka).
        max_observation_age_s: ``send_action`` refuses to move when the latest observation (robot state or
            any camera frame) is older than this (s): the policy or teleoperator acted on a stale picture.
        relative_dynamics_factor: ``franky``: fraction of Franka's velocity/acceleration/jerk limits.
        collision_torque_thresholds_nm: ``franky``: joint torque (Nm, 7 values) above which the controller
            stops the arm with a reflex (libfranka's collision behaviour); franky's default is 20 Nm.
        collision_force_thresholds_n: ``franky``: end-effector force/torque (N, Nm; 6 values: x, y, z, roll,
            pitch, yaw) above which the arm stops; franky's default is 30.
        on_motion_error: ``franky``: what a motion error (a reflex after a collision, a limit violation, a
            network loss) does at the next step. ``stop``: recover the controller (automatic error recovery),
            hold, and raise the error, ending the session. ``recover``: recover, log the error and go on from
            where the arm stopped (for teleoperation, where the operator backs off).
        gripper_speed: ``franky``: finger speed (m/s) of moves and grasps.
        gripper_force_n: ``franky``: grasping force (N) of a closing command.
        gripper_epsilon_inner_m, gripper_epsilon_outer_m: ``franky``: a grasp counts as successful when the
            fingers stop between ``target - inner`` and ``target + outer`` (m). The default outer epsilon is the
            hand's full width: closing on any object is a grasp.
        gripper_width_deadband: ``franky``: smallest width change (m) worth re-commanding the hand.
        gripper_command_timeout_s: ``franky``: a gripper command still running after this long is stopped (s).
        command_log_path: Optional JSON Lines file; every commanded step appends the measured pose, the
            requested and the sent (clamped) targets (see ``command_log.py``). An audit trail of a session.
    """

    backend: str = "mujoco"
    robot_ip: str | None = None
    model: str | None = None
    realtime: bool = True
    cameras: dict[str, CameraConfig] | None = None
    depth_format: str = "mm"
    max_joint_step_rad: float = 0.05
    joint_limit_margin_rad: float = 0.01
    max_start_offset_rad: float = 0.8
    workspace_min_m: list[float] = field(default_factory=lambda: [-0.9, -0.9, -0.2])
    workspace_max_m: list[float] = field(default_factory=lambda: [0.9, 0.9, 1.3])
    table_height_m: float = 0.0
    table_clearance_m: float = 0.01
    max_observation_age_s: float = 0.5
    relative_dynamics_factor: float = 0.1
    collision_torque_thresholds_nm: list[float] = field(default_factory=lambda: [20.0] * 7)
    collision_force_thresholds_n: list[float] = field(default_factory=lambda: [30.0] * 6)
    on_motion_error: str = "stop"
    gripper_speed: float = 0.05
    gripper_force_n: float = 20.0
    gripper_epsilon_inner_m: float = 0.005
    gripper_epsilon_outer_m: float = GRIPPER_MAX_WIDTH
    gripper_width_deadband: float = 0.002
    gripper_command_timeout_s: float = 10.0
    command_log_path: Path | None = None

    def __post_init__(self):
        if self.cameras is None:
            self.cameras = {"front": MujocoRGBDCameraConfig()} if self.backend == "mujoco" else {}
        super().__post_init__()
        _require(self.backend in BACKENDS, "backend", f"one of {BACKENDS}", self.backend)
        self._check_cameras()
        self._check_depth_format()
        self._check_backend_and_model()
        _require(0 < self.max_joint_step_rad <= 0.5, "max_joint_step_rad", "in (0, 0.5] rad",
                 self.max_joint_step_rad)
        _require(self.max_start_offset_rad > 0, "max_start_offset_rad", "> 0 rad", self.max_start_offset_rad)
        _require(0 < self.relative_dynamics_factor <= 1, "relative_dynamics_factor", "in (0, 1]",
                 self.relative_dynamics_factor)
        _require(self.max_observation_age_s > 0, "max_observation_age_s", "> 0 s", self.max_observation_age_s)
        for key in ("workspace_min_m", "workspace_max_m"):
            _require(len(getattr(self, key)) == 3, key, "3 values (x, y, z in m)", getattr(self, key))
        _require(all(low < high for low, high in zip(self.workspace_min_m, self.workspace_max_m, strict=True)),
                 "workspace_min_m / workspace_max_m", "min < max on every axis",
                 f"{self.workspace_min_m} / {self.workspace_max_m}")
        _require(self.table_clearance_m >= 0, "table_clearance_m", ">= 0 m", self.table_clearance_m)
        _check_thresholds("collision_torque_thresholds_nm", self.collision_torque_thresholds_nm, 7)
        _check_thresholds("collision_force_thresholds_n", self.collision_force_thresholds_n, 6)
        _require(self.on_motion_error in MOTION_ERROR_ACTIONS, "on_motion_error", f"one of {MOTION_ERROR_ACTIONS}",
                 self.on_motion_error)
        self._check_gripper()

    def _check_backend_and_model(self) -> None:
        if self.backend == "franky":
            _require(bool(self.robot_ip), "robot_ip", "the FCI address of the control box (backend franky)",
                     self.robot_ip)
            _require(self.model in (*ROBOT_MODELS, None), "model",
                     f"one of {ROBOT_MODELS} with backend franky (the joint limits differ)", self.model)
        else:
            self.model = self.model or "panda"
            _require(self.model == "panda", "model", "'panda' (the mujoco backend simulates a Panda)", self.model)

    def _check_cameras(self) -> None:
        simulated = {name for name, cam in self.cameras.items() if isinstance(cam, MujocoRGBDCameraConfig)}
        if self.backend == "mujoco" and simulated != set(self.cameras):
            raise ValueError(
                f"The mujoco backend renders its cameras itself; cameras {sorted(set(self.cameras) - simulated)} "
                "must be of type mujoco_rgbd."
            )
        if self.backend == "franky" and simulated:
            raise ValueError(
                f"Cameras {sorted(simulated)} are simulated (mujoco_rgbd) but the backend is franky; pass e.g. "
                "--robot.cameras='{front: {type: realsense_rgbd, serial_number_or_name: \"...\", "
                "extrinsics_path: hand_eye.json}}'."
            )

    def _check_depth_format(self) -> None:
        _require(self.depth_format in DEPTH_FORMATS, "depth_format", f"one of {DEPTH_FORMATS}", self.depth_format)
        if self.depth_format == "packed" and not is_lerobot_07():
            raise ValueError(
                "--robot.depth_format=packed is for LeRobot 0.7's remote inference; LeRobot 0.6's async inference "
                "(vgdp-policy-server) carries the uint16 depth map as it is: leave --robot.depth_format at mm."
            )

    def _check_gripper(self) -> None:
        _require(0 < self.gripper_speed <= 0.1, "gripper_speed", "in (0, 0.1] m/s (the hand's limit)",
                 self.gripper_speed)
        _require(0 < self.gripper_force_n <= 140, "gripper_force_n", "in (0, 140] N (continuous 70 N)",
                 self.gripper_force_n)
        for key in ("gripper_epsilon_inner_m", "gripper_epsilon_outer_m", "gripper_width_deadband"):
            _require(getattr(self, key) >= 0, key, ">= 0 m", getattr(self, key))
        _require(self.gripper_command_timeout_s > 0, "gripper_command_timeout_s", "> 0 s",
                 self.gripper_command_timeout_s)


def _require(condition: bool, key: str, expected: str, received) -> None:
    if not condition:
        raise ValueError(f"--robot.{key} must be {expected}; got {received!r}.")


def _check_thresholds(key: str, values: list[float], count: int) -> None:
    _require(len(values) == count and all(value > 0 for value in values), key, f"{count} positive values",
             values)
