"""The tables in the paper's shapes: our cells where they belong, the paper's numbers beneath the matching rows."""

from lerobot_vgdp.study.paper_numbers import DP3_METAWORLD
from lerobot_vgdp.study.paper_tables import (
    cross_level_table,
    cross_task_table,
    front_table,
    metaworld_groups_table,
    noisy_depth_table,
)

PAPER_ROWS = {"vgdp": "VGDP", "dp": "DP (RGB-only)", "dp3": "DP3 (PC-only)"}


def report_of(cells: dict[tuple[str, str, int, str], float], splits: tuple[str, ...] = ("iid", "ood")) -> dict:
    """(policy label, task, level, split) → success, 50 episodes each."""
    return {
        "cells": [{"policy": policy, "task": task, "level": level, "split": split, "pc_success": success,
                   "n_episodes": 50} for (policy, task, level, split), success in cells.items()],
        "runs": [{"policy": policy, "paper_row": row} for policy, row in PAPER_ROWS.items()],
        "splits": list(splits), "tasks": sorted({task for _, task, _, _ in cells}),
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


def test_dp3s_published_metaworld_numbers_give_its_table_i_group_means():
    """The per-task table (DP3's Table XVIII) as typed in, checked against the group means its Table I prints."""
    printed = {"easy": (28, 90.9, 83.6), "medium": (11, 61.6, 31.1), "hard": (6, 31.7, 9.0),
               "very hard": (5, 49.0, 26.6)}
    for group, (count, dp3, dp) in printed.items():
        tasks = DP3_METAWORLD[group].values()
        assert len(tasks) == count
        assert (round(sum(t[0] for t in tasks) / count, 1), round(sum(t[1] for t in tasks) / count, 1)) == (dp3, dp)


def metaworld_report() -> dict:
    return report_of({("vgdp", "box-close-v3", 0, "iid"): 20.0, ("dp3", "box-close-v3", 0, "iid"): 30.0,
                      ("vgdp", "hammer-v3", 0, "iid"): 40.0, ("dp3", "hammer-v3", 0, "iid"): 60.0,
                      ("vgdp", "assembly-v3", 0, "iid"): 10.0, ("dp3", "assembly-v3", 0, "iid"): 0.0,
                      ("dp", "assembly-v3", 0, "iid"): 4.0}, splits=("iid",))


def test_each_metaworld_task_has_dp3s_published_numbers_beneath_in_every_table():
    report = metaworld_report()
    table = rows(cross_task_table(report))  # columns: dp, dp3, vgdp (IID)
    assert table["**hammer-v3 L0**"] == ["—", "60 (46–72)", "40 (28–54)"]
    assert table["*DP3's paper: hammer (medium, Table XVIII)*"] == ["*15*", "*76*", ""]  # no VGDP in DP3's paper
    assert table["*DP3's paper: assembly (hard, Table XVIII)*"] == ["*15*", "*99*", ""]
    front = rows(front_table({"cpu_metaworld": report}))
    assert front["*DP3's paper: box-close (medium, Table XVIII)*"][1:3] == ["*30*", "*42*"]
    assert "**Meta-World box-close-v3**" in front and not any(" L0" in row for row in front)  # it has no levels
    assert cross_level_table(report) == []  # Meta-World has no levels: the groups table instead


def test_a_difficulty_group_mean_covers_the_tasks_every_policy_has_and_quotes_dp3_for_them_and_the_group():
    table = rows(metaworld_groups_table(metaworld_report()))
    # dp has assembly only: the medium group's means are over the tasks of dp3 and vgdp — none has all three
    assert "**hard** (assembly-v3)" in table and table["**hard** (assembly-v3)"] == ["4", "0", "10"]
    assert not any(label.startswith("**medium**") for label in table)
    assert table["*DP3's paper: hard, the same 1 task(s)*"] == ["*15.0*", "*99.0*", ""]
    assert table["*DP3's paper: hard, all 6 tasks (Table I)*"] == ["*9.0*", "*31.7*", ""]
    without_dp = metaworld_report()
    without_dp["cells"] = [cell for cell in without_dp["cells"] if cell["policy"] != "dp"]
    medium = rows(metaworld_groups_table(without_dp))
    assert medium["**medium** (box-close-v3, hammer-v3)"] == ["45", "30"]
    assert medium["*DP3's paper: medium, the same 2 task(s)*"] == ["*59.0*", ""]
    assert metaworld_groups_table(report_of({("vgdp", "close_box", 2, "iid"): 80.0})) == []


def test_dp3s_groups_are_lerobots_metaworld_difficulty_groups():
    from lerobot_vgdp.envs.metaworld_tasks import difficulty

    assert {task: difficulty(task) for tasks in DP3_METAWORLD.values() for task in tasks} == {
        task: group.replace(" ", "_") for group, tasks in DP3_METAWORLD.items() for task in tasks}


def test_a_study_with_one_split_has_no_gap_column_and_the_front_table_says_why_its_cells_hold_one_number():
    from lerobot_vgdp.study.report_markdown import table_v

    report = {**metaworld_report(), "policies": {policy: {} for policy in PAPER_ROWS}}
    lines = table_v(report, "assembly-v3")
    assert [line for line in lines if line.startswith("| policy")] == ["| policy | paper row | L0 IID |"]
    assert rows(lines)["vgdp"] == ["VGDP", "10 (4–21)"]
    two_splits = report_of({("vgdp", "close_box", 2, "iid"): 80.0, ("vgdp", "close_box", 2, "ood"): 60.0})
    footnote = front_table({"cpu_robustness": two_splits, "cpu_metaworld": report})[-2]
    assert "one number where a study has one split: `cpu_metaworld` IID only" in footnote
    assert "one split" not in front_table({"cpu_robustness": two_splits})[-2]
