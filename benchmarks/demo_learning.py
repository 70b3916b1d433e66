"""How reliably the demo's short training learns: `make demo`'s path once per training seed, the success spread.

Runs ``python -m lerobot_vgdp.cli.demo --steps=N --eval-episodes=E --seed=S`` in a fresh folder per seed (its
demonstrations are the same for every seed; the training seed changes the initialization, the sampling and the
dropout draws), reads each run's ``outputs/demo/summary.json`` and writes every seed's trained and untrained
success, their minimum and mean, and the provenance to ``--output`` (JSON, atomically, after each seed, so a
killed run keeps what it measured). The slow learning test (``tests/test_demo.py``) sets its threshold from this
distribution.

    .venv/bin/python benchmarks/demo_learning.py --seeds 1000 1001 1002 1003 1004 --steps 300 --eval-episodes 10 \\
        --output results/demo_learning/steps300_episodes10.json
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from lerobot_vgdp.geometry.atomic_io import write_json_atomically
from lerobot_vgdp.study.provenance import hardware, project_commit


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", nargs="+", type=int, required=True, help="training seeds, one demo run each")
    parser.add_argument("--steps", type=int, required=True)
    parser.add_argument("--eval-episodes", type=int, required=True)
    parser.add_argument("--threads", type=int, default=None, help="OMP/MKL threads (default: the environment's)")
    parser.add_argument("--output", type=Path, required=True)
    return parser.parse_args(argv)


def demo_run(seed: int, args: argparse.Namespace) -> dict:
    """One demo run in a temporary folder; its summary.json."""
    environment = dict(os.environ)
    if args.threads:
        environment |= {"OMP_NUM_THREADS": str(args.threads), "MKL_NUM_THREADS": str(args.threads)}
    with tempfile.TemporaryDirectory(prefix="vgdp-demo-") as folder:
        command = [sys.executable, "-m", "lerobot_vgdp.cli.demo", f"--steps={args.steps}",
                   f"--eval-episodes={args.eval_episodes}", f"--seed={seed}"]
        result = subprocess.run(command, cwd=folder, env=environment, capture_output=True, text=True)
        summary = Path(folder) / "outputs" / "demo" / "summary.json"
        if not summary.is_file():
            raise RuntimeError(f"seed {seed}: the demo wrote no summary (exit {result.returncode}):\n"
                               f"{result.stdout[-3000:]}\n{result.stderr[-3000:]}")
        return json.loads(summary.read_text()) | {"exit_code": result.returncode}


def distribution(runs: dict[str, dict]) -> dict:
    trained = [run["success"]["trained"] for run in runs.values()]
    untrained = [run["success"]["untrained"] for run in runs.values()]
    margins = [t - u for t, u in zip(trained, untrained, strict=True)]
    return {"trained_min": min(trained), "trained_mean": statistics.fmean(trained),
            "trained_max": max(trained), "untrained_max": max(untrained), "margin_min": min(margins)}


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    record = {"command": [Path(sys.argv[0]).name, *(argv if argv is not None else sys.argv[1:])],
              "steps": args.steps, "eval_episodes": args.eval_episodes, "commit": project_commit(),
              "hardware": hardware(args.threads), "runs": {}}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    for seed in args.seeds:
        run = demo_run(seed, args)
        record["runs"][str(seed)] = run
        record["distribution"] = distribution(record["runs"])
        write_json_atomically(args.output, record)
        print(f"seed {seed}: {run['success']['trained']:.0f} % trained, {run['success']['untrained']:.0f} % "
              f"untrained over {run['n_episodes']} episodes; {sum(run['wall_s'].values()) / 60:.1f} min", flush=True)
    print(json.dumps(record["distribution"], indent=1))


if __name__ == "__main__":
    main()
