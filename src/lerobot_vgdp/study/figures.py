"""The study report's plots (matplotlib, PNG): success per policy, Fig. 1, training loss, modality reliance (of
the final checkpoints, and over training).

Each function draws from the report dict (and, for the loss curves, the runs' ``train.json`` records) and
writes one PNG atomically; it returns the path, or None when the study has nothing to draw for it yet.
"""

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: never open a window

import matplotlib.pyplot as plt  # noqa: E402

from lerobot_vgdp.geometry.atomic_io import write_bytes_atomically  # noqa: E402
from lerobot_vgdp.study.markdown import wilson_interval  # noqa: E402

PLOTS_DIR = "plots"
BRANCH_COLORS = {"rgb": "tab:red", "geometry": "tab:blue", "vision": "tab:purple", "state": "tab:gray"}


def _save(figure: plt.Figure, path: Path) -> Path:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
    plt.close(figure)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomically(path, buffer.getvalue())
    return path


def success_plot(report: dict, path: Path) -> Path:
    """Grouped bars: success per policy at each level × split with 95 % Wilson intervals, one panel per task."""
    tasks, columns = report["tasks"], [(lv, s) for lv in report["levels"] for s in report["splits"]]
    cells = {(c["policy"], c["task"], c["level"], c["split"]): c for c in report["cells"]}
    policies = list(report["policies"])
    figure, axes = plt.subplots(1, len(tasks), figsize=(1.2 + 1.3 * len(columns) * len(tasks), 3.2), squeeze=False)
    width = 0.8 / len(policies)
    for axis, task in zip(axes[0], tasks, strict=True):
        for index, policy in enumerate(policies):
            found = [cells.get((policy, task, level, split)) for level, split in columns]
            values = [float("nan") if c is None else c["pc_success"] for c in found]
            intervals = [(v, v) if c is None else wilson_interval(c["pc_success"], c["n_episodes"])
                         for v, c in zip(values, found, strict=True)]
            errors = [[v - low for v, (low, _) in zip(values, intervals, strict=True)],
                      [high - v for v, (_, high) in zip(values, intervals, strict=True)]]
            positions = [column + (index - (len(policies) - 1) / 2) * width for column in range(len(columns))]
            axis.bar(positions, values, width, yerr=errors, capsize=2, label=policy)
        axis.set_xticks(range(len(columns)), [f"L{level} {split.upper()}" for level, split in columns])
        axis.set_ylim(0, 100)
        axis.set_title(task)
        axis.set_ylabel("success (%)")
    axes[0][-1].legend(fontsize="small", loc="upper right")
    return _save(figure, path)


def fig1_plot(report: dict, path: Path) -> Path | None:
    """Paper Fig. 1: mean success at the highest level (x) against its IID−OOD gap (y), one point per policy."""
    points = report.get("fig1", {}).get("points")
    if not points:
        return None
    figure, axis = plt.subplots(figsize=(4.2, 3.4))
    for policy, point in points.items():
        axis.scatter(point["mean_success"], point["iid_ood_gap"], s=40)
        axis.annotate(policy, (point["mean_success"], point["iid_ood_gap"]), textcoords="offset points",
                      xytext=(4, 4), fontsize="small")
    axis.axhline(0, color="black", linewidth=0.5)
    axis.set_xlim(-2, 102)
    axis.set_xlabel(f"L{report['fig1']['level']} success, mean of IID and OOD (%)")
    axis.set_ylabel("IID − OOD success gap (pp)")
    axis.set_title("better: right and low")
    return _save(figure, path)


def loss_plot(train_records: dict[str, dict], path: Path) -> Path | None:
    """Training loss against step, one line per run (``policy/task/L<level>`` → train.json content)."""
    curves = {name: record["loss_curve"] for name, record in train_records.items() if record.get("loss_curve")}
    if not curves:
        return None
    figure, axis = plt.subplots(figsize=(5.5, 3.4))
    for name, curve in curves.items():
        axis.plot([p["step"] for p in curve], [p["loss"] for p in curve], label=name, linewidth=1)
    axis.set_yscale("log")
    axis.set_xlabel("step")
    axis.set_ylabel("diffusion loss (log)")
    axis.legend(fontsize="x-small")
    return _save(figure, path)


def reliance_plot(report: dict, path: Path) -> Path | None:
    """Bars of RGB / geometry / all-camera / state reliance per run, with the noise-draw change as a black tick."""
    runs = [run for run in report.get("runs", []) if "reliance" in run]
    if not runs:
        return None
    figure, axis = plt.subplots(figsize=(1.5 + 0.9 * len(runs), 3.4))
    width = 0.2
    for offset, branch in zip((-1.5 * width, -0.5 * width, 0.5 * width, 1.5 * width), BRANCH_COLORS, strict=True):
        values = [float("nan") if run["reliance"].get(branch) is None else run["reliance"][branch] for run in runs]
        label = "all camera" if branch == "vision" else branch
        axis.bar([i + offset for i in range(len(runs))], values, width, label=label, color=BRANCH_COLORS[branch])
    axis.scatter(range(len(runs)), [run["reliance"]["noise"] for run in runs], marker="_", s=500, color="black",
                 label="noise draw", zorder=3)
    axis.set_xticks(range(len(runs)), [f"{run['policy']}\nL{run['level']}" for run in runs], fontsize="small")
    axis.set_ylabel("RMS action change (normalized)")
    axis.legend(fontsize="x-small")
    return _save(figure, path)


def reliance_over_training_plot(report: dict, path: Path) -> Path | None:
    """Per run, the camera's effect on the opening chunk (solid) and the noise-draw change there (dashed) against
    the training step, with the demonstrated spread of the openings (dotted)."""
    runs = [run for run in report.get("runs", []) if run.get("reliance_over_training")]
    if not runs:
        return None
    figure, axis = plt.subplots(figsize=(5.2, 3.4))
    for index, run in enumerate(runs):
        points = [p for p in run["reliance_over_training"] if p.get("at_episode_start")]
        steps = [p["step"] for p in points]
        color, name = f"C{index}", f"{run['policy']} L{run['level']}"
        axis.plot(steps, [p["at_episode_start"]["vision"] for p in points], "o-", color=color,
                  label=f"{name}: all camera")
        axis.plot(steps, [p["at_episode_start"]["noise"] for p in points], "s--", color=color,
                  label=f"{name}: noise draw")
        axis.plot(steps, [p["at_episode_start"]["demonstrated"] for p in points], ":", color=color,
                  label=f"{name}: demonstrated")
    axis.set_xlabel("training step")
    axis.set_ylabel("RMS change of the opening chunk")
    axis.legend(fontsize="xx-small", ncol=2)
    return _save(figure, path)


def write_plots(report: dict, train_records: dict[str, dict], output_dir: Path) -> list[Path]:
    """Every plot of the report into ``output_dir/plots``; returns the paths written. A plot the report has no
    data for any more (e.g. a cell removed for re-evaluation) is deleted, so no stale figure outlives its data."""
    folder = Path(output_dir) / PLOTS_DIR
    drawings = {
        "success.png": lambda path: success_plot(report, path),
        "fig1_success_vs_gap.png": lambda path: fig1_plot(report, path),
        "training_loss.png": lambda path: loss_plot(train_records, path),
        "reliance.png": lambda path: reliance_plot(report, path),
        "reliance_over_training.png": lambda path: reliance_over_training_plot(report, path),
    }
    written = []
    for name, draw in drawings.items():
        if draw(folder / name) is not None:
            written.append(folder / name)
        else:
            (folder / name).unlink(missing_ok=True)
    return written
