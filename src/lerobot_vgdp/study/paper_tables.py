"""The paper's own numbers, and a study's results in the shapes of the paper's tables, with those numbers beside.

- Table II shape (:func:`cross_task_table`): a row per task × level (× depth noise), a column per policy × split,
  each success with its 95 % Wilson interval; under each row, in italics, what the paper measured for it: its
  Table V where the task is its CloseBox (same level and split), else its Table II for the tasks whose difficulty
  ours reproduces (``PAPER_ANALOGUES``: Table II has one number per task, over all levels and splits).
- Table III shape (:func:`cross_level_table`): per level, each policy's mean over the tasks measured for every
  policy at that level (named in the row, so the means compare like with like), the paper's Table III beneath.
- Depth noise (:func:`noisy_depth_table`): each policy with and without a depth-noise model, and the change; the
  paper measured noisy depth only on its real robot (Table VI), quoted beneath.
- Across studies (:func:`front_table`, the README's): a row per study × task × level × depth noise, each policy's
  IID / OOD success, the paper's beneath.

The paper's columns are matched to this project's policies by their ``paper row`` (``VGDP``, ``DP (RGB-only)``,
``DP3 (PC-only)``, ``w/o Dropout``; the paper's ``RGB_resnet18`` encoder is DP with its diffusion head). Every
number of ours comes from the report dict; nothing here computes a result.
"""

from lerobot_vgdp.study.layout import policy_and_noise, policy_label
from lerobot_vgdp.study.markdown import markdown_table, success_with_interval
from lerobot_vgdp.study.paper_numbers import (
    PAPER_ANALOGUES,
    PAPER_COLUMNS,
    PAPER_TABLE_II,
    PAPER_TABLE_III,
    PAPER_TABLE_V,
    PAPER_TABLE_VI,
    PAPER_TASK,
)


def _base_policies(report: dict) -> list[str]:
    return sorted({policy_and_noise(cell["policy"])[0] for cell in report["cells"]})


def _paper_row_of(report: dict) -> dict[str, str]:
    return {policy_and_noise(run["policy"])[0]: run["paper_row"] for run in report.get("runs", [])
            if run.get("paper_row")}


def _cells(report: dict) -> dict[tuple, dict]:
    """(policy, noise, task, level, split) → pooled cell."""
    return {(*policy_and_noise(c["policy"]), c["task"], c["level"], c["split"]): c for c in report["cells"]}


def _percent(fraction: float | None) -> str:
    return "—" if fraction is None else f"{100 * fraction:.0f}"


def _paper_line(label: str, values: dict[str, list[str]], policies: list[str], splits: list[str]) -> list[str]:
    """An italic row of the paper's numbers (``values``: paper row → one string per split, or one for all)."""
    rows_of = values.get
    cells = []
    for policy in policies:
        entry = rows_of(policy) or []
        cells += [f"*{entry[i]}*" if i < len(entry) and entry[i] else "" for i in range(len(splits))]
    return [f"*paper: {label}*", *cells]


def _paper_for_task(task: str, level: int, paper_row_of: dict[str, str], policies: list[str],
                    splits: list[str]) -> list[str] | None:
    if task == PAPER_TASK:
        columns = [PAPER_COLUMNS.index((level, split)) for split in splits]
        values = {policy: [_percent(PAPER_TABLE_V[row][index]) for index in columns]
                  for policy in policies if (row := paper_row_of.get(policy)) in PAPER_TABLE_V}
        return _paper_line(f"CloseBox L{level} (Table V)", values, policies, splits)
    analogues = PAPER_ANALOGUES.get(task)
    if not analogues:
        return None
    values = {policy: [" · ".join(_percent(PAPER_TABLE_II[name][row]) for name in analogues)]
              for policy in policies if (row := paper_row_of.get(policy)) in PAPER_TABLE_II["CloseBox"]}
    return _paper_line(f"{' · '.join(analogues)} (Table II, all levels)", values, policies, splits)


def cross_task_table(report: dict) -> list[str]:
    """Success (%) with 95 % intervals per task × level × depth noise and policy × split, the paper's beneath."""
    policies, splits, cells = _base_policies(report), report["splits"], _cells(report)
    paper_row_of = _paper_row_of(report)
    rows = []
    for task, level, noise in sorted({(c[2], c[3], c[1]) for c in cells}, key=lambda k: (k[0], k[1], k[2] != "none")):
        label = f"{task} L{level}" + ("" if noise == "none" else f", {noise} depth")
        rows.append([f"**{label}**", *(success_with_interval(cells.get((policy, noise, task, level, split)))
                                        for policy in policies for split in splits)])
        paper = _paper_for_task(task, level, paper_row_of, policies, splits) if noise == "none" else None
        if paper:
            rows.append(paper)
    header = ["task", *(f"{policy} {split.upper()}" for policy in policies for split in splits)]
    return ["#### Per task (the paper's Table II): success % (95 % interval)", "", *markdown_table(header, rows)]


def _mean(values: list[float]) -> str:
    return f"{sum(values) / len(values):.0f}" if values else "—"


