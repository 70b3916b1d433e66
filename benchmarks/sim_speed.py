"""Speed of the simulated Franka RGB-D benchmark on this machine.

    MUJOCO_GL=egl python benchmarks/sim_speed.py [--steps 100] [--episodes 3] [--task close_box]

Prints env steps/s with RGB-D rendering at 128² and 256² (expert actions, level 2): the time of ``env.step`` alone
(physics + rendering of the observation), after a warm-up episode that opens the GL context; resets and the
expert's IK are left out. Then the expert demonstration throughput in frames/s including LeRobotDataset writing
and video encoding (level 0, 128²).
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

from lerobot_vgdp.cli.generate_demos import generate_demos
from lerobot_vgdp.sim.franka_env import FrankaRGBDEnv


def env_steps_per_second(task: str, image_size: int, steps: int, warmup_steps: int = 5) -> float:
    env = FrankaRGBDEnv(task=task, level=2, image_size=image_size)
    done, seed, stepping = -warmup_steps, 0, 0.0
    while done < steps:
        env.reset(seed=seed)
        expert, seed = env.expert(), seed + 1
        for _ in range(env.max_episode_steps):
            action = expert.act(env.data)
            start = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(action)
            if done >= 0:  # the first steps open the GL context and fill caches
                stepping += time.perf_counter() - start
            done += 1
            if terminated or truncated or done >= steps:
                break
    env.close()
    return steps / stepping


def demo_frames_per_second(task: str, episodes: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        root = generate_demos(task, level=0, split="iid", episodes=episodes, root=Path(tmp) / "demos", image_size=128)
        elapsed = time.perf_counter() - start
        frames = json.loads((root / "meta" / "info.json").read_text())["total_frames"]
    return frames / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="close_box")
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--episodes", type=int, default=3)
    args = parser.parse_args()
    for size in (128, 256):
        print(f"env step + RGB-D render {size}x{size}: {env_steps_per_second(args.task, size, args.steps):.1f} steps/s")
    frames_per_second = demo_frames_per_second(args.task, args.episodes)
    print(f"expert demos incl. dataset writing (128x128): {frames_per_second:.1f} frames/s")


if __name__ == "__main__":
    main()
