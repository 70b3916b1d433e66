"""A preset's baseline: another preset's cells reported beside its own, refused on another protocol."""

import json
from pathlib import Path

import pytest

from lerobot_vgdp.cli.study import main
from lerobot_vgdp.configs import PRESET_DIR
from lerobot_vgdp.study.layout import cell_dir
from lerobot_vgdp.study.preset import PresetError, load_preset
from lerobot_vgdp.study.readme import begin_marker, end_marker

PROTOCOL = {
    "tasks": ["press_red_button"], "splits": ["iid", "ood"], "device": "cpu",
    "demos": {"episodes": 40, "image_size": 64, "seed": 0},
    "train": {"steps": 1500, "batch_size": 32, "seed": 1000, "args": ["--policy.num_points=512"]},
    "eval": {"episodes": 50, "seed": 1000000},
}
VGDP = {"config": str(PRESET_DIR.parent / "vgdp_cpu.json")}


def write_preset(folder: Path, name: str, **content) -> Path:
    path = folder / f"{name}.json"
    path.write_text(json.dumps({"name": name, **PROTOCOL, **content}))
    return path


def write_cell(results: Path, policy: str, level: int, split: str, successes: int) -> None:
    folder = cell_dir(results / "runs", policy, "press_red_button", level, split)
    folder.mkdir(parents=True)
    (folder / "eval_info.json").write_text(json.dumps({"overall": {"pc_success": 2.0 * successes, "n_episodes": 50}}))


@pytest.fixture
def studies(tmp_path):
    """A finished base study (vgdp and dp at L0 and L2) and a control study of one variant at L0."""
    base = write_preset(tmp_path, "base", levels=[0, 2], train={**PROTOCOL["train"], "seeds": [1000, 1001]},
                        policies={"vgdp": VGDP, "dp": {"config": str(PRESET_DIR.parent / "dp_rgb_cpu.json")}})
    results = tmp_path / "results"
    (results / "base").mkdir(parents=True)
    (results / "base" / "study.json").write_text(json.dumps(load_preset(base).to_json()))
    for policy, level, split, successes in (("vgdp", 0, "iid", 3), ("vgdp", 0, "ood", 0), ("vgdp", 2, "iid", 4),
                                            ("dp", 0, "iid", 20)):
        write_cell(results / "base", policy, level, split, successes)
    control = write_preset(tmp_path, "control", levels=[0],
                           policies={"vgdp_changed": {**VGDP, "args": ["--policy.modality_dropout_p=0.1"]}},
                           baseline={"preset": "base", "policies": ["vgdp"]})
    write_cell(results / "control", "vgdp_changed", 0, "iid", 16)
    write_cell(results / "control", "vgdp_changed", 0, "ood", 1)
    for study, policy, hours in (("base", "vgdp", 2.0), ("control", "vgdp_changed", 1.0)):
        run = cell_dir(results / study / "runs", policy, "press_red_button", 0, "iid").parent
        (run / "train.json").write_text(json.dumps({"steps": 1500, "wall_s": hours * 3600, "seed": 1000}))
    return control, results


def report_of(control: Path, results: Path) -> dict:
    main(["--report-only", "--preset", str(control), "--output-dir", str(results / "control")])
    return json.loads((results / "control" / "report.json").read_text())


def test_the_baselines_cells_on_this_grid_are_reported_and_tested_against_the_new_ones(studies):
    report = report_of(*studies)
    assert {(c["policy"], c["level"], c["split"]) for c in report["cells"]} == {
        ("vgdp", 0, "iid"), ("vgdp", 0, "ood"), ("vgdp_changed", 0, "iid"), ("vgdp_changed", 0, "ood")}
    iid = next(t for t in report["comparisons"] if t["split"] == "iid")
    assert iid["policies"] == ["vgdp", "vgdp_changed"] and iid["success"] == [6.0, 32.0]
    assert iid["p_fisher"] < 0.01  # 3 of 50 against 16 of 50
    assert report["baseline"] == {"preset": "base", "policies": ["vgdp"]}
    assert "**Baseline**: `vgdp` are cells of the `base` study" in (studies[1] / "control" / "report.md").read_text()


