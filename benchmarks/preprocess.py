"""Depth → point-cloud preprocessing cost: naive torch FPS and fpsample's exact C++ FPS vs. the vgdp step cold
(empty cache) and warm.

Input: 256x256 synthetic tabletop depth frames (ray-cast plane + boxes, mm, float32) → 4096 points, one
thread. Prints ms/frame and the ratios naive/cold, exact/bucket FPS and cold/warm, all measured in this run, plus
the warm cache overhead of one (B=64, T=2) training batch and, at one image size for RGB and depth (96²), its
share of a CPU-sized VGDP training step.

    .venv/bin/python benchmarks/preprocess.py [--frames 32] [--naive-frames 2]
"""

import argparse
import os
import tempfile
import time

import fpsample
import numpy as np
import torch
from policy_speed import UNETS, batch, make_policies, training_step  # the sibling benchmark's policy setup

from lerobot_vgdp.geometry.camera import CameraIntrinsics, look_at_extrinsics
from lerobot_vgdp.geometry.pointcloud import (
    backproject,
    crop_mask,
    depth_to_pointcloud,
    farthest_point_indices,
    transform_points,
    valid_depth_mask,
)
from lerobot_vgdp.geometry.processor_step import DepthToPointCloudStep
from lerobot_vgdp.geometry.synthetic import render_tabletop

DEPTH_KEY = "observation.images.front_depth"
SIZE = 256
INTRINSICS = CameraIntrinsics.from_fovy(60.0, SIZE, SIZE)
EXTRINSICS = look_at_extrinsics(eye=[1.0, 0.0, 0.8], target=[0.35, 0.0, 0.0])
WORKSPACE = [[-0.2, -0.6, -0.01], [1.0, 0.6, 0.6]]
NUM_POINTS = 4096


def tabletop_frames(count: int, seed: int = 0, size: int = SIZE) -> torch.Tensor:
    """(count, 1, size, size) float32 mm, each frame with three boxes at random spots (so frames differ)."""
    rng = np.random.default_rng(seed)
    intrinsics = CameraIntrinsics.from_fovy(60.0, size, size)
    frames = []
    for _ in range(count):
        boxes = []
        for _ in range(3):
            centre = rng.uniform([0.1, -0.3, 0.0], [0.6, 0.3, 0.0])
            half = rng.uniform(0.02, 0.08, size=3)
            boxes.append(((centre - half * [1, 1, 0]).tolist(), (centre + half * [1, 1, 2]).tolist()))
        depth_m, _ = render_tabletop(intrinsics, EXTRINSICS, boxes)
        frames.append(depth_m * 1000.0)
    return torch.from_numpy(np.stack(frames)[:, None])


def naive_torch_fps(points: torch.Tensor, num_samples: int) -> torch.Tensor:
    """The textbook iterative FPS (what DP3-style code does in torch): one distance update per sample."""
    selected = torch.zeros(num_samples, dtype=torch.long)
    nearest = torch.full((len(points),), float("inf"))
    farthest = 0
    for sample in range(num_samples):
        selected[sample] = farthest
        nearest = torch.minimum(nearest, ((points - points[farthest]) ** 2).sum(dim=1))
        farthest = int(torch.argmax(nearest))
    return selected


def timed(function, frames: int, repeats: int = 1) -> tuple[float, float]:
    """(wall, process CPU) ms per frame, best of ``repeats``; CPU time shows the cost without other load."""
    best_wall, best_cpu = float("inf"), float("inf")
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        function()
        best_wall = min(best_wall, time.perf_counter() - wall)
        best_cpu = min(best_cpu, time.process_time() - cpu)
    return best_wall * 1000 / frames, best_cpu * 1000 / frames


def cropped_points(frame: torch.Tensor) -> np.ndarray:
    depth_m = frame[0].numpy() / 1000.0
    pixels = np.flatnonzero(valid_depth_mask(depth_m, 0.05, 3.0))
    points = transform_points(backproject(depth_m, INTRINSICS, pixels), EXTRINSICS)
    return points[crop_mask(points, np.asarray(WORKSPACE))]


def naive_pipeline(frames: torch.Tensor) -> None:
    for frame in frames:
        naive_torch_fps(torch.from_numpy(cropped_points(frame)), NUM_POINTS)


def make_step(size: int = SIZE) -> DepthToPointCloudStep:
    return DepthToPointCloudStep(
        depth_key=DEPTH_KEY,
        camera_intrinsics=CameraIntrinsics.from_fovy(60.0, size, size).to_dict(),
        camera_extrinsics=EXTRINSICS.tolist(),
        workspace_bounds=WORKSPACE,
        num_points=NUM_POINTS,
    )


def run_on_dataset_batch(step: DepthToPointCloudStep, depth: torch.Tensor) -> None:
    """One call on a dataset batch (``index`` present, so the cache is used)."""
    step({"observation": {DEPTH_KEY: depth}, "complementary_data": {"index": torch.arange(len(depth))}})


