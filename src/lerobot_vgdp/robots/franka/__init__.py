"""Franka arm + hand + RGB-D cameras as a LeRobot robot (``--robot.type=franka``).

Only the config (and the light error classes) are imported here, because ``import lerobot_policy_vgdp`` runs
in every LeRobot CLI and registers ``FrankaConfig`` through this package. The robot class lives in
:mod:`.franka` (it pulls in MuJoCo for the simulated backend); LeRobot finds it there when it makes the robot
(``make_device_from_device_class`` maps ``config_franka.FrankaConfig`` to ``franka.Franka``).
"""

from .config_franka import FrankaConfig
from .franky_backend import FrankaMotionError
from .franky_gripper import GripperError
from .safety import StaleObservationError, UnsafeActionError

__all__ = ["FrankaConfig", "FrankaMotionError", "GripperError", "StaleObservationError", "UnsafeActionError"]
