"""Seeds pooled per cell with each seed's value and spread, and Fisher's exact test, against known answers; the
report reads seed folders and shows both."""

import json

import pytest

from lerobot_vgdp.study.comparisons import fisher_exact_p, pairwise_tests, pool_seeds
from lerobot_vgdp.study.report import CellResult, build_report, load_results, load_runs
from lerobot_vgdp.study.report_markdown import report_markdown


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
