"""Camera → robot-base calibration with a ChArUco board (``vgdp-calibrate-camera``).

The board, the solvers and the transforms are pure numpy + OpenCV; ``procedure`` drives a LeRobot robot through
the board poses. None imports ``lerobot_vgdp.policy``, ``lerobot_vgdp.envs`` or ``lerobot_vgdp.sim``, so the
real-robot path needs no simulator; the simulated board (``lerobot_vgdp.sim.calibration_board``) imports this.
"""

from lerobot_vgdp.calibration.board import BoardSpec, BoardView, detect_board, write_board_image
from lerobot_vgdp.calibration.solve import Calibration, CalibrationError, solve_board_on_table, solve_eye_to_hand
from lerobot_vgdp.calibration.transforms import franka_flange_pose, pose_from_xyz_rpy, transform_error

__all__ = [
    "BoardSpec",
    "BoardView",
    "Calibration",
    "CalibrationError",
    "detect_board",
    "franka_flange_pose",
    "pose_from_xyz_rpy",
    "solve_board_on_table",
    "solve_eye_to_hand",
    "transform_error",
    "write_board_image",
]
