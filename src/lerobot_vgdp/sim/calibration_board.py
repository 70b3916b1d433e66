"""A printed ChArUco board in a MuJoCo scene: the board image as a texture on a thin box, at a known pose.

Used by the Franka MuJoCo backend's ``--robot.calibration_board`` option (``gripper``: a plate held beyond the
fingertips; ``table``: lying on the table) so ``vgdp-calibrate-camera`` can be checked where the answer is known.
The board frame is OpenCV's (see :mod:`lerobot_vgdp.calibration.board`); MuJoCo draws a 2D texture on the +z face
of a box with the image's top row at the face's +y edge, so that face is the printed side and the board frame is
the box frame turned half a turn about x, moved to the squares' top-left corner on that face.
"""

import mujoco
import numpy as np

from lerobot_vgdp.calibration.board import BoardSpec
from lerobot_vgdp.calibration.transforms import invert, make_transform
from lerobot_vgdp.sim.scene import RENDER_GEOM_GROUP

BOARD_NAME = "calibration_board"
# Half thickness of the board's box (m), a board glued to cardboard. The printed face is the board frame's z = 0
# plane and the box lies behind it, so a board on the table at z = 2 * BOARD_HALF_THICKNESS rests on it.
BOARD_HALF_THICKNESS = 0.002
# Texture resolution: 0.5 mm per texel keeps corners sharp at the camera resolutions the tests render.
TEXTURE_PX_PER_M = 2000
# The plate held in the gripper: its top edge this far (m) beyond the flange along the hand's approach (z) axis,
# just past the fingertips (flange → fingertip is 0.1034 + 0.107 m in the link7 frame, 0.21 m from link7's origin).
GRIPPER_BOARD_OFFSET_M = 0.23
HAND_BODY = "panda0_link7"


def board_to_box(spec: BoardSpec) -> np.ndarray:
    """4x4 transform from the board frame to the frame of the box that carries its texture."""
    width = spec.size_m[0] + 2 * spec.margin_m
    height = spec.size_m[1] + 2 * spec.margin_m
    corner = [-width / 2 + spec.margin_m, height / 2 - spec.margin_m, BOARD_HALF_THICKNESS]
    return make_transform(np.diag([1.0, -1.0, -1.0]), corner)


def gripper_board_pose(spec: BoardSpec) -> np.ndarray:
    """Board frame → ``panda0_link7`` frame of the plate held in the gripper.

    The plate lies in the hand's x-z plane (what fingers closing along the hand's y axis hold), centred on the
    approach axis, its printed side facing the hand's +y; board x = hand x, board y = hand z (image top row at
    the fingers). Hand axes: link7 turned by -45 degrees about z, as Franka's hand is mounted.
    """
    hand = make_transform(_rotation_z(-np.pi / 4), [0.0, 0.0, 0.0])
    board_in_hand = make_transform(np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),
                                   [-spec.size_m[0] / 2, 0.0, GRIPPER_BOARD_OFFSET_M])
    return hand @ board_in_hand


def _rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def add_calibration_board(spec: mujoco.MjSpec, board: BoardSpec, parent: str | None,
                          board_to_parent: np.ndarray) -> None:
    """Adds the board's texture, material and box geom to ``spec``.

    Args:
        spec: Scene to extend (not yet compiled).
        board: The board to draw (the CLI's default unless the test asks for another).
        parent: Body to attach the board to (None: the world body, i.e. the base frame).
        board_to_parent: 4x4 pose of the board frame in the parent body's frame.
    """
    image = board.image(TEXTURE_PX_PER_M)
    texture = spec.add_texture(name=BOARD_NAME, type=mujoco.mjtTexture.mjTEXTURE_2D, width=image.shape[1],
                               height=image.shape[0], nchannel=3)
    texture.data = np.repeat(image[..., None], 3, axis=2).tobytes()
    material = spec.add_material(name=BOARD_NAME)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = BOARD_NAME
    box_pose = board_to_parent @ invert(board_to_box(board))
    quaternion = np.zeros(4)
    mujoco.mju_mat2Quat(quaternion, box_pose[:3, :3].ravel())
    body = spec.worldbody if parent is None else spec.body(parent)
    body.add_geom(
        name=BOARD_NAME, type=mujoco.mjtGeom.mjGEOM_BOX, pos=box_pose[:3, 3], quat=quaternion,
        size=[image.shape[1] / TEXTURE_PX_PER_M / 2, image.shape[0] / TEXTURE_PX_PER_M / 2, BOARD_HALF_THICKNESS],
        material=BOARD_NAME, group=RENDER_GEOM_GROUP,
        # Drawn only: a collision shape would push the fingers or the table apart and carry mass.
        contype=0, conaffinity=0, mass=0.0, density=0.0,
    )