def report(label: str, timing: tuple[float, float]) -> None:
    print(f"{label:<48}: {timing[0]:9.2f} ms/frame wall, {timing[1]:9.2f} ms/frame CPU")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--frames", type=int, default=32, help="Frames in the measured batch.")
    parser.add_argument("--naive-frames", type=int, default=2, help="Frames for the (slow) naive baseline.")
    args = parser.parse_args()
    torch.set_num_threads(1)
    os.environ["VGDP_CACHE_DIR"] = tempfile.mkdtemp(prefix="vgdp_bench_cache_")
    frames = tabletop_frames(args.frames)
    points = [cropped_points(frame) for frame in frames]
    print(
        f"{len(frames)} frames 256x256 -> {NUM_POINTS} points ({int(np.mean([len(p) for p in points]))} points "
        f"after crop), 1 thread, load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    naive = timed(lambda: naive_pipeline(frames[: args.naive_frames]), args.naive_frames)
    report(f"(a) naive torch iterative FPS ({args.naive_frames} frames)", naive)
    metres = [frame[0].numpy() / 1000.0 for frame in frames]
    bounds = np.asarray(WORKSPACE)

    def compute_clouds() -> None:
        for depth_m in metres:
            depth_to_pointcloud(depth_m, INTRINSICS, EXTRINSICS, NUM_POINTS, workspace_bounds=bounds)

    report("    depth_to_pointcloud (metres in, no cache)", timed(compute_clouds, len(frames)))
    fps = timed(lambda: [farthest_point_indices(p, NUM_POINTS) for p in points], len(frames))
    report("    of which fpsample bucket FPS h=7", fps)
    exact = timed(lambda: [fpsample.fps_sampling(p, NUM_POINTS) for p in points], len(frames))
    report("(a') fpsample exact FPS (C++), same points", exact)
    step = make_step()
    cold = timed(lambda: run_on_dataset_batch(step, frames), len(frames))
    report("(b) vgdp step, cold cache (compute + write)", cold)
    warm_disk = timed(lambda: run_on_dataset_batch(make_step(), frames), len(frames))
    report("(c) vgdp step, warm cache, new process (disk)", warm_disk)
    warm_memory = timed(lambda: run_on_dataset_batch(step, frames), len(frames), repeats=3)
    report("(c') vgdp step, warm cache, in memory", warm_memory)
    print(f"ratio naive / cold         : {naive[0] / cold[0]:7.1f}x wall, {naive[1] / cold[1]:7.1f}x CPU")
    print(f"ratio exact / bucket FPS   : {exact[0] / fps[0]:7.1f}x wall, {exact[1] / fps[1]:7.1f}x CPU")
    print(f"ratio cold / warm (disk)   : {cold[0] / warm_disk[0]:7.1f}x wall")
    print(f"ratio cold / warm (memory) : {cold[0] / warm_memory[0]:7.1f}x wall")

    training_batch = tabletop_frames(128, seed=1).reshape(64, 2, 1, 256, 256)
    run_on_dataset_batch(step, training_batch)  # fills the cache
    batch_ms = timed(lambda: run_on_dataset_batch(step, training_batch), 1, repeats=3)
    print(
        f"warm-cache overhead per training batch (B=64, T=2): {batch_ms[0]:.1f} ms wall, {batch_ms[1]:.1f} ms CPU"
    )
    compare_with_training_step()


def compare_with_training_step(batch_size: int = 16, size: int = 96) -> None:
    """Warm-cache preprocessing of a (B, 2) batch of depth vs. one CPU-sized VGDP training step on RGB of the same
    size, same run."""
    torch.set_num_threads(os.cpu_count() or 1)
    settings = argparse.Namespace(device="cpu", image_size=size, num_points=NUM_POINTS)
    _, vgdp = make_policies(settings, UNETS["cpu"], "DDPM", 100)
    train_step = training_step(vgdp, batch(settings, batch_size))
    train_step()  # warm-up
    train_ms = timed(train_step, 1, repeats=3)[0]
    step = make_step(size)
    depth = tabletop_frames(2 * batch_size, seed=2, size=size).reshape(batch_size, 2, 1, size, size)
    run_on_dataset_batch(step, depth)  # fills the cache
    preprocess_ms = timed(lambda: run_on_dataset_batch(step, depth), 1, repeats=3)[0]
    print(
        f"training step (B={batch_size}, T=2, UNet {UNETS['cpu']}, {size}² RGB, {NUM_POINTS} points): "
        f"{train_ms:.0f} ms; warm point-cloud preprocessing of its {size}² depth: {preprocess_ms:.1f} ms = "
        f"{100 * preprocess_ms / train_ms:.2f} % of the step"
    )


if __name__ == "__main__":
    main()
