"""The report's plots stay readable however many runs a study has: one legend entry per policy (not per run, seed
or step), a panel per task × level, and run labels that do not overlap."""

import matplotlib.pyplot as plt
import pytest

from lerobot_vgdp.study.figures import (
    curve_figure,
    loss_figure,
    reliance_figure,
    reliance_over_training_figure,
    success_figure,
)

POLICIES = ("vgdp", "dp", "dp3", "vgdp_no_dropout")
CELLS = [("close_box", 2, "none"), ("close_box", 2, "realsense"), ("press_red_button", 0, "none"),
         ("press_red_button", 2, "none")]


def label(policy: str, noise: str) -> str:
    return policy if noise == "none" else f"{policy}+{noise}"


def many_runs() -> list[dict]:
    """Four policies × four cells × three seeds: 48 runs, as cpu_robustness has 22."""
    start = {"vision": 0.05, "noise": 0.4, "demonstrated": 0.3}
    reliance = {"rgb": 0.03, "geometry": 0.02, "vision": 0.04, "state": 0.3, "noise": 0.2}
    return [{"key": f"{label(policy, noise)}/{task}/L{level}/seed{seed}", "policy": label(policy, noise),
             "task": task, "level": level, "seed": None if seed == 1000 else seed, "reliance": reliance,
             "reliance_over_training": [{"step": step, "at_episode_start": start} for step in (500, 1000, 1500)]}
            for policy in POLICIES for task, level, noise in CELLS for seed in (1000, 1001, 1002)]


def legend_entries(figure) -> int:
    return sum(len(legend.get_texts()) for legend in [*figure.legends, *(a.get_legend() for a in figure.axes)]
               if legend is not None)


def test_loss_and_reliance_over_training_have_one_legend_entry_per_policy_and_a_panel_per_cell():
    report = {"runs": many_runs()}
    records = {run["key"]: {"loss_curve": [{"step": 25, "loss": 1.0}, {"step": 50, "loss": 0.5}]}
               for run in report["runs"]}
    for figure in (loss_figure(report, records), reliance_over_training_figure(report)):
        assert legend_entries(figure) == len(POLICIES)
        assert len([axis for axis in figure.axes if axis.get_visible()]) == len(CELLS)
        plt.close(figure)


def test_the_learning_curve_plot_has_a_panel_per_cell_and_split_and_a_legend_entry_per_policy():
    points = [{"step": step, "pc_success": 40.0, "n_episodes": 50} for step in (1500, 3000, 6000, 12000)]
    curves = {"cells": [{"policy": policy, "task": "press_red_button", "level": 0, "split": split,
                         "points": points} for policy in POLICIES for split in ("iid", "ood")]}
    figure = curve_figure({"curves": curves})
    assert legend_entries(figure) == len(POLICIES)
    assert sorted(axis.get_title() for axis in figure.axes) == ["press_red_button L0 IID", "press_red_button L0 OOD"]
    plt.close(figure)
    assert curve_figure({}) is None


def test_run_labels_of_the_reliance_plot_do_not_overlap():
    figure = reliance_figure({"runs": many_runs()})
    figure.canvas.draw()
    boxes = [text.get_window_extent() for text in figure.axes[0].get_yticklabels()]
    assert len(boxes) == 48
    assert not any(a.overlaps(b) for index, a in enumerate(boxes) for b in boxes[index + 1:])
    plt.close(figure)


@pytest.mark.parametrize("noises", [("none",), ("none", "realsense")])
def test_the_success_plot_names_each_policy_once(noises):
    cells = [{"policy": label(policy, noise), "task": "close_box", "level": 2, "split": "iid", "pc_success": 50.0,
              "n_episodes": 50} for policy in POLICIES for noise in noises]
    report = {"tasks": ["close_box"], "levels": [2], "splits": ["iid"], "cells": cells,
              "policies": {cell["policy"]: {} for cell in cells}}
    figure = success_figure(report)
    assert legend_entries(figure) == len(cells)
    plt.close(figure)


def test_success_panels_of_one_column_each_keep_their_labels_off_their_neighbours():
    """cpu_metaworld's shape: four tasks, one level × split each; a panel's ticks, label and title stay in its own
    space."""
    tasks = ["assembly-v3", "box-close-v3", "stick-push-v3", "handle-pull-side-v3"]
    cells = [{"policy": policy, "task": task, "level": 0, "split": "iid", "pc_success": 50.0, "n_episodes": 50}
             for policy in POLICIES[:3] for task in tasks if (policy, task) != ("dp", "assembly-v3")]
    report = {"tasks": tasks, "levels": [0], "splits": ["iid"], "cells": cells,
              "policies": {policy: {} for policy in POLICIES[:3]}}
    figure = success_figure(report)
    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    for index, axis in enumerate(figure.axes):
        for neighbour in figure.axes[index + 1:]:
            assert not axis.get_tightbbox(renderer).overlaps(neighbour.get_window_extent())
            assert not neighbour.get_tightbbox(renderer).overlaps(axis.get_window_extent())
    assert legend_entries(figure) == 3
    plt.close(figure)


def test_success_panels_show_every_column_whichever_a_task_has_measured():
    """cpu_curves' shape: close_box measured at L2 only, press_red_button at L0 only; each panel spans all four
    level × split columns, so a tick label never sits on a panel's edge and the columns line up across panels."""
    cells = [{"policy": "vgdp", "task": task, "level": level, "split": split, "pc_success": 50.0, "n_episodes": 50}
             for task, level in (("close_box", 2), ("press_red_button", 0)) for split in ("iid", "ood")]
    report = {"tasks": ["close_box", "press_red_button"], "levels": [0, 2], "splits": ["iid", "ood"], "cells": cells,
              "policies": {"vgdp": {}}}
    figure = success_figure(report)
    assert [axis.get_xlim() for axis in figure.axes] == [(-0.5, 3.5)] * 2
    plt.close(figure)
