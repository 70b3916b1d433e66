"""The loss curve of a ``lerobot-train`` run, read back from its log.

LeRobot logs one line per ``log_freq`` steps (``step:1K smpl:32K ep:900 epch:22.8 loss:0.071 grdn:0.5 lr:2.9e-04
updt_s:0.9 data_s:0.3 ...`` plus the policy's own metrics). It prints the step and sample counters rounded
(``1K`` for 1000..1499), so the exact step is reconstructed: the study writes ``START_MARKER <step>`` before
each (re)started training, and the k-th line after it is step ``first multiple of log_freq above start`` +
``(k-1)·log_freq``. A line whose printed step disagrees with that is an error, not a silently shifted curve.
"""

import re
from pathlib import Path

START_MARKER = "# vgdp-study: training starts at step"
METRIC = re.compile(r"([A-Za-z_/]+):(-?[0-9.]+(?:e[-+]?[0-9]+)?[KMBTQ]?)(?=\s|$)")
SUFFIXES = {"": 1, "K": 1e3, "M": 1e6, "B": 1e9, "T": 1e12, "Q": 1e15}
# Rounded counters: exact values come from the step, not from the printed text.
COUNTERS = {"step", "smpl", "ep"}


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


def loss_curve(log_path: str | Path, log_freq: int) -> list[dict[str, float]]:
    """One dict per logged step (``step``, ``loss``, ``lr``, ``updt_s``, ``data_s``, ... as floats), in order."""
    curve: list[dict[str, float]] = []
    next_step = None
    for line_number, line in enumerate(Path(log_path).read_text(errors="replace").splitlines(), start=1):
        if line.startswith(START_MARKER):
            start = int(line.removeprefix(START_MARKER).strip())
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
