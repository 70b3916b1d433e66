"""The study report's plots (matplotlib, PNG): success per policy, Fig. 1, learning curves, training loss, modality
reliance (of the final checkpoints, and over training).

Each ``*_figure`` function draws from the report dict (and, for the loss curves, the runs' ``train.json`` records)
and returns the figure, or None when the study has nothing to draw for it yet; :func:`write_plots` saves them
atomically. Plots with several runs are small multiples, one panel per task × level (× depth noise, × split), and
each policy keeps one colour in every plot, so a figure needs one legend entry per policy however many runs, seeds
or steps it shows.
"""

import io
import math
from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: never open a window

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from lerobot_vgdp.geometry.atomic_io import write_bytes_atomically  # noqa: E402
from lerobot_vgdp.study.layout import policy_and_noise  # noqa: E402
from lerobot_vgdp.study.markdown import wilson_interval  # noqa: E402

PLOTS_DIR = "plots"
BRANCH_COLORS = {"rgb": "tab:red", "geometry": "tab:blue", "vision": "tab:purple", "state": "tab:gray"}
POLICY_COLORS = {"vgdp": "tab:red", "dp": "tab:blue", "dp3": "tab:green", "vgdp_no_dropout": "tab:orange"}
PANEL_COLUMNS = 4


def policy_color(policy: str, policies: list[str]) -> str:
    """One colour per policy (a noisy-depth run takes its policy's): the paper's four fixed, others in order."""
    base = policy_and_noise(policy)[0]
    others = sorted({policy_and_noise(p)[0] for p in policies} - set(POLICY_COLORS))
    return POLICY_COLORS.get(base) or f"C{4 + others.index(base) % 6}"


def _panel_title(task: str, level: int, noise: str, split: str | None = None) -> str:
    return " ".join([task, f"L{level}", *([] if noise == "none" else [f"{noise} depth"]),
                     *([] if split is None else [split.upper()])])


def _panels(titles: list[str], width: float = 3.0, height: float = 2.6) -> tuple[plt.Figure, dict[str, plt.Axes]]:
    """A grid of panels, one per title, at most ``PANEL_COLUMNS`` a row; unused grid places are hidden."""
    columns = min(PANEL_COLUMNS, len(titles))
    rows = math.ceil(len(titles) / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(width * columns, height * rows), squeeze=False)
    flat = [axis for row in axes for axis in row]
    for axis in flat[len(titles):]:
        axis.set_visible(False)
    for axis, title in zip(flat, titles, strict=False):
        axis.set_title(title, fontsize="small")
    return figure, dict(zip(titles, flat, strict=False))


def _policy_legend(figure: plt.Figure, policies: list[str], all_policies: list[str]) -> None:
    """One entry per policy, above the panels."""
    handles = [Line2D([], [], color=policy_color(p, all_policies), linewidth=3) for p in policies]
    figure.legend(handles, policies, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=min(len(policies), 6),
                  fontsize="small", frameon=False)


def _base_policies(policies) -> list[str]:
    return list(dict.fromkeys(policy_and_noise(p)[0] for p in policies))


def success_figure(report: dict) -> plt.Figure:
    """Grouped bars: success per policy at each level × split with 95 % Wilson intervals, one panel per task."""
    tasks, columns = report["tasks"], [(lv, s) for lv in report["levels"] for s in report["splits"]]
    cells = {(c["policy"], c["task"], c["level"], c["split"]): c for c in report["cells"]}
    policies = list(report["policies"])
    # a panel of one column still gets room for its title, and one y axis for all so no tick label meets a neighbour
    panel_width = max(1.3 * len(columns), 2.2)
    figure, axes = plt.subplots(1, len(tasks), figsize=(1.2 + panel_width * len(tasks), 3.2), squeeze=False,
                                sharey=True)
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
            hatch = "//" if policy_and_noise(policy)[1] != "none" else None
            axis.bar(positions, values, width, yerr=errors, capsize=2, color=policy_color(policy, policies),
                     hatch=hatch, edgecolor="white" if hatch else None, label=policy)
        axis.set_xticks(range(len(columns)), [f"L{level} {split.upper()}" for level, split in columns])
        axis.set_xlim(-0.5, len(columns) - 0.5)  # every column, measured or not: the bars' own extent differs by task
        axis.set_ylim(0, 100)
        axis.set_title(task)
    axes[0][0].set_ylabel("success (%)")
    figure.legend(*axes[0][0].get_legend_handles_labels(), loc="lower center", bbox_to_anchor=(0.5, 1.0),
                  ncol=min(len(policies), 4), fontsize="small", frameon=False)
    return figure


