"""A study's results in a markdown page, generated from its report (never typed by hand).

``vgdp-study --report-only --preset cpu --readme docs/results.md`` rewrites the preset's marked blocks of that page
(markers the page must already hold, so no other text can be overwritten): the full section (how the numbers were
made — command, hardware, demonstrations, steps, episodes —, Table V with intervals and the paper's numbers, the
cells where VGDP does not win, the modality reliance, the training cost, one plot, the exact ``lerobot-eval`` line)
between :func:`begin_marker` and :func:`end_marker`. ``vgdp-study --front-page README.md --studies cpu ...`` writes the
README's one table across the studies (:func:`front_section`) between the ``summary`` markers of their names.
"""

import json
from pathlib import Path

from lerobot_vgdp.geometry.atomic_io import write_bytes_atomically
from lerobot_vgdp.study.comparisons import VERDICTS, comparison_method
from lerobot_vgdp.study.layout import EVAL_INFO, RUNS_DIR, cell_dir, policy_and_noise, policy_label
from lerobot_vgdp.study.paper_numbers import DP3_METAWORLD_BUDGET, PAPER_BUDGET, dp3_metaworld
from lerobot_vgdp.study.paper_tables import cross_level_table, front_table, metaworld_groups_table, noisy_depth_table
from lerobot_vgdp.study.provenance import hardware_summary
from lerobot_vgdp.study.report_markdown import (
    baseline_lines,
    code_marks_lines,
    code_states_lines,
    comparisons_table,
    condition_scale_table,
    curve_tables,
    reliance_over_training_table,
    reliance_table,
    seed_table,
    table_v,
    training_table,
)

BLOCKS = ("results", "summary")
PAIRED_KEYS = ("policies", "success", "episodes", "seeds")  # a comparison's entries with one value per side


def begin_marker(preset: str, block: str = "results") -> str:
    return f"<!-- BEGIN vgdp-study {block} of {preset}: written by vgdp-study --report-only --readme; do not edit -->"


def end_marker(preset: str, block: str = "results") -> str:
    return f"<!-- END vgdp-study {block} of {preset} -->"


def _vgdp_policy(report: dict) -> str | None:
    """The policy that is the paper's VGDP row, by its name without depth noise (``vgdp+realsense`` is VGDP on noisy
    depth, compared with the other policies on the same noise)."""
    rows = {policy_and_noise(run["policy"])[0]: run.get("paper_row") for run in report.get("runs", [])}
    return next((policy for policy, row in rows.items() if row == "VGDP"), "vgdp" if "vgdp" in rows else None)


def _against_vgdp(report: dict) -> list[tuple[str, str, str, int, str, dict]]:
    """(policy, the VGDP it is compared with, task, level, split, their comparison of ``report["comparisons"]``)
    per other cell; a cell is compared with VGDP's on the same depth noise. The comparison's two-sided entries
    (``PAIRED_KEYS``) are reordered to put the other policy first."""
    vgdp = _vgdp_policy(report)
    pairs = []
    for test in report.get("comparisons") or []:
        first, second = test["policies"]
        reference = policy_label(vgdp, policy_and_noise(first)[1]) if vgdp else None
        if reference not in (first, second):
            continue
        order = [0, 1] if second == reference else [1, 0]
        ordered = {**test, **{key: [test[key][i] for i in order] for key in PAIRED_KEYS}}
        pairs.append((ordered["policies"][0], reference, test["task"], test["level"], test["split"], ordered))
    return sorted(pairs, key=lambda pair: pair[:5])


def _comparison_text(test: dict) -> str:
    p = "< 0.001" if test["p"] < 0.001 else f"= {test['p']:.3f}"
    return f"{comparison_method(test)}: p {p}, {VERDICTS[test['verdict']]}"


