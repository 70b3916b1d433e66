"""The Franka arm + hand + RGB-D cameras as a LeRobot ``Robot`` (``--robot.type=franka``).

One class, two backends behind the same safety layer: ``mujoco`` (simulated, for tests and dry runs) and
``franky`` (the real arm). Observation: ``joint_1.pos`` … ``joint_7.pos`` (rad), ``gripper.pos`` (opening
width, m) and per camera ``<cam>`` (H,W,3) RGB + ``<cam>_depth`` (H,W,1) uint16 mm (or ``<cam>_depth_packed``,
(H,W,3) uint8, with ``depth_format=packed``, for LeRobot 0.7's remote inference). Action: the same 8 names
as absolute targets, which is what GELLO produces and what a policy trained on these datasets outputs.

Safety, in ``send_action``: non-finite or missing values are refused; an observation older than
``max_observation_age_s`` (state or any camera) is refused; the first action after connecting is refused when
it is further than ``max_start_offset_rad`` from the arm; joint targets are clamped into the model's joint
limits and to ``max_joint_step_rad`` around the measured pose, so moves ramp from wherever the arm is; a step
that would take the hand out of the workspace box or an arm point below the table plane is cut back to the
boundary. Every refusal, and every failed ``get_observation`` (a dropped camera frame), holds the arm where it
is before raising the original error. ``disconnect`` (which LeRobot's scripts call in their ``finally``, also
after Ctrl-C, before the teleoperator's disconnect and the dataset push) holds the arm and closes the cameras,
and logs what fails there instead of raising it, so LeRobot's cleanup always runs to its end. ``hold`` (LeRobot
0.7's command hold, called by its rollout while no action is due) brakes the arm where it is.
"""

import logging
import time

import numpy as np
from lerobot.robots.robot import Robot
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_vgdp.cameras.realsense_rgbd import RealSenseRGBDCamera
from lerobot_vgdp.franka_conventions import JOINT_LIMITS, JOINT_LIMITS_BY_MODEL, MOTOR_NAMES, SHARED_JOINT_LIMITS
from lerobot_vgdp.geometry.packed_depth import PACKED_DEPTH_SUFFIX, lerobot_carries_depth_natively, pack_depth

from .command_log import CommandLog
from .config_franka import FrankaConfig
from .dataset_camera_params import write_camera_params_into_open_datasets
from .franky_backend import FrankyBackend
from .safety import (
    StaleObservationError,
    Workspace,
    action_to_vector,
    check_start_offset,
    keep_in_workspace,
    limit_targets,
)

logger = logging.getLogger(__name__)


def _make_backend(config: FrankaConfig):
    if config.backend == "mujoco":
        # Imported here so the real-robot path never needs an OpenGL context.
        from .mujoco_backend import MujocoFrankaBackend

        return MujocoFrankaBackend(config.cameras)
    backend = FrankyBackend(config)
    backend.cameras = {name: RealSenseRGBDCamera(name, cam) for name, cam in config.cameras.items()}
    return backend


def _joint_limits(config: FrankaConfig) -> np.ndarray:
    """The simulated Panda's ranges, a real arm's datasheet limits, or those both models share."""
    if config.backend == "mujoco":
        return JOINT_LIMITS
    if config.model is None:
        logger.warning("Franka: no --robot.model given; the targets keep to the joint limits both the Panda and "
                       "the FR3 share. Pass --robot.model=panda or --robot.model=fr3 for the arm's own.")
        return SHARED_JOINT_LIMITS
    return JOINT_LIMITS_BY_MODEL[config.model]


