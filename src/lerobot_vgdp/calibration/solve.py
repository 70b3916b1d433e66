"""The two camera → base solvers and their residuals.

- eye-to-hand (board held by the hand, camera fixed): ``cv2.calibrateHandEye`` solves AX = XB for the camera in the
  base frame when it is given base → flange poses in place of flange → base (the inverted-robot-pose formulation
  of the eye-to-hand case); the board → flange mount comes out as the average of the per-view estimates. A joint
  Levenberg-Marquardt pass on the corners' reprojection error then refines both, because the per-view PnP poses
  the closed form starts from are least accurate along the optical axis, which reprojection weighs correctly.
- board on table: ``solvePnP`` on the board at a known base-frame pose gives the camera directly.

Residuals are in the units a user can judge: for eye-to-hand, how far the board's centre (mm) and orientation
(degrees) seen through the camera lands from where the arm's kinematics put it, RMS over views; for a single
board on the table, the RMS corner reprojection error turned into mm at the board's distance and into degrees
of viewing angle.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from lerobot_vgdp.calibration.board import BoardSpec, BoardView
from lerobot_vgdp.calibration.transforms import invert, make_transform, mean_transform, rotation_angle_deg

HAND_EYE_METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
# calibrateHandEye's minimum (two independent rotation axes need three poses); the CLI asks for more by default,
# because few views leave those axes nearly parallel, which the residual check then catches.
MIN_EYE_TO_HAND_VIEWS = 3
REFINE_ITERATIONS = 15
NO_DISTORTION = np.zeros(5)


class CalibrationError(RuntimeError):
    """The calibration could not be computed, or is not good enough to write."""


@dataclass(frozen=True)
class Calibration:
    """A camera → base calibration and how well it explains the data.

    Args:
        camera_to_base: 4x4 transform from the OpenCV camera frame to the robot base frame (m).
        mode: ``eye_to_hand`` or ``board_on_table``.
        num_views: Images the board was found in (and used).
        residual_mm: RMS position residual (mm; see the module docstring).
        residual_deg: RMS orientation residual (degrees).
        reprojection_px: RMS corner reprojection error over all views (pixels).
        board_to_flange: eye-to-hand only: the board's mount on the flange (4x4), else None.
    """

    camera_to_base: np.ndarray
    mode: str
    num_views: int
    residual_mm: float
    residual_deg: float
    reprojection_px: float
    board_to_flange: np.ndarray | None = None

    def check(self, max_residual_mm: float, max_residual_deg: float) -> None:
        """Raises :class:`CalibrationError` naming the numbers where a residual exceeds its limit.

        Args:
            max_residual_mm: Largest acceptable ``residual_mm``.
            max_residual_deg: Largest acceptable ``residual_deg``.
        """
        numbers = [*self.camera_to_base.ravel(), self.residual_mm, self.residual_deg, self.reprojection_px]
        if not all(np.isfinite(numbers)):
            raise CalibrationError(
                f"{self.mode} calibration gave non-finite numbers (camera→base {self.camera_to_base.tolist()}, "
                f"residual {self.residual_mm} mm / {self.residual_deg} deg); nothing was written. Check the inputs "
                "(--board_pose, the robot's joint readings)."
            )
        if self.residual_mm <= max_residual_mm and self.residual_deg <= max_residual_deg:
            return
        raise CalibrationError(
            f"{self.mode} calibration residual {self.residual_mm:.2f} mm / {self.residual_deg:.3f} deg over "
            f"{self.num_views} views exceeds the limit {max_residual_mm} mm / {max_residual_deg} deg (reprojection "
            f"{self.reprojection_px:.2f} px); nothing was written. Check the measured square size "
            "(--board.square_m), that the board is flat and rigidly held, and that the camera did not move; or "
            "raise --max_residual_mm / --max_residual_deg."
        )


def _views_as_arrays(views: list[BoardView]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    return [view.object_points for view in views], [view.image_points for view in views]


def _reprojection(camera_to_base: np.ndarray, board_to_flange: np.ndarray, flange_to_base: list[np.ndarray],
                  views: list[BoardView], camera_matrix: np.ndarray) -> np.ndarray:
    """Stacked pixel residuals of every corner in every view under the pair (camera → base, board → flange)."""
    base_to_camera = invert(camera_to_base)
    residuals = []
    for flange, view in zip(flange_to_base, views, strict=True):
        board_to_camera = base_to_camera @ flange @ board_to_flange
        rvec = cv2.Rodrigues(board_to_camera[:3, :3])[0]
        projected, _ = cv2.projectPoints(view.object_points, rvec, board_to_camera[:3, 3], camera_matrix,
                                         NO_DISTORTION)
        residuals.append((projected.reshape(-1, 2) - view.image_points).ravel())
    return np.concatenate(residuals)


def _perturb(transform: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """``transform`` moved by a 6-vector (rotation vector, translation) in its own frame."""
    return transform @ make_transform(cv2.Rodrigues(delta[:3])[0], delta[3:])


def _refine(camera_to_base: np.ndarray, board_to_flange: np.ndarray, flange_to_base: list[np.ndarray],
            views: list[BoardView], camera_matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg-Marquardt on the reprojection error over both transforms (12 parameters, numeric Jacobian)."""
    pair, damping, step = [camera_to_base, board_to_flange], 1e-3, 1e-6

    def residual(candidate):
        return _reprojection(*candidate, flange_to_base, views, camera_matrix)

    current = residual(pair)
    for _ in range(REFINE_ITERATIONS):
        jacobian = np.empty((current.size, 12))
        for column in range(12):
            delta = np.zeros(12)
            delta[column] = step
            moved = [_perturb(pair[0], delta[:6]), _perturb(pair[1], delta[6:])]
            jacobian[:, column] = (residual(moved) - current) / step
        normal = jacobian.T @ jacobian
        update = np.linalg.solve(normal + damping * np.diag(np.diag(normal)), -jacobian.T @ current)
        candidate = [_perturb(pair[0], update[:6]), _perturb(pair[1], update[6:])]
        moved_residual = residual(candidate)
        if moved_residual @ moved_residual < current @ current:
            pair, current, damping = candidate, moved_residual, damping / 3
        else:
            damping *= 10
    return pair[0], pair[1]


