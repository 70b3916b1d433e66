"""Success rate of the scripted experts on every task × randomization level × split (no rendering).

    python benchmarks/expert_success.py [--episodes 10] [--tasks close_box stack_cube ...]

Episode i uses seed i, as ``vgdp-generate-demos --seed 0`` does, so the table predicts how many generated
demonstrations are discarded. Prints a markdown table of success rates (%) and the mean steps to success.
"""

import argparse
import time

import numpy as np

from lerobot_vgdp.sim.franka_env import FrankaRGBDEnv
from lerobot_vgdp.sim.tasks import TASKS

CELLS = ((0, "iid"), (0, "ood"), (1, "iid"), (1, "ood"), (2, "iid"), (2, "ood"))


def run_episode(env: FrankaRGBDEnv, seed: int) -> int | None:
    """Steps the expert needs to succeed, or None if the episode ends without success."""
    env.reset(seed=seed)
    expert = env.expert()
    for step in range(1, env.max_episode_steps + 1):
        _, _, terminated, truncated, info = env.step(expert.act(env.data))
        if info["is_success"]:
            return step
        if terminated or truncated:
            return None
    return None


def success_row(task: str, episodes: int) -> tuple[list[float], list[tuple[int, str, int]], float]:
    """Success rate (%) per cell, the failing (level, split, seed) triples and the mean steps to success."""
    rates, failures, steps = [], [], []
    for level, split in CELLS:
        env = FrankaRGBDEnv(task=task, level=level, split=split, image_size=64, render_images=False)
        results = [run_episode(env, seed) for seed in range(episodes)]
        env.close()
        rates.append(100.0 * sum(r is not None for r in results) / episodes)
        steps += [r for r in results if r is not None]
        failures += [(level, split, seed) for seed, r in enumerate(results) if r is None]
    return rates, failures, float(np.mean(steps)) if steps else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--tasks", nargs="+", default=sorted(TASKS), choices=sorted(TASKS))
    args = parser.parse_args()
    header = " | ".join(f"L{level} {split}" for level, split in CELLS)
    print(f"Expert success (%), {args.episodes} episodes per cell (seeds 0-{args.episodes - 1})\n")
    print(f"| task | {header} | mean steps to success | failed (level, split, seed) |")
    print("|---" * (len(CELLS) + 3) + "|")
    start = time.perf_counter()
    for task in args.tasks:
        rates, failures, mean_steps = success_row(task, args.episodes)
        cells = " | ".join(f"{rate:.0f}" for rate in rates)
        failed = ", ".join(f"L{level} {split} {seed}" for level, split, seed in failures) or "-"
        print(f"| {task} | {cells} | {mean_steps:.0f} | {failed} |", flush=True)
    print(f"\n{time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
