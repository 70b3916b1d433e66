"""Markdown building blocks of the study's pages: number formats, tables, the 95 % Wilson interval."""

import math
from collections.abc import Iterable

WILSON_Z = 1.96


def one_decimal(value: float | None) -> str:
    return "—" if value is None else f"{value:.1f}"


def dispersion(value: float | None) -> str:
    return "—" if value is None else f"{100 * value:.2f}%"


def number(value: float | None, digits: int = 3) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def _row(cells: Iterable[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def markdown_table(header: list[str], rows: list[list[str]]) -> list[str]:
    return [_row(header), _row(["---"] * len(header)), *(_row(row) for row in rows), ""]


def titled_table(title: str, header: list[str], rows: list[list[str]], text: str = "") -> list[str]:
    """A ``###`` section: its title, the paragraph that says how to read it, the table; nothing at all where the table
    has no rows (the study measured nothing of the kind)."""
    if not rows:
        return []
    return [f"### {title}", "", *([text, ""] if text else []), *markdown_table(header, rows)]


def cell_label(entry: dict) -> str:
    """``L<level> <SPLIT>`` of a cell, a comparison or a seed row of the report."""
    return f"L{entry['level']} {entry['split'].upper()}"


def wilson_interval(pc_success: float, episodes: int) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate (percent) measured over ``episodes`` episodes."""
    p, n, z = pc_success / 100, episodes, WILSON_Z
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return 100 * max(0.0, centre - half), 100 * min(1.0, centre + half)


def success_with_interval(cell: dict | None) -> str:
    if cell is None:
        return "—"
    low, high = wilson_interval(cell["pc_success"], cell["n_episodes"])
    return f"{cell['pc_success']:.0f} ({low:.0f}–{high:.0f})"
