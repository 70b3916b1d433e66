"""Save the point cloud that a checkpoint's preprocessor makes from one dataset frame, as a PNG.

    python examples/show_pointcloud.py --checkpoint outputs/demo/train/checkpoints/last/pretrained_model \
        --dataset-root outputs/demo/dataset --repo-id local/vgdp_demo_close_box --frame 10 --out cloud.png

The image shows the RGB frame next to a top view (x/y) and a side view (x/z) of the cloud in the robot base frame,
points coloured by height, exactly as the policy receives them (same crop, FPS and camera parameters).
"""

import argparse
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_pre_post_processors
from PIL import Image

from lerobot_vgdp.constants import POINTCLOUD_KEY
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy

PANEL = 256


def project(points: np.ndarray, axes: tuple[int, int], heights: np.ndarray) -> np.ndarray:
    """Orthographic projection of points onto two axes, as a PANEL×PANEL RGB image."""
    panel = np.full((PANEL, PANEL, 3), 255, dtype=np.uint8)
    coords = points[:, axes]
    low, high = coords.min(axis=0), coords.max(axis=0)
    scale = (PANEL - 1) / max(float((high - low).max()), 1e-6)
    pixels = ((coords - low) * scale).astype(int)
    shade = (255 * (heights - heights.min()) / max(float(np.ptp(heights)), 1e-6)).astype(np.uint8)
    colours = np.stack([shade, 64 * np.ones_like(shade), 255 - shade], axis=1)
    for du in (-1, 0, 1):  # 3×3 dots, so that a few thousand points are visible
        for dv in (-1, 0, 1):
            rows = np.clip(PANEL - 1 - pixels[:, 1] + dv, 0, PANEL - 1)
            panel[rows, np.clip(pixels[:, 0] + du, 0, PANEL - 1)] = colours
    return panel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--dataset-root", type=Path, required=True)
    parser.add_argument("--repo-id", required=True)
    parser.add_argument("--frame", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("pointcloud.png"))
    args = parser.parse_args()

    config = VGDPPolicy.config_class.from_pretrained(args.checkpoint)
    preprocessor, _ = make_pre_post_processors(config, pretrained_path=str(args.checkpoint))
    frame = LeRobotDataset(args.repo_id, root=args.dataset_root)[args.frame]
    observation = {k: v for k, v in frame.items() if k.startswith("observation.")}
    rgb = (observation[config.rgb_key].permute(1, 2, 0).numpy() * 255).astype(np.uint8)
    cloud = preprocessor(observation)[POINTCLOUD_KEY][0].cpu().numpy()[:, :3]
    views = [project(cloud, (0, 1), cloud[:, 2]), project(cloud, (0, 2), cloud[:, 2])]
    rgb_panel = np.asarray(Image.fromarray(rgb).resize((PANEL, PANEL), Image.NEAREST))
    Image.fromarray(np.concatenate([rgb_panel, *views], axis=1)).save(args.out)
    print(f"{len(cloud)} points, x {np.ptp(cloud[:, 0]):.3f} m × y {np.ptp(cloud[:, 1]):.3f} m × "
          f"z {np.ptp(cloud[:, 2]):.3f} m → {args.out}")


if __name__ == "__main__":
    main()