def fig1_figure(report: dict) -> plt.Figure | None:
    """Paper Fig. 1: mean success at the highest level (x) against its IID−OOD gap (y), one point per policy."""
    points = report.get("fig1", {}).get("points")
    if not points:
        return None
    figure, axis = plt.subplots(figsize=(4.2, 3.4))
    markers = "osD^v<>p"  # points of equal value stay apart by their shape
    for index, (policy, point) in enumerate(points.items()):
        axis.scatter(point["mean_success"], point["iid_ood_gap"], s=60, facecolors="none", linewidths=1.5,
                     edgecolors=policy_color(policy, list(points)), marker=markers[index % len(markers)], label=policy)
    figure.legend(*axis.get_legend_handles_labels(), loc="lower center", bbox_to_anchor=(0.5, 1.0),
                  ncol=min(len(points), 3), fontsize="small", frameon=False)
    axis.axhline(0, color="black", linewidth=0.5)
    axis.set_xlim(-2, 102)
    axis.set_xlabel(f"L{report['fig1']['level']} success, mean of IID and OOD (%)")
    axis.set_ylabel("IID − OOD success gap (pp)")
    axis.set_title("better: right and low")
    return figure


def _small_multiples(items: list[dict], panel_of: Callable[[dict], str], draw: Callable[[plt.Axes, dict, str], None],
                     xlabel: str, ylabel: str) -> plt.Figure:
    """One panel per ``panel_of(item)``, ``draw(axis, item, colour)`` for each item (a run or a cell, with its
    ``policy``) in its panel, and one legend entry per policy."""
    policies = [item["policy"] for item in items]
    figure, axes = _panels(list(dict.fromkeys(panel_of(item) for item in items)))
    for item in items:
        draw(axes[panel_of(item)], item, policy_color(item["policy"], policies))
    for axis in axes.values():
        axis.set_xlabel(xlabel, fontsize="small")
        axis.set_ylabel(ylabel, fontsize="small")
    _policy_legend(figure, _base_policies(policies), policies)
    figure.tight_layout()
    return figure


def _run_panel(run: dict) -> str:
    return _panel_title(run["task"], run["level"], policy_and_noise(run["policy"])[1])


def curve_figure(report: dict) -> plt.Figure | None:
    """Success against the training step with 95 % intervals, one panel per task × level × split."""
    curves = (report.get("curves") or {}).get("cells")
    if not curves:
        return None

    def draw(axis: plt.Axes, cell: dict, color: str) -> None:
        steps, values = [p["step"] for p in cell["points"]], [p["pc_success"] for p in cell["points"]]
        low, high = zip(*(wilson_interval(p["pc_success"], p["n_episodes"]) for p in cell["points"]), strict=True)
        axis.fill_between(steps, low, high, color=color, alpha=0.15, linewidth=0)
        axis.plot(steps, values, "o-", color=color)
        axis.set_xscale("log", base=2)
        axis.set_xticks(steps, [str(step) for step in steps])  # the evaluated steps, not powers of two
        axis.minorticks_off()
        axis.set_ylim(0, 100)

    return _small_multiples(curves, lambda cell: f"{_run_panel(cell)} {cell['split'].upper()}", draw,
                            "training step", "success (%)")


def loss_figure(report: dict, train_records: dict[str, dict]) -> plt.Figure | None:
    """Training loss against step, one panel per task × level × depth noise, one colour per policy (its seeds
    alike)."""
    runs = [run for run in report.get("runs", []) if (train_records.get(run["key"]) or {}).get("loss_curve")]
    if not runs:
        return None

    def draw(axis: plt.Axes, run: dict, color: str) -> None:
        curve = train_records[run["key"]]["loss_curve"]
        axis.plot([p["step"] for p in curve], [p["loss"] for p in curve], linewidth=0.8, color=color, alpha=0.8)
        axis.set_yscale("log")

    return _small_multiples(runs, _run_panel, draw, "step", "diffusion loss (log)")