class Franka(Robot):
    """Franka arm with the Franka hand and RGB-D cameras; see the module docstring."""

    config_class = FrankaConfig
    name = "franka"
    # LeRobot 0.7's rollout holds the arm through hold() while no action is due (waiting for the policy, a fault,
    # the end of a segment); LeRobot 0.6 has neither attribute nor call.
    supports_command_hold = True

    def __init__(self, config: FrankaConfig):
        super().__init__(config)
        self.config = config
        self.backend = _make_backend(config)
        self.cameras = self.backend.cameras
        self._connected = False
        self._state: np.ndarray | None = None
        self._observed_at: float | None = None
        self._command_log: CommandLog | None = None
        self.joint_limits = _joint_limits(config)
        self.workspace = Workspace(np.asarray(config.workspace_min_m), np.asarray(config.workspace_max_m),
                                   config.table_height_m + config.table_clearance_m)
        self._started = False  # whether an action was sent since connect (the start-offset check is due)
        self._workspace_cut = ""
        self._packs_depth = config.depth_format == "packed"
        if self._packs_depth and lerobot_carries_depth_natively():
            logger.warning("Franka: this LeRobot's remote inference carries uint16 depth as it is; "
                           "--robot.depth_format=packed is no longer needed (docs/real_robot.md, section 11).")

    @property
    def observation_features(self) -> dict[str, type | tuple]:
        features: dict[str, type | tuple] = dict.fromkeys(MOTOR_NAMES, float)
        for name, camera in self.cameras.items():
            features[name] = (camera.height, camera.width, 3)
            if self._packs_depth:
                features[f"{name}_depth{PACKED_DEPTH_SUFFIX}"] = (camera.height, camera.width, 3)
            else:
                features[f"{name}_depth"] = (camera.height, camera.width, 1)
        return features

    @property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(MOTOR_NAMES, float)

    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def is_calibrated(self) -> bool:
        return True  # Franka's joint encoders are absolute and factory-calibrated.

    def calibrate(self) -> None:
        return None

    def configure(self) -> None:
        return None

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        self.backend.connect()
        try:
            for camera in self.cameras.values():
                camera.connect()
        except BaseException:
            self._close()
            raise
        if self.config.command_log_path is not None:
            self._command_log = CommandLog(self.config.command_log_path)
        self._connected = True
        self._started = False
        write_camera_params_into_open_datasets(self.name, self.cameras)
        logger.info(f"{self} connected ({self.config.backend} backend, cameras {sorted(self.cameras)}).")

    @check_if_not_connected
    def get_observation(self) -> dict:
        try:
            return self._read_observation()
        except BaseException:
            # A camera dropped its frame or the arm stopped answering: the caller will not send a new target,
            # so the arm must not keep driving towards the last one.
            self._hold_quietly()
            raise

    def _read_observation(self) -> dict:
        oldest = time.monotonic()  # before the state read: its age counts while the cameras block
        state = self.backend.read_state()
        observation: dict = dict(zip(MOTOR_NAMES, state.tolist(), strict=True))
        for name, camera in self.cameras.items():
            frame = camera.read()
            observation[name] = frame.color
            if self._packs_depth:
                observation[f"{name}_depth{PACKED_DEPTH_SUFFIX}"] = pack_depth(frame.depth_mm, f"{name}_depth")
            else:
                observation[f"{name}_depth"] = frame.depth_mm
            oldest = min(oldest, frame.timestamp)
        self._state, self._observed_at = state, oldest
        return observation

    @check_if_not_connected
    def send_action(self, action: dict) -> dict:
        try:
            requested = action_to_vector(action)
            self._check_observation_is_fresh()
            if not self._started:
                check_start_offset(requested, self._state, self.config.max_start_offset_rad)
            targets = limit_targets(requested, self._state, self.config.max_joint_step_rad,
                                    self.config.joint_limit_margin_rad, self.joint_limits)
            targets, cut = keep_in_workspace(targets, self._state, self.workspace)
            self._report_workspace_cut(cut)
            self.backend.command(targets)
            self._started = True
        except BaseException:
            # Whatever went wrong (bad action, stale picture, motion error, Ctrl-C mid-command): stop where we are.
            self._hold_quietly()
            raise
        if self._command_log is not None:
            self._command_log.write(self._state, requested, targets)
        return dict(zip(MOTOR_NAMES, targets.tolist(), strict=True))

    @check_if_not_connected
    def hold(self) -> None:
        """Brakes the arm to a stop where it is (LeRobot 0.7's command hold); the next action moves it again."""
        self.backend.hold()

    def _report_workspace_cut(self, cut: str) -> None:
        # Once per excursion, not 30 times a second.
        if cut and not self._workspace_cut:
            logger.warning(f"Franka: the target leaves the workspace ({cut}); the arm stops at the boundary.")
        self._workspace_cut = cut

    def _hold_quietly(self) -> None:
        """Holds the arm; a failure to do so is logged, so the error that made us hold is the one raised."""
        try:
            self.backend.hold()
        except Exception as error:
            logger.error(f"Franka: holding the arm failed: {error}")

    def _check_observation_is_fresh(self) -> None:
        if self._observed_at is None:
            raise StaleObservationError(
                "Franka: send_action() before any get_observation(); refusing to move without a current pose."
            )
        age = time.monotonic() - self._observed_at
        if age > self.config.max_observation_age_s:
            raise StaleObservationError(
                f"Franka: the latest observation is {age:.3f} s old (limit max_observation_age_s="
                f"{self.config.max_observation_age_s} s); refusing to move. The control loop stalled, a camera "
                "is lagging, or the policy took that long to compute the action (a cold first call, a slow CPU): "
                "raise --robot.max_observation_age_s only as far as the arm may act on a picture that old."
            )

    @check_if_not_connected
    def disconnect(self) -> None:
        _log_failure("writing the camera parameters into the dataset",
                     lambda: write_camera_params_into_open_datasets(self.name, self.cameras))
        self._close()
        logger.info(f"{self} disconnected.")

    def _close(self) -> None:
        # Every part is closed even when another fails; nothing here raises past LeRobot's cleanup.
        _log_failure("stopping the arm", self.backend.disconnect)
        for name, camera in self.cameras.items():
            if camera.is_connected:
                _log_failure(f"closing camera '{name}'", camera.disconnect)
        if self._command_log is not None:
            _log_failure("closing the command log", self._command_log.close)
            self._command_log = None
        self._connected = False


def _log_failure(what: str, action) -> None:
    try:
        action()
    except Exception as error:
        logger.error(f"Franka: {what} failed on disconnect: {error!r}")