def cross_level_table(report: dict) -> list[str]:
    """Per level: each policy's mean success over the noise-free tasks every policy has there, the paper's
    Table III beneath (its mean over six tasks)."""
    policies, splits, cells = _base_policies(report), report["splits"], _cells(report)
    paper_row_of = _paper_row_of(report)
    rows = []
    for level in report["levels"]:
        tasks = [task for task in report["tasks"]
                 if all((policy, "none", task, level, split) in cells for policy in policies for split in splits)]
        means = [_mean([cells[(policy, "none", task, level, split)]["pc_success"] for task in tasks])
                 for policy in policies for split in splits]
        rows.append([f"**L{level}** ({', '.join(tasks) or 'no task measured for every policy'})", *means])
        if level in PAPER_TABLE_III:
            values = {policy: [_percent(PAPER_TABLE_III[level][row])] for policy in policies
                      if (row := paper_row_of.get(policy)) in PAPER_TABLE_III[level]}
            rows.append(_paper_line(f"L{level} (Table III, six tasks, no split)", values, policies, splits))
    header = ["level (tasks averaged)", *(f"{policy} {split.upper()}" for policy in policies for split in splits)]
    return ["#### Per level (the paper's Table III): mean success %", "", *markdown_table(header, rows)]


def noisy_depth_table(report: dict) -> list[str]:
    """Each policy with and without each depth-noise model of a task × level, the change, and the paper's
    real-robot numbers (Table VI) beneath."""
    cells, splits = _cells(report), report["splits"]
    variants = sorted({(task, level, noise) for _, noise, task, level, _ in cells if noise != "none"})
    if not variants:
        return []
    paper_row_of = _paper_row_of(report)
    rows = []
    for task, level, noise in variants:
        for policy in _base_policies(report):
            clean = [cells.get((policy, "none", task, level, split)) for split in splits]
            noisy = [cells.get((policy, noise, task, level, split)) for split in splits]
            if not any(noisy):
                continue
            change = [f"{b['pc_success'] - a['pc_success']:+.0f}" if a and b else "—"
                      for a, b in zip(clean, noisy, strict=True)]
            rows.append([f"{task} L{level}", noise, policy, *(success_with_interval(cell) for cell in clean),
                         *(success_with_interval(cell) for cell in noisy), *change])
    header = ["task", "depth noise", "policy", *(f"no noise {s.upper()}" for s in splits),
              *(f"with noise {s.upper()}" for s in splits), *(f"change {s.upper()} (pp)" for s in splits)]
    quoted = "; ".join(
        f"{name}: " + ", ".join(f"{policy} {100 * values[row]:.0f}" for policy, row in paper_row_of.items()
                                if row in values)
        for name, values in PAPER_TABLE_VI.items())
    return ["#### Noisy depth: success % (95 % interval)", "", *markdown_table(header, rows),
            "*The paper measured noisy depth on its real robot only (Table VI, the depth camera's own noise): "
            f"{quoted}.*", ""]


FRONT_POLICIES = ("dp", "dp3", "vgdp", "vgdp_no_dropout")


def _seed_counts(report: dict) -> dict[tuple, int]:
    """(policy, task, level, split) → training seeds pooled in the cell, for the cells with more than one."""
    return {(row["policy"], row["task"], row["level"], row["split"]): len(row["per_seed"])
            for row in report.get("seeds") or []}


def _front_cell(cells: dict, seeds: dict, splits: list[str], policy: str, noise: str, task: str, level: int) -> str:
    """``IID / OOD`` success of a policy's cell (``cells``: :func:`_cells`), and its seeds (``seeds``:
    :func:`_seed_counts`) where more than one."""
    found = [cells.get((policy, noise, task, level, split)) for split in splits]
    if not any(found):
        return "—"
    count = max(seeds.get((policy_label(policy, noise), task, level, split), 1) for split in splits)
    text = " / ".join("—" if cell is None else f"{cell['pc_success']:.0f}" for cell in found)
    return text + (f" ({count} seeds)" if count > 1 else "")


def front_table(reports: dict[str, dict]) -> list[str]:
    """Every study's cells in one table (see the module docstring); ``reports``: study name → report."""
    rows, quoted = [], set()
    for name, report in reports.items():
        paper_row_of, cells, seeds = _paper_row_of(report), _cells(report), _seed_counts(report)
        steps = "/".join(str(s) for s in sorted({run["steps"] for run in report.get("runs", []) if run.get("steps")}))
        marked = "†" if report.get("code_marks") else ""
        for task, level, noise in sorted({(c[2], c[3], c[1]) for c in cells}):
            label = f"{task} L{level}" + ("" if noise == "none" else f", {noise} depth")
            rows.append([f"**{label}**", f"`{name}`{marked}, {steps} steps",
                         *(_front_cell(cells, seeds, report["splits"], policy, noise, task, level)
                           for policy in FRONT_POLICIES)])
            paper = _paper_for_task(task, level, paper_row_of, list(FRONT_POLICIES), report["splits"])
            if paper and noise == "none" and paper[0] not in quoted:  # once, under the first row it fits
                quoted.add(paper[0])
                width = len(report["splits"])
                pairs = [paper[1 + i:1 + i + width] for i in range(0, len(paper) - 1, width)]
                rows.append([paper[0], "", *(" / ".join(v for v in pair if v) for pair in pairs)])
    header = ["task", "study", *(f"{policy} IID / OOD" for policy in FRONT_POLICIES)]
    return [*markdown_table(header, rows),
            "Success %, seeds pooled; † marks a study with runs of uncertain code provenance (docs/results.md).", ""]