def reliance_figure(report: dict) -> plt.Figure | None:
    """Horizontal bars of RGB / geometry / all-camera / state reliance per run (one row each, so the labels never
    overlap), with the noise-draw change as a black tick."""
    runs = [run for run in report.get("runs", []) if "reliance" in run]
    if not runs:
        return None
    figure, axis = plt.subplots(figsize=(6.0, 1.0 + 0.45 * len(runs)))
    height = 0.2
    for offset, branch in zip((-1.5 * height, -0.5 * height, 0.5 * height, 1.5 * height), BRANCH_COLORS, strict=True):
        values = [float("nan") if run["reliance"].get(branch) is None else run["reliance"][branch] for run in runs]
        label = "all camera" if branch == "vision" else branch
        axis.barh([i + offset for i in range(len(runs))], values, height, label=label, color=BRANCH_COLORS[branch])
    axis.scatter([run["reliance"]["noise"] for run in runs], range(len(runs)), marker="|", s=300, color="black",
                 label="noise draw", zorder=3)
    labels = [f"{run['policy']} {run['task']} L{run['level']}" + ("" if run.get("seed") is None else
                                                                  f" seed {run['seed']}") for run in runs]
    axis.set_yticks(range(len(runs)), labels, fontsize="x-small")
    axis.invert_yaxis()
    axis.set_xlabel("RMS action change when the branch is removed (normalized)")
    axis.legend(fontsize="x-small", loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=5, frameon=False)
    return figure


def reliance_over_training_figure(report: dict) -> plt.Figure | None:
    """Per task × level × depth noise, the camera's effect on the opening chunk (solid) and the noise-draw change
    there (dashed) of each policy against the training step, and the demonstrated spread of the openings (grey)."""
    runs = [run for run in report.get("runs", []) if run.get("reliance_over_training")]
    if not runs:
        return None

    def draw(axis: plt.Axes, run: dict, color: str) -> None:
        points = [p["at_episode_start"] | {"step": p["step"]} for p in run["reliance_over_training"]
                  if p.get("at_episode_start")]
        steps = [p["step"] for p in points]
        axis.plot(steps, [p["vision"] for p in points], "o-", color=color, markersize=3)
        axis.plot(steps, [p["noise"] for p in points], "--", color=color, linewidth=0.8)
        axis.plot(steps, [p["demonstrated"] for p in points], "-", color="0.6", linewidth=2, zorder=0)

    figure = _small_multiples(runs, _run_panel, draw, "training step", "RMS change of the opening")
    figure.suptitle("solid: camera removed · dashed: another noise draw · grey: demonstrated spread",
                    fontsize="x-small", y=0.0, va="top")
    return figure


def _save(figure: plt.Figure, path: Path) -> None:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
    plt.close(figure)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomically(path, buffer.getvalue())


def figures(report: dict, train_records: dict[str, dict]) -> dict[str, Callable[[], plt.Figure | None]]:
    """Every plot of the report by file name, each drawn when called."""
    return {
        "success.png": lambda: success_figure(report),
        "fig1_success_vs_gap.png": lambda: fig1_figure(report),
        "learning_curves.png": lambda: curve_figure(report),
        "training_loss.png": lambda: loss_figure(report, train_records),
        "reliance.png": lambda: reliance_figure(report),
        "reliance_over_training.png": lambda: reliance_over_training_figure(report),
    }


def write_plots(report: dict, train_records: dict[str, dict], output_dir: Path) -> list[Path]:
    """Every plot of the report into ``output_dir/plots``; returns the paths written. A plot the report has no
    data for any more (e.g. a cell removed for re-evaluation) is deleted, so no stale figure outlives its data."""
    folder = Path(output_dir) / PLOTS_DIR
    written = []
    for name, draw in figures(report, train_records).items():
        figure = draw()
        if figure is None:
            (folder / name).unlink(missing_ok=True)
            continue
        _save(figure, folder / name)
        written.append(folder / name)
    return written
