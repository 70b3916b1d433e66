"""vgdp-study's training-seed axis and sub-grids: which runs a preset makes, in which order, where their results
live (seed 1000 where results always lived), and the shipped cpu_robustness preset."""

import pytest
from test_study_protocol import write_study

from lerobot_vgdp.study.preset import PresetError, Run, load_preset
from lerobot_vgdp.study.preset_study import PresetStudy
from lerobot_vgdp.study.training_log import checkpoint_commits, kept_wall_time


def make_protocol(tmp_path, **changes) -> PresetStudy:
    preset = load_preset(write_study(tmp_path, **changes))
    return PresetStudy(preset, tmp_path / "results", tmp_path / "work", threads=1)


def test_seeds_multiply_the_runs_and_only_other_seeds_get_a_folder_of_their_own(tmp_path):
    plain = make_protocol(tmp_path)
    assert {run.seed for run in plain.runs()} == {1000} and "seeds" not in plain.preset.to_json()["train"]
    seeded = make_protocol(tmp_path, train__seeds=[1000, 7])
    assert len(seeded.runs()) == 2 * len(plain.runs())
    base, other = Run("vgdp", "close_box", 0, seed=1000), Run("vgdp", "close_box", 0, seed=7)
    assert seeded.result_dir(base) == plain.result_dir(base) == tmp_path / "results/runs/vgdp/close_box/level0"
    assert seeded.result_dir(other) == seeded.result_dir(base) / "seed-7"
    assert seeded.run_work_dir(other) == tmp_path / "work/runs/vgdp/close_box/level0/seed-7"
    dataset = tmp_path / "dataset"
    assert "--seed=7" in seeded.train_command(other, dataset)
    assert "--seed=1000" in seeded.train_command(base, dataset)
    assert seeded.train_command(other, dataset).count(f"--dataset.root={dataset}") == 1  # seeds share the demos


def test_cells_make_the_grid_a_union_of_sub_grids_in_their_order(tmp_path):
    protocol = make_protocol(tmp_path, levels=[0, 2], depth_noise=["none", "realsense"], train__seeds=[1000, 1001],
                             cells=[{"levels": [2], "depth_noise": ["realsense"], "seeds": [1000]},
                                    {"policies": ["dp3"], "levels": [0, 2], "seeds": [1000, 1001]},
                                    {"policies": ["dp3"], "levels": [2], "depth_noise": ["realsense"]}])
    runs = protocol.runs()
    assert runs[:2] == [Run("vgdp", "close_box", 2, "realsense", 1000), Run("dp3", "close_box", 2, "realsense", 1000)]
    assert len(runs) == len(set(runs)) == 2 + 2 * 2 * 2 - 1  # repeated runs count once (the last cell adds none)
    assert Run("dp3", "close_box", 2, "realsense", 1001) in runs
    assert Run("vgdp", "close_box", 0, "none", 1000) not in runs


def test_a_cells_steps_train_its_runs_longer_and_no_run_gets_two_budgets(tmp_path):
    protocol = make_protocol(tmp_path, levels=[0, 2], cells=[{"levels": [0], "steps": 90}, {"levels": [2]}])
    short, long = Run("vgdp", "close_box", 2), Run("vgdp", "close_box", 0, steps=90)
    assert long in protocol.runs() and short in protocol.runs()
    dataset = tmp_path / "dataset"
    assert "--steps=90" in protocol.train_command(long, dataset)
    assert f"--steps={protocol.preset.train.steps}" in protocol.train_command(short, dataset)
    assert protocol.result_dir(long) == tmp_path / "results/runs/vgdp/close_box/level0"  # steps is no folder
    cells = protocol.preset.to_json()["cells"]
    assert cells[0]["steps"] == 90 and "steps" not in cells[1]  # study.json of cells without steps is unchanged
    same = make_protocol(tmp_path, cells=[{"steps": protocol.preset.train.steps}])
    assert all(run.steps is None for run in same.runs())
    clash = make_protocol(tmp_path, cells=[{"steps": 90}, {"policies": ["dp3"], "steps": 120}])
    with pytest.raises(PresetError, match=r"cells\[1\] trains dp3/close_box/L0/seed1000 for 120 steps, an earlier "
                                          r"cell for 90"):
        clash.runs()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"train__seeds": [1, 1]}, "'seeds' must list distinct non-negative integers"),
        ({"train__seeds": []}, "'seeds' must list distinct non-negative integers"),
        ({"cells": [{"policies": ["act"]}]}, "cells[0]: 'policies' must list distinct values of ['vgdp', 'dp3']"),
        ({"cells": [{"seeds": [5]}]}, "cells[0]: 'seeds' must list distinct values of [1000]"),
        ({"cells": [{"level": [0]}]}, "cells[0]: unknown key(s) ['level']"),
        ({"cells": [{"steps": 0}]}, "cells[0]: 'steps' must be a positive integer, got 0"),
    ],
)
def test_bad_seeds_and_cells_are_rejected_naming_the_key(tmp_path, changes, message):
    with pytest.raises(PresetError) as error:
        load_preset(write_study(tmp_path, **changes))
    assert message in str(error.value)


def test_the_robustness_preset_is_the_cpu_protocol_on_the_runs_issue_19_asks_for():
    cpu, robustness = load_preset("cpu"), load_preset("cpu_robustness")
    assert (robustness.demos, robustness.eval, robustness.reliance) == (cpu.demos, cpu.eval, cpu.reliance)
    assert robustness.train.steps == cpu.train.steps and robustness.train.args == cpu.train.args
    assert robustness.policies == cpu.policies
    runs = robustness.runs()
    four = set(cpu.policies)
    for task, level, noise in (("press_red_button", 0, "none"), ("press_red_button", 2, "none"),
                               ("close_box", 2, "realsense")):
        assert {r.policy for r in runs if (r.task, r.level, r.depth_noise) == (task, level, noise)} == four
    for noise in ("none", "realsense"):
        seeds = {(r.policy, r.seed) for r in runs if (r.task, r.level, r.depth_noise) == ("close_box", 2, noise)}
        three_seeds = {(policy, seed) for policy in ("vgdp", "dp3") for seed in (1000, 1001, 1002)}
        assert seeds == three_seeds | ({("dp", 1000), ("vgdp_no_dropout", 1000)} if noise == "realsense" else set())
    assert len(runs) == 22


def test_wall_time_keeps_only_the_steps_that_made_the_checkpoint():
    attempts = [
        {"start_step": 0, "last_step": 100, "wall_s": 50.0},  # killed before its first checkpoint: started over
        {"start_step": 0, "last_step": 800, "wall_s": 400.0},  # killed at 800, resumed from the checkpoint at 500
        {"start_step": 500, "last_step": 1500, "wall_s": 500.0},
    ]
    kept, discarded = kept_wall_time(attempts)
    assert kept == pytest.approx(250.0 + 500.0) and discarded == pytest.approx(50.0 + 150.0)


def test_the_checkpoints_commits_leave_out_an_attempt_a_restart_threw_away():
    attempts = [
        {"start_step": 0, "last_step": 50, "wall_s": 188.0, "commit": "old"},  # started over from scratch
        {"start_step": 0, "last_step": 725, "wall_s": 451.0, "commit": "new"},  # resumed from its step 500
        {"start_step": 500, "last_step": 1500, "wall_s": 423.0, "commit": None},
    ]
    assert checkpoint_commits(attempts) == ["new", "not recorded"]
    assert checkpoint_commits(attempts[:1]) == ["old"]  # a lone attempt counts even before its first logged step
