"""Seeds pooled per cell with each seed's value and spread, and Fisher's exact test, against known answers; the
report reads seed folders and shows both."""

import json
from pathlib import Path

import pytest

from lerobot_vgdp.study.comparisons import fisher_exact_p, pairwise_tests, pool_seeds, sign_flip_p, welch_p
from lerobot_vgdp.study.report import CellResult, build_report, load_results, load_runs
from lerobot_vgdp.study.report_markdown import report_markdown

RESULTS = Path(__file__).resolve().parents[1] / "results"


@pytest.mark.parametrize(("table", "p"), [
    ((3, 4, 1, 4), 0.485714),  # Fisher's tea-tasting table [[3, 1], [1, 3]]
    ((1, 12, 9, 12), 0.0027594),  # Wikipedia's dieting example: 1 of 12 men, 9 of 12 women
    ((45, 50, 45, 50), 1.0),
])
def test_fisher_exact_matches_known_answers(table, p):
    assert fisher_exact_p(*table) == pytest.approx(p, rel=1e-4)
    a_successes, a_episodes, b_successes, b_episodes = table
    assert fisher_exact_p(b_successes, b_episodes, a_successes, a_episodes) == pytest.approx(p, rel=1e-4)


def test_seeds_are_pooled_with_each_seeds_value_and_their_spread():
    cells = [CellResult("vgdp", "close_box", 2, "iid", value, 50, seed)
             for value, seed in ((80.0, None), (90.0, 1001), (70.0, 1002))]
    pooled, rows = pool_seeds([*cells, CellResult("dp3", "close_box", 2, "iid", 100.0, 50)], base_seed=1000)
    vgdp = next(cell for cell in pooled if cell.policy == "vgdp")
    assert (vgdp.pc_success, vgdp.n_episodes, vgdp.seed) == (80.0, 150, None)
    assert rows == [{"policy": "vgdp", "task": "close_box", "level": 2, "split": "iid",
                     "per_seed": {"1000": 80.0, "1001": 90.0, "1002": 70.0}, "mean": 80.0,
                     "std": pytest.approx(8.165, abs=1e-3), "min": 70.0, "max": 90.0, "episodes_per_seed": [50]}]
    test = pairwise_tests(pooled)[0]
    assert test["policies"] == ["dp3", "vgdp"] and test["episodes"] == [50, 150]
    assert test["p_fisher"] == pytest.approx(fisher_exact_p(50, 50, 120, 150))


def test_noisy_and_noise_free_policies_are_not_compared_with_each_other():
    policies = ("vgdp", "dp3+realsense", "vgdp+realsense")
    pooled = [CellResult(policy, "close_box", 2, "ood", 50.0, 50) for policy in policies]
    assert [t["policies"] for t in pairwise_tests(pooled)] == [["dp3+realsense", "vgdp+realsense"]]


def test_the_report_reads_seed_folders_pools_them_and_tables_each_seed(tmp_path):
    runs = tmp_path / "runs"
    cells = (("vgdp/close_box/level2", 80.0, 1000), ("vgdp/close_box/level2/seed-1001", 60.0, 1001),
             ("dp3/close_box/level2", 90.0, 1000))
    for folder, success, seed in cells:
        (runs / folder / "iid").mkdir(parents=True)
        (runs / folder / "iid" / "eval_info.json").write_text(
            json.dumps({"overall": {"pc_success": success, "n_episodes": 50}}))
        (runs / folder / "train.json").write_text(json.dumps({"run_id": folder, "seed": seed}))
    results, records = load_results(runs), load_runs(runs)
    assert sorted((r.policy, r.seed or 0) for r in results) == [("dp3", 0), ("vgdp", 0), ("vgdp", 1001)]
    assert sorted(r.key for r in records) == ["dp3/close_box/L2", "vgdp/close_box/L2", "vgdp/close_box/L2/seed1001"]
    report = build_report(results, records)
    assert {c["policy"]: c["pc_success"] for c in report["cells"]} == {"vgdp": 70.0, "dp3": 90.0}
    assert report["seeds"][0]["per_seed"] == {"1000": 80.0, "1001": 60.0}
    markdown = report_markdown(report)
    assert "| vgdp | close_box | L2 IID | 80.0 | 60.0 | 70.0 | 10.0 | 20 |" in markdown
    assert "dp3 90 vs vgdp 70" in markdown


