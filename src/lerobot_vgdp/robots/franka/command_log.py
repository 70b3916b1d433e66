"""An append-only record of what reached the Franka (``--robot.command_log_path=commands.jsonl``).

One JSON object per line and per ``send_action`` that commanded the arm::

    {"t": 12.345, "measured": [8 floats], "requested": [8 floats], "sent": [8 floats]}

``t`` is ``time.monotonic()`` (s), ``measured`` the state the clamps were applied around (the latest
observation), ``requested`` what the caller (policy, teleoperator, replay) asked for and ``sent`` the
targets after the joint-limit and step clamps, all in ``MOTOR_NAMES`` order (rad, gripper width in m).
It is the audit trail to read after a session with the real arm ("what did the policy ask, what did the
arm get") and what the end-to-end tests check the safety limits against.

The file is opened for appending (earlier sessions are kept) and line-buffered, so every completed
``send_action`` is on disk even when the process dies right after it; a reader skips a torn last line.
"""

import json
import time
from pathlib import Path

import numpy as np


class CommandLog:
    """Appends one JSON line per commanded step to ``path`` (created with its parent folder)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "a", buffering=1, encoding="utf-8")  # noqa: SIM115  (open across calls, closed in close())

    def write(self, measured: np.ndarray, requested: np.ndarray, sent: np.ndarray) -> None:
        record = {
            "t": time.monotonic(),
            "measured": measured.tolist(),
            "requested": requested.tolist(),
            "sent": sent.tolist(),
        }
        self._file.write(json.dumps(record) + "\n")

    def close(self) -> None:
        self._file.close()


def read_command_log(path: Path) -> list[dict]:
    """The complete records of a command log, in order (a torn last line, from a crash, is skipped)."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    records = []
    for number, line in enumerate(lines, start=1):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError as error:
            if number == len(lines):
                break  # the process died mid-write; everything before this line is complete
            raise ValueError(f"Command log {path}: line {number} is not JSON ({error}).") from error
    return records