def test_the_results_page_counts_only_this_studys_own_training_hours(studies):
    control, results = studies
    page = results / "results.md"
    page.write_text(f"{begin_marker('control')}\n{end_marker('control')}\n")
    main(["--report-only", "--preset", str(control), "--output-dir", str(results / "control"), "--readme", str(page)])
    text = page.read_text()
    assert "1.0 wall-clock hours of training in all" in text and "**Baseline**: `vgdp`" in text


def test_a_baseline_on_another_protocol_or_budget_is_refused_naming_the_setting_and_both_values(studies):
    control, results = studies
    study_file = results / "base" / "study.json"
    study = json.loads(study_file.read_text())
    study["eval"]["episodes"] = 20
    study_file.write_text(json.dumps(study))
    there_and_here = r"'eval' is \{'episodes': 20, [^}]*\} there and \{'episodes': 50, [^}]*\} here"
    with pytest.raises(SystemExit, match=there_and_here):
        report_of(control, results)
    study_file.write_text(json.dumps(load_preset(control.parent / "base.json").to_json()))
    train_file = cell_dir(results / "base" / "runs", "vgdp", "press_red_button", 0, "iid").parent / "train.json"
    train_file.write_text(json.dumps({"steps": 3000, "wall_s": 1.0, "seed": 1000}))  # a cell with its own budget
    with pytest.raises(SystemExit, match="vgdp/press_red_button/L0 trained 3000 steps, this study's cell 1500"):
        report_of(control, results)
    study_file.unlink()
    with pytest.raises(SystemExit, match="Baseline 'base' of study control: no .*study.json"):
        report_of(control, results)


def test_a_control_trained_longer_stands_beside_its_baseline_at_the_shared_budget(studies):
    control, results = studies
    longer = {"cells": [{"policies": ["vgdp_changed"], "steps": 3000}]}
    control.write_text(json.dumps({**json.loads(control.read_text()), **longer}))
    assert {"vgdp", "vgdp_changed"} <= {c["policy"] for c in report_of(control, results)["cells"]}
    train_file = cell_dir(results / "base" / "runs", "vgdp", "press_red_button", 0, "iid").parent / "train.json"
    train_file.write_text(json.dumps({"steps": 3000, "wall_s": 1.0, "seed": 1000}))  # this study's other budget
    assert "vgdp" in {c["policy"] for c in report_of(control, results)["cells"]}
    train_file.write_text(json.dumps({"steps": 2000, "wall_s": 1.0, "seed": 1000}))
    with pytest.raises(SystemExit, match="vgdp/press_red_button/L0 trained 2000 steps, this study's cell 1500 or 3000"):
        report_of(control, results)


def test_a_baseline_trains_nothing_so_it_leaves_study_json_unchanged(studies):
    control, _ = studies
    preset = load_preset(control)
    assert preset.baseline.preset == "base" and "baseline" not in preset.to_json()
    assert load_preset("cpu_colour_controls").baseline.policies == ("vgdp", "vgdp_no_dropout")


@pytest.mark.parametrize("baseline, message", [
    ({"preset": "control", "policies": ["vgdp"]}, "another preset than 'control'"),
    ({"preset": "base", "policies": ["vgdp_changed"]}, "would name both"),
    ({"preset": "base", "policies": []}, "'policies' must list"),
    ({"preset": "base"}, "missing key 'policies'"),
    ({"preset": "base", "policies": ["vgdp"], "seeds": [1]}, "unknown key"),
])
def test_bad_baselines_are_rejected_naming_the_key(tmp_path, baseline, message):
    path = write_preset(tmp_path, "control", levels=[0], policies={"vgdp_changed": VGDP}, baseline=baseline)
    with pytest.raises(PresetError, match=message):
        load_preset(path)
