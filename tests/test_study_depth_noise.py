"""vgdp-study's depth-noise axis: the preset field, the commands of a noisy run, and a layout in which noise-free
results stay exactly where they were."""

import json

import pytest
from test_study_protocol import write_study

from lerobot_vgdp.study import demonstrations as demonstrations_module
from lerobot_vgdp.study.preset import PresetError, load_preset
from lerobot_vgdp.study.preset_study import PresetStudy, Run
from lerobot_vgdp.study.report import load_results, load_runs


def make_protocol(tmp_path, **changes) -> PresetStudy:
    preset = load_preset(write_study(tmp_path, **changes))
    return PresetStudy(preset, tmp_path / "results", tmp_path / "work", threads=1)


def test_depth_noise_multiplies_the_runs_and_is_absent_from_a_noise_free_study_record(tmp_path):
    plain = make_protocol(tmp_path)
    assert plain.preset.depth_noise == ("none",) and "depth_noise" not in plain.preset.to_json()
    # an explicit ["none"] is the same study as one from before the axis existed
    assert make_protocol(tmp_path, depth_noise=["none"]).preset.to_json() == plain.preset.to_json()
    noisy = make_protocol(tmp_path, depth_noise=["none", "realsense"])
    assert noisy.preset.to_json()["depth_noise"] == ["none", "realsense"]
    assert len(noisy.runs()) == 2 * len(plain.runs())
    assert {run.depth_noise for run in noisy.runs()} == {"none", "realsense"}


@pytest.mark.parametrize("value", [["kinect"], ["none", "none"], [], "realsense"])
def test_bad_depth_noise_is_rejected_naming_the_key(tmp_path, value):
    with pytest.raises(PresetError, match="'depth_noise' must"):
        load_preset(write_study(tmp_path, depth_noise=value))


def test_noise_free_layout_and_commands_are_unchanged_and_noisy_runs_get_one_more_folder(tmp_path):
    protocol = make_protocol(tmp_path, depth_noise=["none", "realsense"])
    plain, noisy = Run("vgdp", "close_box", 0), Run("vgdp", "close_box", 0, "realsense")
    assert protocol.result_dir(plain) == tmp_path / "results" / "runs" / "vgdp" / "close_box" / "level0"
    assert protocol.result_dir(noisy) == protocol.result_dir(plain) / "depth_noise-realsense"
    assert protocol.run_work_dir(noisy) == tmp_path / "work/runs/vgdp/close_box/level0/depth_noise-realsense"
    assert protocol.demos.path("close_box", 0, "train") == tmp_path / "work/demos/close_box/level0/train"
    assert protocol.demos.path("close_box", 0, "train", "realsense") == (
        tmp_path / "work/demos/close_box/level0/depth_noise-realsense/train")
    assert protocol.expected_results(noisy)[1] == protocol.result_dir(noisy) / "iid" / "eval_info.json"
    dataset = tmp_path / "dataset"
    for command in (protocol.eval_command(plain, "iid", tmp_path), protocol.train_command(plain, dataset)):
        assert not [arg for arg in command if "depth_noise" in arg or "realsense" in arg]
    assert "--env.depth_noise=realsense" in protocol.eval_command(noisy, "ood", tmp_path)
    train = protocol.train_command(noisy, dataset)
    assert "--env.depth_noise=realsense" in train
    assert "--dataset.repo_id=local/vgdp_study_close_box_l0_train_realsense" in train


def test_noisy_demonstrations_are_generated_with_the_noise(tmp_path, monkeypatch):
    protocol = make_protocol(tmp_path, depth_noise=["realsense"])
    commands = []
    monkeypatch.setattr(demonstrations_module, "run_logged", lambda command, *args, **kwargs: commands.append(command))
    root = protocol.demos.ensure("close_box", 0, "train", "realsense")
    protocol.demos.ensure("close_box", 0, "heldout")
    assert root == protocol.demos.path("close_box", 0, "train", "realsense")
    assert "--depth-noise=realsense" in commands[0] and f"--root={root}" in commands[0]
    assert not [arg for arg in commands[1] if "noise" in arg]


def test_report_reads_noisy_cells_as_their_own_rows_beside_the_noise_free_ones(tmp_path):
    runs = tmp_path / "runs"
    for folder, success in (("vgdp/close_box/level0", 80.0), ("vgdp/close_box/level0/depth_noise-realsense", 40.0)):
        (runs / folder / "iid").mkdir(parents=True)
        overall = {"overall": {"pc_success": success, "n_episodes": 10}}
        (runs / folder / "iid" / "eval_info.json").write_text(json.dumps(overall))
        (runs / folder / "train.json").write_text(json.dumps({"run_id": folder}))
    cells = {(cell.policy, cell.level, cell.split): cell.pc_success for cell in load_results(runs)}
    assert cells == {("vgdp", 0, "iid"): 80.0, ("vgdp+realsense", 0, "iid"): 40.0}
    assert {(record.policy, record.train["run_id"]) for record in load_runs(runs)} == {
        ("vgdp", "vgdp/close_box/level0"), ("vgdp+realsense", "vgdp/close_box/level0/depth_noise-realsense")}


def test_shipped_noisy_preset_is_the_cpu_study_with_realsense_depth():
    cpu, noisy = load_preset("cpu"), load_preset("cpu_depth_noise")
    assert noisy.depth_noise == ("realsense",)
    assert (noisy.tasks, noisy.levels, noisy.splits, noisy.train, noisy.eval) == (
        cpu.tasks, cpu.levels, cpu.splits, cpu.train, cpu.eval)
    assert noisy.policies == cpu.policies and noisy.demos == cpu.demos