def where_vgdp_does_not_win(report: dict, study_complete: bool = True) -> list[str]:
    """One line per cell where another policy's success is at least VGDP's, with the test that fits how the two
    were run (:mod:`~lerobot_vgdp.study.comparisons`); while cells are still missing (``study_complete`` false) a
    clean sheet is said to hold only for the cells measured so far."""
    pairs = _against_vgdp(report)
    if not pairs:
        return ["- no other policy has been measured in a cell of VGDP's yet."]
    losses = [f"- {task} L{level} {split.upper()}: **{policy} {test['success'][0]:.0f} %** ≥ {reference} "
              f"{test['success'][1]:.0f} % ({_comparison_text(test)})"
              for policy, reference, task, level, split, test in pairs if test["success"][0] >= test["success"][1]]
    scope = "in this study" if study_complete else "in the cells measured so far"
    return losses or [f"- nowhere {scope}: {_vgdp_policy(report)} has the highest success in every cell."]


def vgdp_leads(report: dict) -> list[str]:
    """The cells where VGDP is ahead of another policy, each with its test."""
    return [f"- {task} L{level} {split.upper()}: **{reference} {test['success'][1]:.0f} %** > {policy} "
            f"{test['success'][0]:.0f} % ({_comparison_text(test)})"
            for policy, reference, task, level, split, test in _against_vgdp(report)
            if test["success"][1] > test["success"][0]]


def vgdp_standing(report: dict, pending: list[str]) -> list[str]:
    """Where VGDP does not win, and its leads that the episodes cannot resolve."""
    leads = vgdp_leads(report)
    return ["**Where VGDP does not win** (another policy's success is at least VGDP's):", "",
            *where_vgdp_does_not_win(report, study_complete=not pending), "",
            *(["**Where VGDP leads**:", "", *leads, ""] if leads else [])]


def _setup_lines(report: dict, preset: str, output_dir: str, page: str) -> list[str]:
    baseline = set((report.get("baseline") or {}).get("policies", []))  # their setup is their own study's
    runs = [run for run in report.get("runs", [])
            if run.get("steps") and policy_and_noise(run["policy"])[0] not in baseline]
    hardware = sorted({hardware_summary(run["hardware"]) for run in runs if run.get("hardware")})
    datasets = sorted({(d["episodes"], d["frames"], d["image_size"]) for run in runs if (d := run.get("dataset"))})
    steps = sorted({run["steps"] for run in runs})
    epochs = sorted({round(run["epochs"]) for run in runs if run.get("epochs")})
    episodes = sorted({c["n_episodes"] for c in report["cells"]})
    commits = sorted({commit for run in runs for commit in run.get("commits", [])})
    threads = sorted({count for run in runs for count in run.get("threads", [])})
    hours = sum(run["wall_s"] for run in runs if run.get("wall_s")) / 3600
    reference = DP3_METAWORLD_BUDGET if any(map(dp3_metaworld, report["tasks"])) else PAPER_BUDGET
    packages = sorted({f"{name} {version}" for run in runs for name, version in
                       ((run.get("hardware") or {}).get("packages") or {}).items() if version})
    return [
        f"Reproduce with `vgdp-study --preset {preset}` (resumable; small results land in `{output_dir}/`, which is "
        "committed, so a study can be finished on another machine), then "
        f"`vgdp-study --report-only --preset {preset} --readme {page}`.",
        "",
        "- Demonstrations per task × level (scripted expert, IID scenes): "
        + ", ".join(f"{e} episodes / {f} frames at {s}×{s}" for e, f, s in datasets),
        f"- Training: {', '.join(map(str, steps))} steps per policy"
        + (f" ({'/'.join(map(str, epochs))} passes over the demonstration frames; {reference})" if epochs else "")
        + f", same demonstrations, seed and budget for every variant; {hours:.1f} wall-clock hours of training in all",
        f"- Evaluation: {'/'.join(map(str, episodes))} episodes per level × split (`lerobot-eval`)",
        f"- Hardware: {'; '.join(hardware) or 'not recorded'}"
        + (f"; {'/'.join(map(str, threads))} thread(s) per training process" if threads else ""),
        f"- Code: commit {', '.join(c[:12] for c in commits) or 'not recorded'}"
        + (f"; {', '.join(packages)}" if packages else ""),
        "",
    ]


