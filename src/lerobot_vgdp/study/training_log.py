"""The loss curve of a ``lerobot-train`` run, read back from its log.

LeRobot logs one line per ``log_freq`` steps (``step:1K smpl:32K ep:900 epch:22.8 loss:0.071 grdn:0.5 lr:2.9e-04
updt_s:0.9 data_s:0.3 ...`` plus the policy's own metrics). It prints the step and sample counters rounded
(``1K`` for 1000..1499), so the exact step is reconstructed: the study writes ``START_MARKER <step>`` before
each (re)started training, and the k-th line after it is step ``first multiple of log_freq above start`` +
``(k-1)·log_freq``. A line whose printed step disagrees with that is an error, not a silently shifted curve.

The wall time of each (re)start is read from the same log: from the marker's timestamp (or, for a marker without
one, the first of LeRobot's ``INFO <date> <time>`` lines after it) to the last timestamped line before the next
marker, so an attempt killed with the study (which then writes nothing more) still counts up to its last line.
"""

import re
from datetime import datetime
from pathlib import Path

START_MARKER = "# vgdp-study: training starts at step"
METRIC = re.compile(r"([A-Za-z_/]+):(-?[0-9.]+(?:e[-+]?[0-9]+)?[KMBTQ]?)(?=\s|$)")
SUFFIXES = {"": 1, "K": 1e3, "M": 1e6, "B": 1e9, "T": 1e12, "Q": 1e15}
# Rounded counters: exact values come from the step, not from the printed text.
COUNTERS = {"step", "smpl", "ep"}
TIMESTAMP = re.compile(r"(\d{4}-\d{2}-\d{2})[ T](\d{2}:\d{2}:\d{2})")


class TrainingLogError(ValueError):
    """A training log whose lines do not match the steps they must be at."""


def _number(text: str) -> float:
    suffix = text[-1] if text[-1] in SUFFIXES and not text[-1].isdigit() else ""
    return float(text[: len(text) - len(suffix)]) * SUFFIXES[suffix]


def _printed_step_matches(printed: str, step: int) -> bool:
    value = _number(printed)
    if printed[-1].isdigit():
        return value == step
    scale = SUFFIXES[printed[-1]]
    return abs(value - step) <= scale / 2  # LeRobot prints round(step / scale)


THREADS = re.compile(r"threads=(\d+)")
COMMIT = re.compile(r"commit=(\S+)")


def start_marker(step: int, threads: int | None, commit: str) -> str:
    """The line the study writes before it (re)starts a training at ``step`` with ``threads`` threads."""
    stamp = datetime.now().isoformat(sep=" ", timespec="seconds")
    threads_text = "" if threads is None else f" threads={threads}"
    return f"{START_MARKER} {step} at {stamp}{threads_text} commit={commit}"


def _lines(log_path: str | Path) -> list[str]:
    """The log's lines (tqdm's carriage returns split too), with each start marker on a line of its own.

    A training killed mid progress bar leaves a line without its newline, which the next marker would continue.
    """
    text = Path(log_path).read_text(errors="replace").replace(START_MARKER, "\n" + START_MARKER)
    return text.splitlines()


def _marker_step(line: str) -> int:
    return int(line.removeprefix(START_MARKER).split()[0])


def _timestamp(line: str) -> datetime | None:
    match = TIMESTAMP.search(line)
    return None if match is None else datetime.fromisoformat(f"{match[1]} {match[2]}")


