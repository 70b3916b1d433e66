"""The README's Results: its table is what ``vgdp-study --front-page`` makes of the committed reports today, and
every number of its prose is a number of those reports (a p a test's p, a rate before % a success rate); every
generated block of docs/results.md is what ``--report-only --readme`` makes of them, and the page's own paragraphs
quote only what those blocks show — so no hand-written figure drifts from the data."""

import json
import os
import re
from pathlib import Path

import pytest

from lerobot_vgdp.cli.study import pending_cells
from lerobot_vgdp.study.markdown import success_with_interval
from lerobot_vgdp.study.preset import load_preset
from lerobot_vgdp.study.readme import begin_marker, end_marker, front_section, readme_section

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ("cpu", "cpu_robustness", "cpu_colour_l2", "cpu_curves", "cpu_metaworld")
# Levels of significance the prose compares p with: thresholds, not measurements.
THRESHOLDS = {"0.05", "0.001"}
NUMBER = re.compile(r"(?<![\w.])\d+(?:\.\d+)?")


def results_section() -> str:
    text = (ROOT / "README.md").read_text()
    return text[text.index("## Results\n"):text.index("## Where to go next")]


def reports(studies: tuple[str, ...] = STUDIES) -> dict[str, dict]:
    return {name: json.loads((ROOT / "results" / name / "report.json").read_text()) for name in studies}


def _rounded(value: float) -> set[str]:
    return {f"{value:.0f}", f"{value:.1f}", f"{value:.2f}", f"{value:.3f}"}


def report_successes(studies: tuple[str, ...] = STUDIES) -> set[str]:
    """Every success rate: each cell's (pooled and per seed), each seed's and each learning-curve point's."""
    found: set[str] = set()
    for report in reports(studies).values():
        found |= {value for cell in [*report["cells"], *report.get("cells_by_seed", [])]
                  for value in _rounded(cell["pc_success"])}
        found |= {value for row in report["seeds"] for v in [*row["per_seed"].values(), row["mean"]]
                  for value in _rounded(v)}
        found |= {value for cell in (report.get("curves") or {}).get("cells", []) for point in cell["points"]
                  for value in _rounded(point["pc_success"])}
    return found


def report_numbers() -> set[str]:
    """What the prose may quote, as it may round it: each cell's success and episodes, each seed's success and the
    spread, each comparison's p, each learning-curve point, the change depth noise makes to a cell, each run's passes
    over its demonstrations, and the protocol (``study.json``)."""
    found = report_successes()
    for name, report in reports().items():
        cells = {(c["policy"], c["task"], c["level"], c["split"]): c for c in report["cells"]}
        found |= {str(cell["n_episodes"]) for cell in [*cells.values(), *report.get("cells_by_seed", [])]}
        for row in report["seeds"]:
            found |= _rounded(row["std"]) | _rounded(row["max"] - row["min"])
        found |= {value for test in report["comparisons"] for value in _rounded(test["p"])}
        found |= {f"{run['epochs']:.0f}" for run in report["runs"] if run.get("epochs")}
        for (policy, task, level, split), cell in cells.items():
            clean = cells.get((policy.partition("+")[0], task, level, split))
            if "+" in policy and clean:
                found |= _rounded(abs(cell["pc_success"] - clean["pc_success"]))
        protocol = json.loads((ROOT / "results" / name / "study.json").read_text())
        found |= {str(protocol[section][key]) for section in ("demos", "train", "eval")
                  for key in ("episodes", "image_size", "steps", "batch_size") if key in protocol[section]}
        found |= {str(cell["steps"]) for cell in protocol.get("cells", []) if "steps" in cell}
        found |= {str(step) for step in protocol["eval"].get("checkpoints", [])}
    return found


def report_p_values(studies: tuple[str, ...] = STUDIES) -> set[str]:
    """Every p of every pairwise test (at the last checkpoint and at each learning-curve step), as it may be rounded."""
    found: set[str] = set()
    for report in reports(studies).values():
        tests = [*report["comparisons"], *(report.get("curves") or {}).get("comparisons", [])]
        found |= {value for test in tests for key in ("p", "p_scene", "p_seeds") if test.get(key) is not None
                  for value in _rounded(test[key])}
    return found


def typed_quotes(text: str) -> tuple[list[str], list[str]]:
    """The numbers ``text`` calls a p (after ``p =``, ``<`` or ``≤``) and those it calls a success rate (before %)."""
    return re.findall(r"\bp\s*[=<≤]\s*(\d+(?:\.\d+)?)", text), re.findall(r"(?<![\w.])(\d+(?:\.\d+)?)\s*%", text)


def prose(section: str) -> str:
    """The section without its generated block, code spans and link targets."""
    begin, end = begin_marker(", ".join(STUDIES), "summary"), end_marker(", ".join(STUDIES), "summary")
    section = section[:section.index(begin)] + section[section.index(end) + len(end):]
    return re.sub(r"`[^`]*`|\]\([^)]*\)", " ", section)


def test_the_readme_table_is_the_front_page_of_the_committed_reports():
    section = results_section()
    name = ", ".join(STUDIES)
    block = section[section.index(begin_marker(name, "summary")):section.index(end_marker(name, "summary"))]
    assert block + end_marker(name, "summary") == front_section(reports())


def test_every_number_of_the_readme_results_prose_is_in_a_report():
    # the generated table's numbers too: the published ones it quotes beneath our cells
    known = report_numbers() | THRESHOLDS | set(NUMBER.findall(front_section(reports())))
    quoted = NUMBER.findall(prose(results_section()))
    assert len(quoted) > 20  # the paragraph quotes results
    assert [number for number in quoted if number not in known] == []


