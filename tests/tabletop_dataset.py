"""A small but real RGB-D LeRobotDataset: an analytic tabletop (plane + a moving box) seen by one camera.

Depth is exact (ray cast), RGB is the label image painted with colours, the state moves smoothly and the action
is the next state, so a policy can learn something in a few steps. Written with LeRobot's own writer.
"""

from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_vgdp.geometry.camera import CameraIntrinsics, camera_feature_info, look_at_extrinsics
from lerobot_vgdp.geometry.synthetic import render_tabletop

CAMERA = "front"
RGB_KEY = f"observation.images.{CAMERA}"
DEPTH_KEY = f"observation.images.{CAMERA}_depth"
WORKSPACE = [[-0.4, -0.4, -0.01], [0.4, 0.4, 0.3]]
COLOURS = np.array([[0, 0, 0], [180, 170, 150], [200, 40, 40], [40, 40, 200]], dtype=np.uint8)


def tabletop_camera(size: int) -> tuple[CameraIntrinsics, np.ndarray]:
    return CameraIntrinsics.from_fovy(55.0, size, size), look_at_extrinsics([0.7, 0.0, 0.6], [0.0, 0.0, 0.0])


def tabletop_features(size: int, with_camera_params: bool = True, video: bool = False) -> dict:
    depth_info = {"is_depth_map": True}
    if with_camera_params:
        depth_info |= camera_feature_info(*tabletop_camera(size))
        depth_info["workspace_bounds"] = WORKSPACE
    names = [f"joint_{i}.pos" for i in range(1, 8)] + ["gripper.pos"]
    kind = "video" if video else "image"
    return {
        RGB_KEY: {"dtype": kind, "shape": (size, size, 3), "names": ["height", "width", "channels"]},
        DEPTH_KEY: {"dtype": kind, "shape": (size, size, 1), "names": ["height", "width", "channels"],
                    "info": depth_info},
        "observation.state": {"dtype": "float32", "shape": (8,), "names": names},
        "action": {"dtype": "float32", "shape": (8,), "names": names},
    }


def write_tabletop_dataset(
    root: Path, episodes: int = 2, frames: int = 20, size: int = 48, with_camera_params: bool = True, seed: int = 0,
    repo_id: str = "local/vgdp_tabletop", scenes: tuple[tuple[float, float], ...] | None = None,
    video: bool = False,
) -> LeRobotDataset:
    """``scenes``: fixed (x, y) box positions the frames cycle through (frame t shows ``scenes[t % len]``, alone),
    so that many frames share one depth map; by default the red box moves with the state next to a fixed one.
    ``video``: RGB and depth as LeRobot videos (AV1 and 12-bit HEVC) instead of images in the parquet files."""
    rng = np.random.default_rng(seed)
    intrinsics, extrinsics = tabletop_camera(size)
    dataset = LeRobotDataset.create(
        repo_id=repo_id, fps=10, features=tabletop_features(size, with_camera_params, video), root=root,
        use_videos=video,
    )
    for _ in range(episodes):
        start, goal = rng.uniform(-0.2, 0.2, 2), rng.uniform(-0.2, 0.2, 2)
        states = np.linspace(np.r_[start, np.zeros(6)], np.r_[goal, np.ones(6) * 0.04], frames + 1).astype(np.float32)
        for t in range(frames):
            x, y = states[t, :2] if scenes is None else scenes[t % len(scenes)]
            boxes = [([x - 0.04, y - 0.04, 0.0], [x + 0.04, y + 0.04, 0.08])]
            if scenes is None:
                boxes.append(([0.15, -0.3, 0.0], [0.25, -0.2, 0.05]))
            depth, labels = render_tabletop(intrinsics, extrinsics, boxes=boxes)
            dataset.add_frame({
                RGB_KEY: COLOURS[np.clip(labels, 0, 3)],
                DEPTH_KEY: depth[..., None].astype(np.float32),
                "observation.state": states[t],
                "action": states[t + 1],
                "task": "push the red box",
            })
        dataset.save_episode()
    dataset.finalize()
    return dataset
