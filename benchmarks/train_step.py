"""The cpu study preset's training step before and after a change: LeRobot's logged data_s and updt_s per policy.

Runs the real ``lerobot-train`` (the preset's config, batch, seed and arguments) on one dataset, once with the
code of ``--baseline-ref`` (a git worktree of that commit on ``PYTHONPATH``, same venv, same LeRobot) and once with
the working tree, alternating before/after over ``--rounds`` rounds per policy, and prints the median per-step
``data_s`` (dataloader + preprocessor), ``updt_s`` (forward, backward, clip, optimizer, EMA) and their sum, with
the ratio before/after. The first ``--skip`` steps of every run are left out (one-time work: the frame cache fill,
the first iterations); the point-cloud cache on disk is filled by a warm-up run first, and both sides read it (the
cloud step is the same code before and after). It also prints both sides' per-step loss of the first round (same
seed, same samples) and their largest difference.

    .venv/bin/python benchmarks/train_step.py                   # close_box L2 demos of the cpu preset
    .venv/bin/python benchmarks/train_step.py --policies vgdp --rounds 3 --baseline-ref 9d7fc36
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from lerobot_vgdp.lerobot_compat import lerobot_version, no_experiment_tracker
from lerobot_vgdp.study.preset import load_preset
from lerobot_vgdp.study.provenance import hardware, project_commit
from lerobot_vgdp.study.training_log import step_timings

REPO = Path(__file__).resolve().parents[1]
# The last commit before the training speed-up (frame cache, fused Adam, skipped dropped branches).
DEFAULT_BASELINE = "9d7fc36"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="cpu", help="study preset whose training settings are used")
    parser.add_argument("--policies", nargs="+", default=["vgdp", "dp", "dp3"])
    parser.add_argument("--baseline-ref", default=DEFAULT_BASELINE)
    parser.add_argument("--dataset", type=Path, default=None, help="dataset root (default: generated close_box L2)")
    parser.add_argument("--work-dir", type=Path, default=REPO / "outputs" / "bench_train_step")
    parser.add_argument("--steps", type=int, default=30, help="steps per run")
    parser.add_argument("--skip", type=int, default=6, help="first steps of each run left out")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--compile", action="store_true",
                        help="also measure the working tree with --policy.compile_model=true (a third side)")
    return parser.parse_args(argv)


def baseline_tree(ref: str, work_dir: Path) -> Path:
    """A git worktree of ``ref`` (made once)."""
    commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", ref], check=True, capture_output=True,
                            text=True).stdout.strip()
    tree = work_dir / f"baseline-{commit[:12]}"
    if not (tree / "src" / "lerobot_vgdp").is_dir():
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--force", "--detach", str(tree), commit],
                       check=True, capture_output=True)
    return tree


def ensure_dataset(args: argparse.Namespace, preset) -> Path:
    if args.dataset is not None:
        return args.dataset
    root = args.work_dir / "demos_close_box_l2"
    if not (root / "meta" / "info.json").is_file():
        subprocess.run([str(Path(sys.executable).parent / "vgdp-generate-demos"), "--task=close_box", "--level=2",
                        f"--episodes={preset.demos.episodes}", f"--image-size={preset.demos.image_size}",
                        f"--seed={preset.demos.seed}", f"--root={root}"], check=True)
    return root


def train_command(preset, policy: str, dataset: Path, output: Path, steps: int,
                  extra: tuple[str, ...] = ()) -> list[str]:
    spec, train = preset.policies[policy], preset.train
    return [
        str(Path(sys.executable).parent / "lerobot-train"), f"--config_path={spec.config}",
        "--dataset.repo_id=local/bench_train_step", f"--dataset.root={dataset}", f"--output_dir={output}",
        f"--steps={steps}", f"--batch_size={train.batch_size}", f"--seed={train.seed}", f"--save_freq={steps}",
        "--log_freq=1", f"--num_workers={train.num_workers}", "--env_eval_freq=0", *no_experiment_tracker(),
        f"--policy.device={preset.device}", "--policy.push_to_hub=false", "--env.task=close_box", "--env.level=2",
        f"--env.image_size={preset.demos.image_size}", *train.args, *spec.args, *extra,
    ]


def run_training(command: list[str], output: Path, threads: int, source: Path, cache: Path) -> list[dict]:
    """One ``lerobot-train`` run; its per-step log values (step, loss, updt_s, data_s)."""
    env = {**os.environ, "PYTHONPATH": str(source / "src"), "VGDP_CACHE_DIR": str(cache / "pointclouds"),
           "VGDP_FRAME_CACHE_DIR": str(cache / "frames"), "HF_HUB_OFFLINE": "1",
           **{v: str(threads) for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}}
    result = subprocess.run(command, env=env, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}")
    rows = step_timings(result.stdout + result.stderr)
    if not rows:
        raise RuntimeError(f"no step lines in the log of {' '.join(command)}")
    subprocess.run(["rm", "-rf", str(output)], check=True)
    return rows


def summary(rows: list[dict], skip: int) -> dict[str, float]:
    kept = [r for r in rows if r["step"] > skip]
    data, update = (statistics.median(r[k] for r in kept) for k in ("data_s", "updt_s"))
    return {"data_s": data, "updt_s": update, "total_s": data + update}


def largest_difference(losses: list[float], others: list[float]) -> float:
    """The largest per-step gap between two runs' losses (same seed, same samples)."""
    return max(abs(a - b) for a, b in zip(losses, others, strict=True))


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    preset = load_preset(args.preset)
    args.work_dir.mkdir(parents=True, exist_ok=True)
    dataset = ensure_dataset(args, preset)
    sides = {"before": (baseline_tree(args.baseline_ref, args.work_dir), ()), "after": (REPO, ())}
    if args.compile:
        sides["after, compiled"] = (REPO, ("--policy.compile_model=true",))
    cache = Path(tempfile.mkdtemp(prefix="cache-", dir=args.work_dir))
    outputs = args.work_dir / "runs"
    print(f"# {project_commit()} on {hardware(args.threads)}, lerobot {lerobot_version()}")
    print(f"# preset {preset.name}: batch {preset.train.batch_size}, {args.threads} threads, dataset {dataset}; "
          f"before = {args.baseline_ref}, after = working tree; medians of steps {args.skip + 1}..{args.steps}, "
          f"{args.rounds} rounds alternating")
    results = {}
    for policy in args.policies:
        warm = train_command(preset, policy, dataset, outputs / "warmup", 50)
        run_training(warm, outputs / "warmup", args.threads, REPO, cache)  # fills the point-cloud cache
        rows = {side: [] for side in sides}
        for _ in range(args.rounds):
            for side, (source, extra) in sides.items():
                output = outputs / side.replace(", ", "_")
                command = train_command(preset, policy, dataset, output, args.steps, extra)
                rows[side].append(run_training(command, output, args.threads, source, cache))
        measured = {side: summary([r for run in runs for r in run], args.skip) for side, runs in rows.items()}
        losses = {side: [r["loss"] for r in runs[0]] for side, runs in rows.items()}
        results[policy] = {"measured": measured, "loss_first_round": losses}
        before, after = measured["before"], measured["after"]
        print(f"{policy:5s} data_s {before['data_s']:.3f} → {after['data_s']:.3f}   updt_s {before['updt_s']:.3f} → "
              f"{after['updt_s']:.3f}   total {before['total_s']:.3f} → {after['total_s']:.3f} s/step   "
              f"ratio {before['total_s'] / after['total_s']:.2f}x")
        if "after, compiled" in measured:
            compiled = measured["after, compiled"]
            compiled_gap = largest_difference(losses["after"], losses["after, compiled"])
            print(f"      compiled: data_s {compiled['data_s']:.3f}, updt_s {compiled['updt_s']:.3f}, total "
                  f"{compiled['total_s']:.3f} s/step, ratio to eager {after['total_s'] / compiled['total_s']:.2f}x, "
                  f"largest loss difference to eager {compiled_gap:.3f}")
        gap = largest_difference(losses["before"], losses["after"])
        print(f"      loss per step, same seed: before {losses['before'][:8]}...; after {losses['after'][:8]}...; "
              f"largest difference {gap:.3f} over {len(losses['after'])} steps")
    (args.work_dir / "results.json").write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