def test_a_number_the_prose_calls_a_p_or_a_success_rate_is_one():
    """A quoted ``p`` must be a test's p and a number before ``%`` a success rate (ours or a published one in the
    table), not any number of any report that happens to match."""
    text = prose(results_section())
    p_values, rates = typed_quotes(text)
    assert len(p_values) > 5 and len(rates) > 10
    assert [p for p in p_values if p not in report_p_values() | THRESHOLDS] == []
    published = set(NUMBER.findall(front_section(reports())))
    assert [rate for rate in rates if rate not in report_successes() | published] == []


def test_the_readme_stays_a_front_door():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 150


RESULTS_PAGE = ROOT / "docs" / "results.md"
PAGE_STUDIES = tuple(path.parent.name for path in sorted((ROOT / "results").glob("*/report.json"))
                     if begin_marker(path.parent.name) in RESULTS_PAGE.read_text())
GENERATED_BLOCK = re.compile(r"<!-- BEGIN vgdp-study .*?<!-- END vgdp-study [^>]*-->", re.S)
# The success rate the page's prose measures runs against: cpu_colour_l2's rule (no policy passed 30 % IID at L2).
RATE_THRESHOLDS = {"30"}


@pytest.mark.parametrize("name", PAGE_STUDIES)
def test_each_study_block_of_the_results_page_is_what_its_committed_report_makes(name):
    """docs/results.md's generated blocks are ``--report-only --readme``'s output for today's reports: a block edited
    by hand, a report regenerated without its page, or a page mangled around the markers fails here."""
    text, output_dir = RESULTS_PAGE.read_text(), ROOT / "results" / name
    begin, end = begin_marker(name), end_marker(name)
    assert text.count(begin) == 1 and text.count(end) == 1
    preset = load_preset(json.loads((output_dir / "study.json").read_text())["name"])
    expected = readme_section(json.loads((output_dir / "report.json").read_text()), name,
                              os.path.relpath(output_dir, RESULTS_PAGE.parent), output_dir,
                              pending_cells(output_dir, preset), "docs/results.md")
    assert text[text.index(begin):text.index(end) + len(end)] == expected


def test_the_results_page_shows_every_study_the_front_page_does():
    assert set(STUDIES) <= set(PAGE_STUDIES)


def results_page_prose() -> tuple[str, str]:
    """(docs/results.md's hand-written text without code spans and link targets, its generated blocks joined)."""
    text = RESULTS_PAGE.read_text()
    blocks = GENERATED_BLOCK.findall(text)
    return re.sub(r"`[^`]*`|\]\([^)]*\)", " ", GENERATED_BLOCK.sub(" ", text)), "\n".join(blocks)


def _numbers_of(value) -> set[str]:
    """Every number in a JSON value, as it may be rounded."""
    if isinstance(value, dict):
        return {number for item in value.values() for number in _numbers_of(item)}
    if isinstance(value, list):
        return {number for item in value for number in _numbers_of(item)}
    if isinstance(value, int | float) and not isinstance(value, bool):
        return {str(value), *_rounded(value)}
    return set()


def test_every_number_of_the_results_page_prose_is_in_its_generated_blocks_or_a_protocol():
    """The page's hand-written paragraphs quote what its generated blocks (each the output of a committed report,
    checked above) show, or a study's protocol (``study.json`` and its runs' policy configs), as they may round
    it."""
    text, generated = results_page_prose()
    known = {value for number in NUMBER.findall(generated) for value in {number, *_rounded(float(number))}}
    protocols = [ROOT / "results" / name / "study.json" for name in PAGE_STUDIES]
    policies = [json.loads(path.read_text())["train_config"]["policy"]
                for name in PAGE_STUDIES for path in (ROOT / "results" / name / "runs").rglob("train.json")]
    known |= _numbers_of([*(json.loads(path.read_text()) for path in protocols), *policies])
    quoted = NUMBER.findall(text)
    assert len(quoted) > 200  # the paragraphs quote results
    assert [number for number in quoted if number not in known | THRESHOLDS | RATE_THRESHOLDS] == []


def test_a_number_the_results_page_calls_a_p_or_a_success_rate_is_one():
    """As for the README: a quoted ``p`` is a test's p and a number before ``%`` a success rate of a study on the page
    (or a published one its blocks quote beneath ours)."""
    text, generated = results_page_prose()
    p_values, rates = typed_quotes(text)
    assert len(p_values) > 20 and len(rates) > 50
    assert [p for p in p_values if p not in report_p_values(PAGE_STUDIES) | THRESHOLDS] == []
    published = set(NUMBER.findall(generated))
    allowed = report_successes(PAGE_STUDIES) | published | RATE_THRESHOLDS
    assert [rate for rate in rates if rate not in allowed] == []


def test_a_success_quoted_with_its_interval_is_a_cell_with_that_interval():
    """``76 % (63–86)`` in the prose of the README or the results page is one cell's success and Wilson interval."""
    cells = [cell for report in reports(PAGE_STUDIES).values()
             for cell in [*report["cells"], *report.get("cells_by_seed", [])]]
    known = {success_with_interval(cell) for cell in cells}
    text = prose(results_section()) + results_page_prose()[0]
    quoted = [f"{rate} ({low}–{high})" for rate, low, high in re.findall(r"(\d+) %? ?\((\d+)–(\d+)\)", text)]
    assert len(quoted) >= 3
    assert [value for value in quoted if value not in known] == []
