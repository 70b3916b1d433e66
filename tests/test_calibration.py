"""``vgdp-calibrate-camera`` where the answer is known: the simulated Franka (MuJoCo backend) with the ChArUco board
as a texture on a thin box, held by the hand or lying on the table, seen by a ``mujoco_rgbd`` camera placed with
``look_at``. Everything runs through the CLI's ``main``; the renders, detection and solvers are the real ones.
"""

import json
import re

import mujoco
import numpy as np
import pytest

from lerobot_vgdp.calibration.board import BoardSpec, detect_board
from lerobot_vgdp.calibration.procedure import generated_poses
from lerobot_vgdp.calibration.transforms import franka_flange_pose, transform_error
from lerobot_vgdp.cameras.configs import MujocoRGBDCameraConfig
from lerobot_vgdp.cameras.rgbd_camera import load_extrinsics
from lerobot_vgdp.cli.calibrate_camera import main
from lerobot_vgdp.franka_conventions import HOME_QPOS, JOINT_LIMITS
from lerobot_vgdp.geometry.camera import look_at_extrinsics
from lerobot_vgdp.geometry.depth import to_metres
from lerobot_vgdp.geometry.pointcloud import depth_to_pointcloud

# Beside the arm, facing the printed side of the board the hand holds at the home pose.
HAND_CAMERA = {"position": [0.4, -0.9, 0.5], "look_at": [0.35, 0.0, 0.3]}
# In front of and above the table board (whose centre is at (0.39, -0.17, 0.004)).
TABLE_CAMERA = {"position": [0.9, -0.35, 0.75], "look_at": [0.39, -0.17, 0.0]}
TABLE_BOARD_POSE = [0.3, -0.05, 0.004, 180.0, 0.0, 0.0]
# Table top away from the board, the block and the arm, and the height band the table plane is sought in (m).
TABLE_PATCH = {
    "gripper": [[0.55, -0.5, -0.05], [0.9, -0.1, 0.05]],
    "table": [[0.2, -0.5, -0.05], [0.6, -0.33, 0.05]],
}


def camera_option(camera: dict, width: int, height: int) -> str:
    return (f"--robot.cameras={{front: {{type: mujoco_rgbd, position: {camera['position']}, "
            f"look_at: {camera['look_at']}, fovy: 45, width: {width}, height: {height}}}}}")


def run_cli(*options: str) -> None:
    assert main(["--robot.type=franka", "--robot.backend=mujoco", *options]) == 0


def table_heights(camera: dict, width: int, height: int, extrinsics: np.ndarray, place: str) -> np.ndarray:
    """z (base frame) of the table patch's points, from a fresh render turned into a cloud with ``extrinsics``."""
    from lerobot_vgdp.robots.franka.mujoco_backend import MujocoFrankaBackend

    config = MujocoRGBDCameraConfig(**camera, fovy=45.0, width=width, height=height)
    backend = MujocoFrankaBackend({"front": config}, place, TABLE_BOARD_POSE)
    backend.connect()
    camera_object = backend.cameras["front"]
    try:
        depth_m = to_metres(camera_object.read().depth_mm[..., 0], "mm", 0.05, 3.0)
        cloud = depth_to_pointcloud(depth_m, camera_object.intrinsics, extrinsics, 256,
                                    workspace_bounds=np.array(TABLE_PATCH[place]))
    finally:
        camera_object.disconnect()
    print(f"table plane ({place} scene): z mean {cloud[:, 2].mean() * 1000:.2f} mm, max |z| "
          f"{np.abs(cloud[:, 2]).max() * 1000:.2f} mm over {len(cloud)} points")
    return cloud[:, 2]


def mujoco_camera_pose(camera: dict, width: int, height: int) -> np.ndarray:
    """The camera → base transform as MuJoCo itself places the camera (its world pose after ``mj_forward``, the base
    at the world origin), in OpenCV axes: the ground truth, independent of the code that computed the placement."""
    from lerobot_vgdp.robots.franka.mujoco_backend import MujocoFrankaBackend

    config = MujocoRGBDCameraConfig(**camera, fovy=45.0, width=width, height=height)
    backend = MujocoFrankaBackend({"front": config})
    mujoco.mj_forward(backend.model, backend.data)
    index = backend.model.camera("front").id
    pose = np.eye(4)
    # MuJoCo's camera looks along its -z with +y up; OpenCV's along +z with +y down.
    pose[:3, :3] = backend.data.cam_xmat[index].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = backend.data.cam_xpos[index]
    return pose