def _eval_command(report_dir: Path, report: dict) -> list[str]:
    """The ``lerobot-eval`` line of one cell, with the machine's checkpoint path replaced by a placeholder."""
    for cell in report["cells"]:
        policy, noise = policy_and_noise(cell["policy"])
        path = cell_dir(report_dir / RUNS_DIR, policy, cell["task"], cell["level"], cell["split"], noise) / EVAL_INFO
        if not path.is_file():
            continue
        command = json.loads(path.read_text()).get("vgdp_study", {}).get("command")
        if command:
            arguments = command[next(i for i, a in enumerate(command) if a.startswith("--")):]  # after the program
            shown = ["lerobot-eval"] + [
                "--policy.path=<checkpoint>/pretrained_model" if a.startswith("--policy.path=") else a
                for a in arguments if not a.startswith("--output_dir=")
            ]
            return ["Each cell is one stock evaluation, e.g.:", "", "```bash", " ".join(shown), "```", ""]
    return []


def readme_section(report: dict, preset: str, output_dir: str, report_dir: Path, pending: list[str] = (),
                   page: str = "docs/results.md") -> str:
    """The generated results section of a preset (with its markers), from a report of ``build_report``; ``pending``
    names the study's cells that have no result yet, ``page`` the file the section is written into."""
    lines = [begin_marker(preset), f"## {preset}", "", *_setup_lines(report, preset, output_dir, page),
             *baseline_lines(report), *code_marks_lines(report), *code_states_lines(report)]
    for task in report["tasks"]:
        lines += table_v(report, task)
    lines += [*cross_level_table(report), *metaworld_groups_table(report), *noisy_depth_table(report),
              *vgdp_standing(report, pending)]
    lines += [*seed_table(report), *comparisons_table(report), *curve_tables(report), *reliance_table(report),
              *condition_scale_table(report),
              *reliance_over_training_table(report), *training_table(report)]
    if pending:
        lines += [f"**Study in progress**: {len(pending)} cells have no result yet ({', '.join(pending)}).", ""]
    lines += [f"![Success per policy]({output_dir}/plots/success.png)", "", *_eval_command(report_dir, report),
              f"Full report: [`{output_dir}/report.md`]({output_dir}/report.md).", end_marker(preset)]
    return "\n".join(lines)


def front_section(reports: dict[str, dict]) -> str:
    """The README's block: every study's cells in one table (:func:`~.paper_tables.front_table`), between the
    ``summary`` markers of the studies' names joined by commas."""
    name = ", ".join(reports)
    return "\n".join([begin_marker(name, "summary"), *front_table(reports), end_marker(name, "summary")])


def marked_blocks(text: str, preset: str) -> list[str]:
    """The blocks (``BLOCKS``) of ``preset`` whose markers ``text`` holds."""
    return [block for block in BLOCKS if begin_marker(preset, block) in text]


def update_readme(readme: Path, sections: dict[str, str], preset: str) -> None:
    """Replaces each marked block of ``preset`` in ``readme`` by ``sections[block]`` (atomically); every block's
    markers must be there once, in order."""
    text = readme.read_text()
    for block, section in sections.items():
        begin, end = begin_marker(preset, block), end_marker(preset, block)
        if text.count(begin) != 1 or text.count(end) != 1 or text.index(begin) > text.index(end):
            raise ValueError(f"{readme} must hold the line {begin!r} once, and later {end!r} once, around the "
                             f"generated {block} of {preset}.")
        before, rest = text.split(begin, 1)
        text = before + section + rest.split(end, 1)[1]
    write_bytes_atomically(readme, text.encode())
