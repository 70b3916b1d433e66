"""The tables in the paper's shapes: our cells where they belong, the paper's numbers beneath the matching rows."""

from lerobot_vgdp.study.paper_tables import cross_level_table, cross_task_table, noisy_depth_table

PAPER_ROWS = {"vgdp": "VGDP", "dp": "DP (RGB-only)", "dp3": "DP3 (PC-only)"}


def report_of(cells: dict[tuple[str, str, int, str], float]) -> dict:
    """(policy label, task, level, split) → success, 50 episodes each."""
    return {
        "cells": [{"policy": policy, "task": task, "level": level, "split": split, "pc_success": success,
                   "n_episodes": 50} for (policy, task, level, split), success in cells.items()],
        "runs": [{"policy": policy, "paper_row": row} for policy, row in PAPER_ROWS.items()],
        "splits": ["iid", "ood"], "tasks": sorted({task for _, task, _, _ in cells}),
        "levels": sorted({level for _, _, level, _ in cells}),
    }


def rows(lines: list[str]) -> dict[str, list[str]]:
    """First cell → the other cells, of every body row of a markdown table."""
    table = [line.strip("|").split(" | ") for line in lines if line.startswith("| ") and "---" not in line]
    return {cells[0].strip(): [cell.strip() for cell in cells[1:]] for cells in table[1:]}


def test_each_task_row_has_its_cells_and_the_papers_matching_numbers_beneath():
    report = report_of({("vgdp", "close_box", 2, "iid"): 80.0, ("vgdp", "close_box", 2, "ood"): 60.0,
                        ("dp3", "close_box", 2, "iid"): 100.0, ("dp3", "close_box", 2, "ood"): 82.0,
                        ("vgdp", "press_red_button", 0, "iid"): 6.0, ("vgdp", "press_red_button", 0, "ood"): 0.0,
                        ("dp3", "press_red_button", 0, "iid"): 30.0, ("dp3", "press_red_button", 0, "ood"): 28.0})
    table = rows(cross_task_table(report))
    # columns: dp3 IID, dp3 OOD, vgdp IID, vgdp OOD
    assert table["**close_box L2**"] == ["100 (93–100)", "82 (69–90)", "80 (67–89)", "60 (46–72)"]
    assert table["*paper: CloseBox L2 (Table V)*"] == ["*82*", "*38*", "*95*", "*95*"]
    assert table["**press_red_button L0**"][2:] == ["6 (2–16)", "0 (0–7)"]
    assert table["*paper: AlphabetSoup · Butter · Tomato (Table II, all levels)*"] == ["*0 · 0 · 0*", "",
                                                                                         "*79 · 88 · 72*", ""]


def test_a_level_mean_covers_only_the_tasks_every_policy_has_there():
    report = report_of({("vgdp", "close_box", 2, "iid"): 80.0, ("vgdp", "close_box", 2, "ood"): 60.0,
                        ("vgdp", "press_red_button", 2, "iid"): 40.0, ("vgdp", "press_red_button", 2, "ood"): 20.0,
                        ("dp", "press_red_button", 2, "iid"): 10.0, ("dp", "press_red_button", 2, "ood"): 0.0})
    table = rows(cross_level_table(report))
    # dp has no close_box L2: both policies' L2 means are over press_red_button alone.
    assert table["**L2** (press_red_button)"] == ["10", "0", "40", "20"]
    assert table["*paper: L2 (Table III, six tasks, no split)*"] == ["*19*", "", "*64*", ""]


def test_noisy_depth_rows_pair_each_policy_with_its_noise_free_cells():
    report = report_of({("dp3", "close_box", 2, "iid"): 100.0, ("dp3", "close_box", 2, "ood"): 82.0,
                        ("dp3+realsense", "close_box", 2, "iid"): 70.0, ("dp3+realsense", "close_box", 2, "ood"): 50.0,
                        ("vgdp+realsense", "close_box", 2, "iid"): 76.0,
                        ("vgdp+realsense", "close_box", 2, "ood"): 58.0})
    lines = noisy_depth_table(report)
    body = [[cell.strip() for cell in line.strip("|").split(" | ")] for line in lines
            if line.startswith("| close_box")]
    by_policy = {row[2]: row for row in body}
    assert by_policy["dp3"] == ["close_box L2", "realsense", "dp3", "100 (93–100)", "82 (69–90)", "70 (56–81)",
                                "50 (37–63)", "-30", "-32"]
    assert by_policy["vgdp"][3:5] == ["—", "—"] and by_policy["vgdp"][-2:] == ["—", "—"]  # no noise-free vgdp
    assert "Pick Butter: vgdp 100, dp 84, dp3 12" in lines[-2]
    assert noisy_depth_table(report_of({("vgdp", "close_box", 2, "iid"): 80.0})) == []
