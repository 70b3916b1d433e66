"""The README results section: where VGDP does not win and where it leads, each with the test that fits how the
cells were run (``study/comparisons.py``), and the marked block."""

import pytest

from lerobot_vgdp.study.comparisons import pairwise_tests
from lerobot_vgdp.study.readme import (
    begin_marker,
    end_marker,
    marked_blocks,
    update_readme,
    vgdp_leads,
    where_vgdp_does_not_win,
)
from lerobot_vgdp.study.report import CellResult


def report_of(successes: dict[tuple[str, str], float], episodes: int = 50, same_scenes: bool = False) -> dict:
    """A report with one close_box L0 cell per (policy, split), one seed each; with ``same_scenes`` every cell was
    evaluated on the same scenes, its successes on the first episodes."""
    cells = [CellResult(policy, "close_box", 0, split, success, episodes,
                        outcomes=tuple(int(i < success * episodes / 100) for i in range(episodes)) if same_scenes
                        else (), eval_seed=1000000 if same_scenes else None)
             for (policy, split), success in successes.items()]
    return {"comparisons": pairwise_tests(cells), "runs": [{"policy": "vgdp", "paper_row": "VGDP"}]}


def test_losses_and_leads_are_told_apart_each_with_its_test_and_seeds():
    report = report_of({("vgdp", "iid"): 90.0, ("dp", "iid"): 86.0, ("vgdp", "ood"): 40.0, ("dp", "ood"): 96.0,
                        ("dp3", "iid"): 20.0})
    assert where_vgdp_does_not_win(report) == [
        "- close_box L0 OOD: **dp 96 %** ≥ vgdp 40 % (1 vs 1 seed, Fisher, independent scenes: p < 0.001, clear for "
        "these checkpoints, but one side has one training seed)"]
    assert vgdp_leads(report) == [
        "- close_box L0 IID: **vgdp 90 %** > dp 86 % (1 vs 1 seed, Fisher, independent scenes: p = 0.760, not "
        "resolved by these episodes)",
        "- close_box L0 IID: **vgdp 90 %** > dp3 20 % (1 vs 1 seed, Fisher, independent scenes: p < 0.001, clear for "
        "these checkpoints, but one side has one training seed)"]


def test_cells_on_the_same_scenes_are_compared_scene_by_scene():
    # vgdp succeeds on scenes 0-29, dp on 0-19: 10 discordant scenes, all vgdp's — exact McNemar p = 2 / 2**10.
    report = report_of({("vgdp", "iid"): 60.0, ("dp", "iid"): 40.0}, same_scenes=True)
    assert vgdp_leads(report) == [
        "- close_box L0 IID: **vgdp 60 %** > dp 40 % (1 vs 1 seed, paired by scene: p = 0.002, clear for these "
        "checkpoints, but one side has one training seed)"]
    assert report["comparisons"][0]["p_scene"] == pytest.approx(2 / 2**10)


def test_a_clean_sheet_is_scoped_and_a_tie_is_not_a_win():
    report = report_of({("vgdp", "iid"): 90.0, ("dp", "iid"): 86.0})
    assert where_vgdp_does_not_win(report) == ["- nowhere in this study: vgdp has the highest success in every cell."]
    assert where_vgdp_does_not_win(report, study_complete=False) == [
        "- nowhere in the cells measured so far: vgdp has the highest success in every cell."]
    tie = report_of({("vgdp", "iid"): 80.0, ("dp", "iid"): 80.0})
    assert where_vgdp_does_not_win(tie) == [
        "- close_box L0 IID: **dp 80 %** ≥ vgdp 80 % (1 vs 1 seed, Fisher, independent scenes: p = 1.000, not "
        "resolved by these episodes)"]
    assert vgdp_leads(tie) == []
    assert where_vgdp_does_not_win(report_of({("vgdp", "iid"): 50.0})) == [
        "- no other policy has been measured in a cell of VGDP's yet."]


def test_a_cell_on_noisy_depth_is_compared_with_vgdp_on_the_same_noise():
    # The VGDP row is found by its plain name though a noisy-depth run comes first; dp+realsense meets
    # vgdp+realsense, dp meets vgdp, and a noisy cell with no noisy VGDP beside it is compared with nothing.
    report = report_of({("vgdp+realsense", "iid"): 64.0, ("dp+realsense", "iid"): 70.0, ("vgdp", "iid"): 6.0,
                        ("dp", "iid"): 40.0, ("dp3+realsense", "ood"): 90.0})
    report["runs"] = [{"policy": "vgdp+realsense", "paper_row": "VGDP"}, {"policy": "vgdp", "paper_row": "VGDP"}]
    assert [line.split(" (")[0] for line in where_vgdp_does_not_win(report)] == [
        "- close_box L0 IID: **dp 40 %** ≥ vgdp 6 %", "- close_box L0 IID: **dp+realsense 70 %** ≥ vgdp+realsense 64 %"]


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
