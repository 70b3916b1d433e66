"""Two results folders of the same study cells (e.g. one preset on two LeRobot releases), episode by episode.

For every run both folders hold (``runs/<policy>/<task>/level<N>``): the success per split, how many evaluation
episodes ended differently, the largest difference of the logged training losses, and each side's packages and
commits. Writes ``--output`` (JSON) and prints one line per run and split.

    .venv/bin/python benchmarks/same_cell.py results/cpu_lerobot07_check results/cpu_lerobot06_control \\
        --output results/lerobot_versions/close_box_dp3_cell.json
"""

import argparse
import json
from pathlib import Path

from lerobot_vgdp.geometry.atomic_io import write_json_atomically
from lerobot_vgdp.study.layout import EVAL_INFO, RUNS_DIR, TRAIN_RESULT


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("first", type=Path, help="a results folder (holds runs/)")
    parser.add_argument("second", type=Path, help="the other results folder")
    parser.add_argument("--output", type=Path, required=True)
    return parser.parse_args(argv)


def episode_successes(run_dir: Path, split: str) -> list[bool]:
    info = json.loads((run_dir / split / EVAL_INFO).read_text())
    return [bool(success) for task in info["per_task"] for success in task["metrics"]["successes"]]


def compare_run(first: Path, second: Path) -> dict:
    trains = [json.loads((side / TRAIN_RESULT).read_text()) for side in (first, second)]
    losses = [{point["step"]: point["loss"] for point in train["loss_curve"]} for train in trains]
    shared_steps = sorted(losses[0].keys() & losses[1].keys())
    splits = {}
    for split in sorted(path.parent.name for path in first.glob(f"*/{EVAL_INFO}")):
        if not (second / split / EVAL_INFO).is_file():
            continue
        a, b = episode_successes(first, split), episode_successes(second, split)
        splits[split] = {"success_pct": [100 * sum(a) / len(a), 100 * sum(b) / len(b)], "episodes": [len(a), len(b)],
                         "episodes_ending_differently": sum(x != y for x, y in zip(a, b, strict=True))}
    return {
        "packages": [train["hardware"]["packages"] for train in trains],
        "commits": [train["commit"] for train in trains],
        "logged_steps_compared": len(shared_steps),
        "largest_loss_difference": max((abs(losses[0][s] - losses[1][s]) for s in shared_steps), default=None),
        "splits": splits,
    }


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    runs = {}
    for train in sorted((args.first / RUNS_DIR).glob(f"*/*/level*/{TRAIN_RESULT}")):
        relative = train.parent.relative_to(args.first / RUNS_DIR)
        if (args.second / RUNS_DIR / relative / TRAIN_RESULT).is_file():
            runs[str(relative)] = compare_run(train.parent, args.second / RUNS_DIR / relative)
    if not runs:
        raise SystemExit(f"{args.first} and {args.second} share no finished run (runs/*/*/level*/{TRAIN_RESULT})")
    write_json_atomically(args.output, {"first": str(args.first), "second": str(args.second), "runs": runs,
                                        "note": "losses as LeRobot logs them (3 decimals)"})
    for name, run in runs.items():
        for split, cell in run["splits"].items():
            print(f"{name} {split}: {cell['success_pct'][0]:.0f} % vs {cell['success_pct'][1]:.0f} %, "
                  f"{cell['episodes_ending_differently']} of {cell['episodes'][0]} episodes end differently; "
                  f"largest logged loss difference {run['largest_loss_difference']}")
    print(f"written to {args.output}")


if __name__ == "__main__":
    main()
