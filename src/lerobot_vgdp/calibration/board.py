"""The ChArUco calibration board: its geometry, a printable image, detection and its pose in a camera image.

Board frame (OpenCV's): origin at the outer corner of the top-left chessboard square of the printed image, x along
the image columns, y along the image rows, z into the board (away from someone looking at the printed side). A
board lying face up on a table therefore has its z axis pointing down into the table.

Pure numpy + OpenCV: the real-robot path and the simulated board (``lerobot_vgdp.sim.calibration_board``) share it.
"""

from dataclasses import dataclass

import cv2
import numpy as np

# A ChArUco corner is only trusted where its two neighbouring markers were found; PnP on fewer points than this
# is too poorly conditioned to be worth keeping (4 is OpenCV's minimum, a few more guard against a bad frame).
MIN_CORNERS = 6
# Printed resolution of --print_board images: 10 px per mm is 254 dpi, sharp on any office printer.
PRINT_PX_PER_M = 10_000


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board (chessboard with ArUco markers in its white squares).

    The default fits on A4 paper (175 x 245 mm of squares) and keeps markers large enough to decode at 1 m with a
    640x480 colour stream. Measure the printed square with a ruler: printers scale, and ``square_m`` sets the
    metric scale of the whole calibration.

    Args:
        squares_x: Squares along the board's x axis (image columns).
        squares_y: Squares along the board's y axis (image rows).
        square_m: Side of one chessboard square (m).
        marker_m: Side of one ArUco marker (m), smaller than ``square_m``.
        dictionary: OpenCV predefined ArUco dictionary name (``cv2.aruco.<name>``).
        margin_m: White border around the squares in the printed image (m); detection needs a quiet zone.
    """

    squares_x: int = 5
    squares_y: int = 7
    square_m: float = 0.035
    marker_m: float = 0.026
    dictionary: str = "DICT_4X4_50"
    margin_m: float = 0.01

    def __post_init__(self):
        if self.squares_x < 3 or self.squares_y < 3:
            raise ValueError(f"A ChArUco board needs at least 3x3 squares, got {self.squares_x}x{self.squares_y}.")
        if not 0 < self.marker_m < self.square_m:
            raise ValueError(f"Need 0 < marker_m < square_m, got marker_m={self.marker_m}, square_m={self.square_m}.")
        if not hasattr(cv2.aruco, self.dictionary):
            raise ValueError(f"Unknown ArUco dictionary {self.dictionary!r} (expected e.g. 'DICT_4X4_50').")

    @property
    def size_m(self) -> tuple[float, float]:
        """(width, height) of the squared area (m), without the margin."""
        return self.squares_x * self.square_m, self.squares_y * self.square_m

    @property
    def num_corners(self) -> int:
        return (self.squares_x - 1) * (self.squares_y - 1)

    def cv_board(self) -> cv2.aruco.CharucoBoard:
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_m, self.marker_m, dictionary)

    def image(self, px_per_m: float = PRINT_PX_PER_M) -> np.ndarray:
        """Greyscale (H, W) uint8 image of the board with its white margin, ``px_per_m`` pixels per metre."""
        width_m, height_m = self.size_m
        margin = round(self.margin_m * px_per_m)
        size = (round(width_m * px_per_m) + 2 * margin, round(height_m * px_per_m) + 2 * margin)
        return self.cv_board().generateImage(size, marginSize=margin, borderBits=1)


def write_board_image(spec: BoardSpec, path: str, px_per_m: float = PRINT_PX_PER_M) -> None:
    """Writes the printable board (PNG, or PDF at true size where the suffix is ``.pdf``) to ``path``.

    Args:
        spec: The board.
        path: Output file; ``.pdf`` is written with Pillow at the resolution that prints the squares at
            ``spec.square_m``, any other suffix by OpenCV (print it at ``px_per_m`` pixels per metre).
        px_per_m: Image resolution.
    """
    image = spec.image(px_per_m)
    if str(path).lower().endswith(".pdf"):
        from PIL import Image  # a LeRobot dependency; only needed for the PDF

        Image.fromarray(image).save(path, resolution=px_per_m * 0.0254)  # dots per inch
        return
    if not cv2.imwrite(str(path), image):
        raise OSError(f"Could not write the board image to {path} (unknown image suffix or unwritable folder).")


@dataclass(frozen=True)
class BoardView:
    """The board seen in one image: its pose and how well the model reprojects.

    Args:
        board_to_camera: 4x4 transform from the board frame to the OpenCV camera frame (m).
        num_corners: ChArUco corners used.
        reprojection_px: RMS reprojection error of those corners (pixels).
        object_points: (N, 3) corner positions in the board frame (m).
        image_points: (N, 2) detected corner pixels.
    """

    board_to_camera: np.ndarray
    num_corners: int
    reprojection_px: float
    object_points: np.ndarray
    image_points: np.ndarray


def detect_board(spec: BoardSpec, color: np.ndarray, camera_matrix: np.ndarray) -> BoardView | None:
    """Finds the board in an RGB image and solves its pose; None where fewer than :data:`MIN_CORNERS` are seen.

    Args:
        spec: The board to look for.
        color: (H, W, 3) uint8 RGB image (undistorted: the RealSense colour stream has ~zero distortion).
        camera_matrix: 3x3 intrinsics K of that image.
    """
    board = spec.cv_board()
    grey = cv2.cvtColor(np.ascontiguousarray(color), cv2.COLOR_RGB2GRAY)
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(grey)
    if ids is None or len(ids) < MIN_CORNERS:
        return None
    object_points, image_points = board.matchImagePoints(corners, ids)
    object_points, image_points = object_points.reshape(-1, 3), image_points.reshape(-1, 2)
    # Corners all on one line leave the pose's rotation about that line free.
    if board.checkCharucoCornersCollinear(ids):
        return None
    no_distortion = np.zeros(5)
    found, rvec, tvec = cv2.solvePnP(object_points, image_points, camera_matrix, no_distortion,
                                     flags=cv2.SOLVEPNP_IPPE)
    if not found:
        return None
    # IPPE is closed form for planar targets; a Levenberg-Marquardt pass on all corners sharpens it.
    rvec, tvec = cv2.solvePnPRefineLM(object_points, image_points, camera_matrix, no_distortion, rvec, tvec)
    projected, _ = cv2.projectPoints(object_points, rvec, tvec, camera_matrix, no_distortion)
    rms = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - image_points) ** 2, axis=1))))
    transform = np.eye(4)
    transform[:3, :3] = cv2.Rodrigues(rvec)[0]
    transform[:3, 3] = tvec.ravel()
    return BoardView(transform, len(object_points), rms, object_points, image_points)