def rotation_about(axis: list[float], degrees: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    angle = np.radians(degrees)
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


@pytest.mark.parametrize(("offset_m", "axis", "degrees"), [
    ([0.01, 0.0, 0.0], [0, 0, 1], 0.0), ([0.0, 0.003, -0.004], [1, 0, 0], 2.5), ([0.0, 0.0, 0.0], [1, 1, 0], 30.0),
    ([0.2, 0.0, 0.0], [0, 1, 0], 179.0),
])
def test_transform_error_reports_known_offsets_and_rotations(offset_m, axis, degrees):
    truth = np.eye(4)
    truth[:3, :3], truth[:3, 3] = rotation_about([0.3, -0.5, 1.0], 40.0), [0.4, -0.9, 0.5]
    estimate = truth.copy()
    estimate[:3, :3] = truth[:3, :3] @ rotation_about(axis, degrees)
    estimate[:3, 3] = truth[:3, 3] + offset_m
    error_mm, error_deg = transform_error(estimate, truth)
    assert error_mm == pytest.approx(1000 * np.linalg.norm(offset_m), abs=1e-9)
    assert error_deg == pytest.approx(degrees, abs=1e-6)
    assert transform_error(truth, estimate) == pytest.approx((error_mm, error_deg), abs=1e-6)


def test_eye_to_hand_recovers_the_camera_and_the_table_plane(tmp_path):
    output = tmp_path / "hand_eye.json"
    run_cli("--mode=eye_to_hand", camera_option(HAND_CAMERA, 640, 480), "--sim_board=gripper",
            "--robot.max_joint_step_rad=0.2", "--num_poses=10", f"--output={output}")
    written = json.loads(output.read_text())
    truth = mujoco_camera_pose(HAND_CAMERA, 640, 480)
    assert transform_error(look_at_extrinsics(HAND_CAMERA["position"], HAND_CAMERA["look_at"]), truth)[0] < 1e-6
    # What the realsense_rgbd camera would load from this file.
    recovered = load_extrinsics(None, output, "front")
    error_mm, error_deg = transform_error(recovered, truth)
    print(f"eye_to_hand: error {error_mm:.2f} mm / {error_deg:.3f} deg, residual {written['residual_mm']:.2f} mm")
    assert error_mm < 3.0 and error_deg < 0.1
    assert written["simulated_error"] == pytest.approx({"mm": error_mm, "deg": error_deg}, abs=1e-6)
    assert written["mode"] == "eye_to_hand" and written["num_views"] >= 8
    heights = table_heights(HAND_CAMERA, 640, 480, recovered, "gripper")
    # The table top is z = 0 (sim/scene.py); depth is stored in whole mm.
    assert np.abs(heights).max() < 0.003 and abs(heights.mean()) < 0.0015


def test_board_on_table_recovers_the_camera_and_the_table_plane(tmp_path):
    output = tmp_path / "hand_eye.json"
    # Without antialiasing (the simulator's renders are aliased) a single view needs the resolution: 640x480 leaves
    # 2-8 mm, 1280x960 (a RealSense's colour stream goes to 1280x720) well under 1 mm.
    run_cli("--mode=board_on_table", camera_option(TABLE_CAMERA, 1280, 960), "--sim_board=table",
            f"--board_pose={TABLE_BOARD_POSE}", "--frames=1", f"--output={output}")
    recovered = load_extrinsics(None, output, "front")
    truth = mujoco_camera_pose(TABLE_CAMERA, 1280, 960)
    error_mm, error_deg = transform_error(recovered, truth)
    print(f"board_on_table: error {error_mm:.2f} mm / {error_deg:.3f} deg")
    assert error_mm < 2.0 and error_deg < 0.1
    assert json.loads(output.read_text())["simulated_error"] == pytest.approx({"mm": error_mm, "deg": error_deg},
                                                                             abs=1e-6)
    heights = table_heights(TABLE_CAMERA, 1280, 960, recovered, "table")
    assert np.abs(heights).max() < 0.003 and abs(heights.mean()) < 0.0015


def test_too_few_poses_with_the_board_is_a_clear_error(tmp_path):
    output = tmp_path / "hand_eye.json"
    # No board in the scene: it is found in none of the poses.
    with pytest.raises(SystemExit) as raised:
        run_cli("--mode=eye_to_hand", camera_option(HAND_CAMERA, 320, 240), "--robot.max_joint_step_rad=0.2",
                "--num_poses=2", "--min_poses=3", f"--output={output}")
    assert "found in 0 of 2 poses, fewer than --min_poses=3" in str(raised.value.code)
    assert not output.exists()


@pytest.mark.parametrize("pose", ["[NaN, -0.05, 0.004, 180, 0, 0]", "[0.3, -0.05, inf, 180, 0, 0]",
                                  "[0.3, -0.05, 0.004, 180, 0]"])
def test_a_non_finite_or_short_board_pose_is_refused_and_nothing_is_written(tmp_path, pose):
    output = tmp_path / "hand_eye.json"
    output.write_text('{"kept": true}')  # an earlier calibration
    with pytest.raises(SystemExit) as raised:
        run_cli("--mode=board_on_table", camera_option(TABLE_CAMERA, 320, 240), "--sim_board=table",
                f"--board_pose={pose}", "--frames=1", f"--output={output}")
    assert "--board_pose: A pose is 6 finite numbers" in str(raised.value.code)
    assert json.loads(output.read_text()) == {"kept": True}


def test_a_residual_over_the_limit_writes_nothing(tmp_path):
    output = tmp_path / "hand_eye.json"
    with pytest.raises(SystemExit) as raised:
        run_cli("--mode=board_on_table", camera_option(TABLE_CAMERA, 640, 480), "--sim_board=table",
                f"--board_pose={TABLE_BOARD_POSE}", "--frames=1", "--max_residual_mm=0.01", f"--output={output}")
    message = str(raised.value.code)
    assert "exceeds the limit 0.01 mm" in message and "nothing was written" in message
    assert not output.exists()


def test_printed_board_is_detected_and_pdf_is_true_size(tmp_path):
    import cv2

    png, pdf = tmp_path / "board.png", tmp_path / "board.pdf"
    assert main([f"--print_board={png}"]) == 0 and main([f"--print_board={pdf}"]) == 0
    image = cv2.cvtColor(cv2.imread(str(png)), cv2.COLOR_BGR2RGB)
    camera_matrix = np.array([[1000.0, 0, image.shape[1] / 2], [0, 1000.0, image.shape[0] / 2], [0, 0, 1]])
    view = detect_board(BoardSpec(), image, camera_matrix)
    assert view is not None and view.num_corners == BoardSpec().num_corners
    # The page is the board with its margin at true size (PDF points are 1/72 inch).
    media_box = re.search(rb"/MediaBox \[ 0 0 ([\d.]+) ([\d.]+) \]", pdf.read_bytes())
    width_mm, height_mm = (float(value) / 72 * 25.4 for value in media_box.groups())
    spec = BoardSpec()
    assert width_mm == pytest.approx((spec.size_m[0] + 2 * spec.margin_m) * 1000, abs=0.1)
    assert height_mm == pytest.approx((spec.size_m[1] + 2 * spec.margin_m) * 1000, abs=0.1)


def test_generated_poses_stay_inside_the_joint_limits():
    start = JOINT_LIMITS[:, 1] - 0.05  # at the upper limits: every upward offset must be cut
    poses = generated_poses(start, 20, 0.3, seed=1)
    assert all((pose <= JOINT_LIMITS[:, 1] - 0.1 + 1e-12).all() for pose in poses)
    assert all(np.abs(pose - start).max() <= 0.3 + 0.1 for pose in poses)
    assert generated_poses(start, 3, 0.3, seed=1)[0].tolist() == poses[0].tolist()


def test_forward_kinematics_matches_the_simulated_arm():
    from lerobot_vgdp.sim.franka_model import FrankaIndices, franka_spec, set_joint_positions

    model = franka_spec().compile()
    data = mujoco.MjData(model)
    indices = FrankaIndices.from_model(model)
    for joints in (HOME_QPOS, HOME_QPOS + [0.3, -0.2, 0.4, 0.3, -0.5, 0.3, 0.6]):
        set_joint_positions(model, data, indices, np.append(joints, 0.04))
        mujoco.mj_kinematics(model, data)
        link7 = model.body("panda0_link7").id
        # The kitchen model's link7 frame is the flange moved 0.107 m back along z.
        flange = franka_flange_pose(joints)
        expected = flange[:3, 3] - 0.107 * flange[:3, 2]
        assert np.linalg.norm(data.xpos[link7] - expected) < 5e-4


def test_listed_poses_outside_the_joint_limits_are_refused(tmp_path):
    poses = tmp_path / "poses.json"
    poses.write_text(json.dumps([HOME_QPOS.tolist(), (HOME_QPOS + [0, 0, 0, 3.0, 0, 0, 0]).tolist()]))
    with pytest.raises(SystemExit) as raised:
        run_cli("--mode=eye_to_hand", camera_option(HAND_CAMERA, 320, 240), f"--poses_path={poses}",
                f"--output={tmp_path / 'hand_eye.json'}")
    assert "poses [1] are outside Franka's joint limits" in str(raised.value.code)
