"""Success rate of the scripted experts on every task × randomization level × split (no rendering), or of
Meta-World's scripted policies (``metaworld.policies``) on Meta-World tasks as ``vgdp_metaworld`` runs them.

    python benchmarks/expert_success.py [--episodes 10] [--tasks close_box stack_cube ...]
    python benchmarks/expert_success.py --metaworld [--episodes 10] [--tasks box-close hammer ...] \
        | tee benchmarks/results/expert_success_metaworld.txt

Episode i uses seed i, as ``vgdp-generate-demos --seed 0`` does, so the table predicts how many generated
demonstrations are discarded. Prints a markdown table of success rates (%) and the mean steps to success.
"""

import argparse
import importlib.metadata
import subprocess
import time
from pathlib import Path

import numpy as np

from lerobot_vgdp.sim.franka_env import FrankaRGBDEnv
from lerobot_vgdp.sim.tasks import TASKS

# The Meta-World tasks this benchmark measures by default: those DP3's Table I separates DP3 from DP on, one group
# after the other (lerobot_vgdp.envs.metaworld_tasks.difficulty).
METAWORLD_TASKS = ("button-press", "dial-turn", "handle-pull-side", "bin-picking", "box-close", "hammer", "assembly",
                   "pick-place", "push", "shelf-place", "stick-pull", "stick-push")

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


def metaworld_row(task: str, episodes: int) -> tuple[float, list[int], float]:
    """Success rate (%) of the task's scripted policy in Meta-World's 500 steps, its failing seeds and the mean
    steps to success."""
    from lerobot_vgdp.cli.metaworld_demos import run_metaworld_episode
    from lerobot_vgdp.sim.metaworld_env import MetaworldRGBDEnv

    env = MetaworldRGBDEnv(task, image_size=16, render_images=False)
    results = [run_metaworld_episode(env, seed) for seed in range(episodes)]
    env.close()
    steps = [len(frames) for frames, success in results if success]
    failures = [seed for seed, (_, success) in enumerate(results) if not success]
    return 100.0 * len(steps) / episodes, failures, float(np.mean(steps)) if steps else float("nan")


def metaworld_table(tasks: list[str], episodes: int) -> None:
    from lerobot_vgdp.envs.metaworld_tasks import canonical_task, difficulty

    commit = subprocess.run(["git", "-C", str(Path(__file__).parent), "rev-parse", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    versions = {name: importlib.metadata.version(name) for name in ("metaworld", "mujoco", "lerobot")}
    print(f"# {commit} {versions}")
    print(f"Meta-World scripted-policy success (%), {episodes} episodes per task (seeds 0-{episodes - 1}), "
          f"at most 500 steps\n")
    print("| task | group | success | mean steps to success | failed seeds |")
    print("|---|---|---|---|---|")
    start = time.perf_counter()
    for task in tasks:
        rate, failures, mean_steps = metaworld_row(canonical_task(task), episodes)
        failed = ", ".join(map(str, failures)) or "-"
        print(f"| {task} | {difficulty(task)} | {rate:.0f} | {mean_steps:.0f} | {failed} |", flush=True)
    print(f"\n{time.perf_counter() - start:.0f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--metaworld", action="store_true", help="Meta-World's scripted policies instead")
    parser.add_argument("--tasks", nargs="+", default=None, help="default: every task (--metaworld: METAWORLD_TASKS)")
    args = parser.parse_args()
    if args.metaworld:
        metaworld_table(args.tasks or list(METAWORLD_TASKS), args.episodes)
        return
    if unknown := sorted(set(args.tasks or ()) - set(TASKS)):
        parser.error(f"unknown tasks {unknown}; choose from {sorted(TASKS)}")
    args.tasks = args.tasks or sorted(TASKS)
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
