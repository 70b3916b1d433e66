"""The README results section: where VGDP does not win, leads the episodes cannot resolve (Fisher's exact test),
the marked block."""

import pytest

from lerobot_vgdp.study.readme import (
    begin_marker,
    end_marker,
    marked_blocks,
    unresolved_vgdp_leads,
    update_readme,
    where_vgdp_does_not_win,
)


def report_of(successes: dict[tuple[str, str], float], episodes: int = 50) -> dict:
    """A report with one close_box L0 cell per (policy, split)."""
    cells = [{"policy": policy, "task": "close_box", "level": 0, "split": split, "pc_success": success,
              "n_episodes": episodes} for (policy, split), success in successes.items()]
    return {"cells": cells, "runs": [{"policy": "vgdp", "paper_row": "VGDP"}]}


def test_losses_and_unresolved_leads_are_told_apart():
    report = report_of({("vgdp", "iid"): 90.0, ("dp", "iid"): 86.0, ("vgdp", "ood"): 40.0, ("dp", "ood"): 96.0,
                        ("dp3", "iid"): 20.0})
    assert where_vgdp_does_not_win(report) == [
        "- close_box L0 OOD: **dp 96 %** ≥ vgdp 40 % (Fisher p < 0.001: a clear difference)"]
    # 90 vs 86 of 50 is not resolved; 90 vs 20 is, and is not mentioned.
    assert unresolved_vgdp_leads(report) == [
        "- VGDP leads: vgdp over dp in close_box L0 IID (90 vs 86 %, p = 0.76), but at Fisher p ≥ 0.05 the "
        "episodes per cell do not resolve these differences."]


def test_a_difference_fishers_test_resolves_is_clear_though_the_intervals_overlap():
    # results/cpu's close_box L2 OOD: dp3 82 (69-90) against vgdp 60 (46-72), Fisher p = 0.027.
    report = report_of({("vgdp", "ood"): 60.0, ("dp3", "ood"): 82.0})
    assert where_vgdp_does_not_win(report) == [
        "- close_box L0 OOD: **dp3 82 %** ≥ vgdp 60 % (Fisher p = 0.027: a clear difference)"]


def test_a_clean_sheet_is_scoped_and_every_unresolved_lead_names_its_baseline():
    report = report_of({("vgdp", "iid"): 90.0, ("dp", "iid"): 86.0, ("vgdp", "ood"): 90.0, ("dp", "ood"): 84.0})
    assert where_vgdp_does_not_win(report) == ["- nowhere in this study: vgdp has the highest success in every cell."]
    assert where_vgdp_does_not_win(report, study_complete=False) == [
        "- nowhere in the cells measured so far: vgdp has the highest success in every cell."]
    assert unresolved_vgdp_leads(report) == [
        "- VGDP leads: vgdp over dp in close_box L0 IID (90 vs 86 %, p = 0.76); vgdp over dp in close_box L0 OOD "
        "(90 vs 84 %, p = 0.55), but at Fisher p ≥ 0.05 the episodes per cell do not resolve these differences."]


def test_a_tie_is_not_a_win_and_unresolved_losses_say_so():
    report = report_of({("vgdp", "iid"): 80.0, ("dp", "iid"): 80.0, ("vgdp", "ood"): 70.0, ("dp3", "ood"): 74.0})
    assert where_vgdp_does_not_win(report) == [
        "- close_box L0 IID: **dp 80 %** ≥ vgdp 80 % (Fisher p = 1.000: not resolved by these episodes)",
        "- close_box L0 OOD: **dp3 74 %** ≥ vgdp 70 % (Fisher p = 0.824: not resolved by these episodes)",
    ]
    assert unresolved_vgdp_leads(report) == []
    assert where_vgdp_does_not_win(report_of({("vgdp", "iid"): 50.0})) == [
        "- no other policy has been measured in a cell of VGDP's yet."]


def test_a_cell_on_noisy_depth_is_compared_with_vgdp_on_the_same_noise():
    # The VGDP row is found by its plain name though a noisy-depth run comes first; dp+realsense meets
    # vgdp+realsense, dp meets vgdp, and a noisy cell with no noisy VGDP beside it is compared with nothing.
    report = report_of({("vgdp+realsense", "iid"): 64.0, ("dp+realsense", "iid"): 70.0, ("vgdp", "iid"): 6.0,
                        ("dp", "iid"): 40.0, ("dp3+realsense", "ood"): 90.0})
    report["runs"] = [{"policy": "vgdp+realsense", "paper_row": "VGDP"}, {"policy": "vgdp", "paper_row": "VGDP"}]
    assert where_vgdp_does_not_win(report) == [
        "- close_box L0 IID: **dp 40 %** ≥ vgdp 6 % (Fisher p < 0.001: a clear difference)",
        "- close_box L0 IID: **dp+realsense 70 %** ≥ vgdp+realsense 64 % (Fisher p = 0.671: not resolved by these "
        "episodes)",
    ]


def test_only_the_marked_blocks_of_the_preset_are_rewritten(tmp_path):
    readme = tmp_path / "README.md"
    cpu, summary, other = begin_marker("cpu"), begin_marker("cpu", "summary"), begin_marker("other")
    text = (f"intro\n{cpu}\nold\n{end_marker('cpu')}\n{summary}\nold\n{end_marker('cpu', 'summary')}\n"
            f"{other}\nkept\n{end_marker('other')}\noutro\n")
    readme.write_text(text)
    assert marked_blocks(text, "cpu") == ["results", "summary"] and marked_blocks(text, "nope") == []
    update_readme(readme, {"results": f"{cpu}\nnew\n{end_marker('cpu')}",
                           "summary": f"{summary}\nshort\n{end_marker('cpu', 'summary')}"}, "cpu")
    assert readme.read_text() == text.replace("\nold\n", "\nnew\n", 1).replace("\nold\n", "\nshort\n", 1)
    readme.write_text("no markers\n")
    with pytest.raises(ValueError, match="must hold the line"):
        update_readme(readme, {"results": "x"}, "cpu")
    assert readme.read_text() == "no markers\n"
