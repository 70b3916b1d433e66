"""benchmarks/same_cell.py on committed results: a folder against itself, and against a run from other code."""

import json
import runpy
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
same_cell = runpy.run_path(str(REPO / "benchmarks" / "same_cell.py"))


def compare(first: str, second: str, output: Path) -> dict:
    same_cell["main"]([str(REPO / first), str(REPO / second), f"--output={output}"])
    return json.loads(output.read_text())["runs"]["dp3/close_box/level0"]


def test_a_cell_against_itself_has_no_differing_episode(tmp_path):
    run = compare("results/cpu_lerobot07_check", "results/cpu_lerobot07_check", tmp_path / "same.json")
    assert run["largest_loss_difference"] == 0.0 and run["logged_steps_compared"] == 60
    assert {split: cell["episodes_ending_differently"] for split, cell in run["splits"].items()} == {"iid": 0, "ood": 0}


def test_the_cpu_presets_older_dp3_cell_differs_episode_by_episode(tmp_path):
    run = compare("results/cpu", "results/cpu_lerobot07_check", tmp_path / "other.json")
    ood = run["splits"]["ood"]
    assert ood["success_pct"] == [96.0, 86.0] and ood["episodes_ending_differently"] >= 5
    assert run["largest_loss_difference"] > 0