def training_attempts(log_path: str | Path, log_freq: int | None = None) -> list[dict[str, float]]:
    """One dict per (re)start: ``start_step``, ``wall_s`` (between its first and last timestamp), ``threads`` and
    ``commit`` (None where the marker predates them); with ``log_freq`` also ``last_step``, the last step it logged
    (its start step when it logged none)."""
    attempts: list[dict] = []
    for line in _lines(log_path):
        if line.startswith(START_MARKER):
            threads, commit = THREADS.search(line), COMMIT.search(line)
            attempts.append({"start_step": _marker_step(line), "first": _timestamp(line), "last": None,
                             "threads": None if threads is None else int(threads[1]),
                             "commit": None if commit is None else commit[1], "logged": 0})
            continue
        if attempts and " step:" in line and " loss:" in line:
            attempts[-1]["logged"] += 1
        if attempts and (stamp := _timestamp(line)) is not None:
            attempts[-1]["first"] = attempts[-1]["first"] or stamp
            attempts[-1]["last"] = stamp
    result = []
    for a in attempts:
        entry = {"start_step": a["start_step"], "threads": a["threads"], "commit": a["commit"],
                 "wall_s": (a["last"] - a["first"]).total_seconds() if a["first"] and a["last"] else 0.0}
        if log_freq is not None:
            first = (a["start_step"] // log_freq + 1) * log_freq
            entry["last_step"] = first + (a["logged"] - 1) * log_freq if a["logged"] else a["start_step"]
        result.append(entry)
    return result


def kept_steps(attempts: list[dict]) -> list[int]:
    """Per attempt of :func:`training_attempts` (with ``last_step``), how many of its steps the final checkpoint
    holds: the part past the step the next attempt resumed from was redone, and an attempt the next one started
    over from scratch holds none."""
    kept = []
    for index, attempt in enumerate(attempts):
        resumed_at = attempts[index + 1]["start_step"] if index + 1 < len(attempts) else attempt["last_step"]
        kept.append(max(0, min(attempt["last_step"], resumed_at) - attempt["start_step"]))
    return kept


def kept_wall_time(attempts: list[dict]) -> tuple[float, float]:
    """(kept, discarded) wall seconds of :func:`training_attempts`: each attempt's wall time split in proportion
    to its :func:`kept_steps`."""
    kept = discarded = 0.0
    for index, (attempt, useful) in enumerate(zip(attempts, kept_steps(attempts), strict=True)):
        done = attempt["last_step"] - attempt["start_step"]
        share = useful / done if done > 0 else float(index + 1 == len(attempts))
        kept += attempt["wall_s"] * share
        discarded += attempt["wall_s"] * (1 - share)
    return kept, discarded


def checkpoint_commits(attempts: list[dict]) -> list[str]:
    """The project commits whose training steps the final checkpoint holds (``"not recorded"`` for an attempt
    without one); an attempt thrown away by a restart from scratch does not count, and the last always does."""
    last = len(attempts) - 1
    return sorted({attempt["commit"] or "not recorded"
                   for index, (attempt, useful) in enumerate(zip(attempts, kept_steps(attempts), strict=True))
                   if useful > 0 or index == last})


def loss_curve(log_path: str | Path, log_freq: int) -> list[dict[str, float]]:
    """One dict per logged step (``step``, ``loss``, ``lr``, ``updt_s``, ``data_s``, ... as floats), in order."""
    curve: list[dict[str, float]] = []
    next_step = None
    for line_number, line in enumerate(_lines(log_path), start=1):
        if line.startswith(START_MARKER):
            start = _marker_step(line)
            next_step = (start // log_freq + 1) * log_freq
            curve = [point for point in curve if point["step"] <= start]  # steps redone after a resume
            continue
        if " step:" not in line or " loss:" not in line:
            continue
        if next_step is None:
            raise TrainingLogError(f"{log_path}:{line_number}: a training log line before any '{START_MARKER}'.")
        metrics = dict(METRIC.findall(line[line.index(" step:"):]))
        if not _printed_step_matches(metrics["step"], next_step):
            raise TrainingLogError(
                f"{log_path}:{line_number}: expected the line of step {next_step} (log_freq {log_freq}), "
                f"but it prints step:{metrics['step']}."
            )
        point: dict[str, float] = {"step": next_step}
        point.update({key: _number(value) for key, value in metrics.items() if key not in COUNTERS})
        curve.append(point)
        next_step += log_freq
    return curve


def step_timings(output: str) -> list[dict[str, float]]:
    """Every logged step of a ``lerobot-train`` output, in order: the printed ``step``, ``loss``, ``grad_norm``,
    ``updt_s`` and ``data_s``. LeRobot 0.7 logs the preprocessor's time apart (``prep_s``, printed before
    ``updt_s``) and 0.6 inside ``data_s``, so ``data_s`` here is their sum: the same quantity on both releases."""
    rows = []
    for line in output.splitlines():
        if " step:" not in line or "updt_s:" not in line:
            continue
        metrics = {key: _number(value) for key, value in METRIC.findall(line[line.index(" step:"):])}
        rows.append({"step": metrics["step"], "loss": metrics["loss"], "grad_norm": metrics["grdn"],
                     "updt_s": metrics["updt_s"], "data_s": metrics["data_s"] + metrics.get("prep_s", 0.0)})
    return rows