def solve_eye_to_hand(spec: BoardSpec, flange_to_base: list[np.ndarray], views: list[BoardView],
                      camera_matrix: np.ndarray, method: str = "park") -> Calibration:
    """Camera → base of a fixed camera from views of a board held by the hand.

    Args:
        spec: The board (its centre is where the position residual is measured).
        flange_to_base: Per view, the flange pose in the base frame (forward kinematics of the measured joints).
        views: Per view, the board detected in the camera image.
        camera_matrix: 3x3 intrinsics the views were detected with.
        method: ``cv2.calibrateHandEye`` method, one of :data:`HAND_EYE_METHODS`.
    """
    if len(views) < MIN_EYE_TO_HAND_VIEWS:
        raise CalibrationError(
            f"eye_to_hand needs the board in at least {MIN_EYE_TO_HAND_VIEWS} poses, it was found in {len(views)}."
        )
    base_to_flange = [invert(pose) for pose in flange_to_base]
    rotation, translation = cv2.calibrateHandEye(
        [pose[:3, :3] for pose in base_to_flange], [pose[:3, 3] for pose in base_to_flange],
        [view.board_to_camera[:3, :3] for view in views], [view.board_to_camera[:3, 3] for view in views],
        method=HAND_EYE_METHODS[method],
    )
    camera_to_base = make_transform(rotation, translation)
    mounts = [invert(flange) @ camera_to_base @ view.board_to_camera
              for flange, view in zip(flange_to_base, views, strict=True)]
    camera_to_base, board_to_flange = _refine(camera_to_base, mean_transform(mounts), flange_to_base, views,
                                              camera_matrix)
    centre = np.array([*(np.array(spec.size_m) / 2), 0.0, 1.0])
    distances, angles = [], []
    for flange, view in zip(flange_to_base, views, strict=True):
        by_camera, by_arm = camera_to_base @ view.board_to_camera, flange @ board_to_flange
        distances.append(np.linalg.norm((by_camera @ centre - by_arm @ centre)[:3]) * 1000)
        angles.append(rotation_angle_deg(by_camera[:3, :3].T @ by_arm[:3, :3]))
    pixels = _reprojection(camera_to_base, board_to_flange, flange_to_base, views, camera_matrix).reshape(-1, 2)
    return Calibration(
        camera_to_base=camera_to_base, mode="eye_to_hand", num_views=len(views),
        residual_mm=float(np.sqrt(np.mean(np.square(distances)))),
        residual_deg=float(np.sqrt(np.mean(np.square(angles)))),
        reprojection_px=float(np.sqrt(np.mean(np.sum(pixels**2, axis=1)))), board_to_flange=board_to_flange,
    )


def solve_board_on_table(board_to_base: np.ndarray, views: list[BoardView],
                         camera_matrix: np.ndarray) -> Calibration:
    """Camera → base from a board at a known pose, over one or more images from the fixed camera.

    Args:
        board_to_base: 4x4 pose of the board frame in the base frame (``--board_pose``).
        views: The board detected in each image (all corners of all images go into one PnP).
        camera_matrix: 3x3 intrinsics the views were detected with.
    """
    if not views:
        raise CalibrationError("board_on_table: the board was not found in any image.")
    object_points, image_points = (np.concatenate(arrays) for arrays in _views_as_arrays(views))
    found, rvec, tvec = cv2.solvePnP(object_points, image_points, camera_matrix, NO_DISTORTION,
                                     flags=cv2.SOLVEPNP_IPPE)
    if not found:
        raise CalibrationError(f"board_on_table: solvePnP failed on {len(object_points)} corners.")
    rvec, tvec = cv2.solvePnPRefineLM(object_points, image_points, camera_matrix, NO_DISTORTION, rvec, tvec)
    board_to_camera = make_transform(cv2.Rodrigues(rvec)[0], tvec)
    projected, _ = cv2.projectPoints(object_points, rvec, tvec, camera_matrix, NO_DISTORTION)
    rms_px = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - image_points) ** 2, axis=1))))
    depth_m = float(np.mean((object_points @ board_to_camera[:3, :3].T + board_to_camera[:3, 3])[:, 2]))
    focal_px = float(np.sqrt(camera_matrix[0, 0] * camera_matrix[1, 1]))
    return Calibration(
        camera_to_base=board_to_base @ invert(board_to_camera), mode="board_on_table", num_views=len(views),
        residual_mm=rms_px * depth_m / focal_px * 1000, residual_deg=float(np.degrees(np.arctan(rms_px / focal_px))),
        reprojection_px=rms_px,
    )