def test_code_marks_name_commits_missing_from_the_repository_dirty_trees_and_differing_src():
    import subprocess

    from lerobot_vgdp.study.provenance import REPOSITORY, code_marks

    def git(*args):
        return subprocess.run(["git", "-C", str(REPOSITORY), *args], capture_output=True, text=True)

    head = git("rev-parse", "HEAD").stdout.strip()
    # The parent of the newest commit that changed src/ is the nearest commit whose src/ differs from HEAD's.
    last_src_change = git("rev-list", "--max-count=1", "HEAD", "--", "src").stdout.strip()
    older = git("rev-parse", "--verify", "--quiet", f"{last_src_change}~1").stdout.strip() if last_src_change else ""
    if not head or not older:
        pytest.skip("needs a git checkout with history")
    missing = "0123456789abcdef0123456789abcdef01234567"
    marks = code_marks([
        {"key": "clean", "commits": [head], "eval_commits": [head]},
        {"key": "missing", "commits": [missing], "eval_commits": [head]},
        {"key": "dirty", "commits": [f"{head}+dirty"], "eval_commits": [head]},
        {"key": "differs", "commits": [older], "eval_commits": [head]},
        {"key": "unrecorded", "commits": ["not recorded"], "eval_commits": [head]},
    ])
    assert "clean" not in marks
    assert marks["missing"] == [f"{missing[:12]} is not in the repository"]
    assert marks["dirty"] == [f"{head[:12]} with uncommitted changes"]
    assert marks["differs"] == ["its training and evaluation ran on different src/"]
    assert marks["unrecorded"] == ["a commit was not recorded"]


@pytest.mark.parametrize(("differences", "p"), [
    ([1] * 10, 2 / 2**10),  # ten discordant scenes, all one side's: exact McNemar
    ([1] * 10 + [0] * 40, 2 / 2**10),  # concordant scenes carry no information
    ([1, -1], 1.0),
    ([2, 1], 0.5),  # sign patterns sum to ±3, ±1: two of four are as far from 0 as 3
    ([1] * 6 + [-1] * 2, 0.2890625),  # McNemar 6 vs 2: 2 · P(Binomial(8, ½) ≥ 6) = 2 · 37 / 256
])
def test_the_scene_sign_flip_test_matches_known_answers(differences, p):
    assert sign_flip_p(differences) == pytest.approx(p, rel=1e-12)


def test_welch_on_the_seed_rates_matches_scipy_and_handles_spreads_of_zero():
    # results/cpu_robustness close_box L2 IID, DP3's three seeds against VGDP's; scipy.stats.ttest_ind(equal_var=False)
    assert welch_p([96.0, 94.0, 100.0], [90.0, 92.0, 86.0]) == pytest.approx(0.0423945, rel=1e-5)
    assert welch_p([32.0, 32.0, 32.0], [24.0, 28.0, 22.0]) == pytest.approx(0.0532707, rel=1e-5)
    assert welch_p([10.0, 10.0], [10.0, 10.0]) == 1.0 and welch_p([10.0, 10.0], [20.0, 20.0]) == 0.0


def test_the_committed_three_seed_cells_are_compared_by_scene_and_by_seed():
    """The issue's case: DP3 against VGDP on clean close_box L2 IID, three seeds each on the same 50 scenes — pooled
    Fisher said p = 0.022; the scene test and Welch on the seeds say 0.038 and 0.042, so the verdict holds, on the
    larger p."""
    results = [r for r in load_results(RESULTS / "cpu_robustness" / "runs")
               if (r.task, r.level, r.split) == ("close_box", 2, "iid") and r.policy in ("dp3", "vgdp")]
    assert len(results) == 6 and all(len(r.outcomes) == 50 and r.eval_seed == 1000000 for r in results)
    (test,) = pairwise_tests(results)
    assert test["seeds"] == [3, 3] and "p_fisher" not in test
    assert test["p_scene"] == pytest.approx(0.0381, abs=5e-4) and test["p_seeds"] == pytest.approx(0.0424, abs=5e-4)
    assert test["p"] == test["p_seeds"] and test["verdict"] == "clear"
    one_seed = pairwise_tests([r for r in results if r.seed is None])[0]  # seed 1000 alone: 96 against 90
    assert one_seed["seeds"] == [1, 1] and "p_seeds" not in one_seed and one_seed["verdict"] == "unresolved"


def test_code_states_group_runs_by_the_src_tree_of_their_commits():
    import subprocess

    from lerobot_vgdp.study.provenance import REPOSITORY, code_states

    def git(*args):
        return subprocess.run(["git", "-C", str(REPOSITORY), *args], capture_output=True, text=True).stdout.strip()

    head = git("rev-parse", "HEAD")
    last_src_change = git("rev-list", "--max-count=1", "HEAD", "--", "src")  # same src/ as HEAD
    older = git("rev-parse", "--verify", "--quiet", f"{last_src_change}~1") if last_src_change else ""
    if not head or not older:
        pytest.skip("needs a git checkout with history")
    states = code_states([{"key": "a", "commits": [head], "eval_commits": [last_src_change]},
                          {"key": "b", "commits": [f"{older}+dirty"], "eval_commits": ["not recorded"]},
                          {"key": "c", "commits": ["0" * 40], "eval_commits": [head]}])
    assert [state["runs"] for state in states] == [["a", "c"], ["b"]]
    assert states[0]["commits"] == sorted({head[:12], last_src_change[:12]}) and states[1]["commits"] == [older[:12]]
    assert len(code_states([{"key": "a", "commits": [head], "eval_commits": [last_src_change]}])) == 1
