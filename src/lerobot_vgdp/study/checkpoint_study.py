"""Runs the robustness study: one ``lerobot-eval`` subprocess per policy × task × level × split.

Each cell is evaluated into a hidden ``.<split>.partial`` folder next to its final folder and renamed into place
only after ``lerobot-eval`` succeeded, so a cell folder holding ``eval_info.json`` is always a complete run
(``lerobot-eval`` writes that file non-atomically). A rerun of an interrupted study skips those cells and redoes
the rest. Next to ``eval_info.json`` the runner writes ``cell.json`` (the checkpoint and settings of the run), so a
rerun with other settings into the same folder fails instead of mixing runs, and adds to ``eval_info.json`` where the
numbers came from (``vgdp_study``: the command, its wall time, the hardware and the project commit).

Policies and envs are reached only through ``lerobot-eval``: this module never imports the policy or MuJoCo.
"""

import json
import logging
import os
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lerobot_vgdp.constants import CAMERA_FAULTS, LEVELS, SPLITS, TASK_NAMES, check_choices
from lerobot_vgdp.geometry.atomic_io import write_json_atomically
from lerobot_vgdp.study.commands import lerobot_eval_command
from lerobot_vgdp.study.layout import CELL_INFO, EVAL_INFO, EVAL_LOG, RUNS_DIR, cell_dir
from lerobot_vgdp.study.processes import StudyStepError, cli_command, exclusive_use, log_tail, run_logged
from lerobot_vgdp.study.provenance import measurement_record

# A policy name becomes a folder name; keep it to characters that are safe in paths on every OS.
POLICY_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Cell:
    """One evaluation of the study.

    Args:
        policy: Policy name (a key of ``StudyConfig.policies``).
        task: Task name.
        level: Randomization level.
        split: ``"iid"`` or ``"ood"``.
    """

    policy: str
    task: str
    level: int
    split: str

    def __str__(self) -> str:
        return f"{self.policy}/{self.task}/L{self.level}/{self.split}"


@dataclass
class StudyConfig:
    """What the study evaluates and where it writes.

    Args:
        policies: Policy name → checkpoint folder (a ``pretrained_model`` folder holding ``config.json``).
        output_dir: Study folder; cells go to ``runs/<policy>/<task>/level<L>/<split>/``, the report to its root.
        tasks: Tasks of the ``vgdp_franka`` suite.
        levels: Randomization levels (0, 1, 2).
        splits: ``"iid"`` and/or ``"ood"``.
        episodes: Episodes per cell (``--eval.n_episodes``).
        image_size: Camera image side in pixels (``--env.image_size``); must match what the policy was trained on.
        episode_length: Steps per episode (``--env.episode_length``); None = each task's own length.
        device: Torch device of the policy (``--policy.device``).
        seed: ``lerobot-eval``'s ``--seed`` (the episodes' scene seeds start from it); None = its default. A study
            preset's ``eval.seed`` here gives the episodes of that preset's cells.
        camera_fault: ``--env.camera_fault``: ``"none"``, or the camera stream that fails for every episode
            (``"rgb"``, ``"depth"``), to measure the policies acting on the other modality.
        eval_command: Command prefix that runs ``lerobot-eval``; default the one installed next to this Python.
    """

    policies: dict[str, str | Path]
    output_dir: str | Path
    tasks: list[str] = field(default_factory=lambda: list(TASK_NAMES))
    levels: list[int] = field(default_factory=lambda: list(LEVELS))
    splits: list[str] = field(default_factory=lambda: list(SPLITS))
    episodes: int = 50
    image_size: int = 128
    episode_length: int | None = None
    device: str = "cpu"
    seed: int | None = None
    camera_fault: str = "none"
    eval_command: list[str] = field(default_factory=lambda: cli_command("lerobot-eval"))

    def __post_init__(self):
        if not self.policies:
            raise ValueError("The study needs at least one --policy NAME=CKPT.")
        self.policies = {name: _checked_checkpoint(name, path) for name, path in self.policies.items()}
        self.output_dir = Path(self.output_dir)
        check_choices("--tasks", self.tasks, TASK_NAMES)
        check_choices("--levels", self.levels, LEVELS)
        check_choices("--splits", self.splits, SPLITS)
        for name in ("episodes", "image_size", "episode_length"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int) or value < 1):
                raise ValueError(f"--{name.replace('_', '-')} must be a positive integer, got {value!r}.")
        if self.seed is not None and (not isinstance(self.seed, int) or self.seed < 0):
            raise ValueError(f"--seed must be a non-negative integer, got {self.seed!r}.")
        if self.camera_fault not in CAMERA_FAULTS:
            raise ValueError(f"--camera-fault must be one of {list(CAMERA_FAULTS)}, got {self.camera_fault!r}.")
        if not self.eval_command:
            raise ValueError("--eval-command must not be empty.")

    @property
    def runs_dir(self) -> Path:
        return self.output_dir / RUNS_DIR

    def cells(self) -> list[Cell]:
        return [
            Cell(policy, task, level, split)
            for policy in self.policies for task in self.tasks for level in self.levels for split in self.splits
        ]


def _checked_checkpoint(name: str, path: str | Path) -> Path:
    if not POLICY_NAME.fullmatch(name):
        raise ValueError(
            f"--policy {name}={path}: NAME must be letters, digits, '_', '.' or '-' (it names the policy's folder)."
        )
    path = Path(path).expanduser().resolve()
    if not (path / "config.json").is_file():
        what = "has no config.json" if path.is_dir() else "does not exist"
        raise ValueError(
            f"--policy {name}={path}: the checkpoint folder {what}; expected a lerobot-train "
            "'.../checkpoints/<step>/pretrained_model' folder."
        )
    return path


class StudyCellError(StudyStepError):
    """A ``lerobot-eval`` run of the study failed; the message quotes the end of its log."""


# Settings a cell records only where they differ from these defaults, so cells evaluated before they existed match.
OPTIONAL_SETTINGS = {"seed": None, "camera_fault": "none"}


def eval_arguments(config: StudyConfig, cell: Cell, output_dir: Path) -> list[str]:
    """The ``lerobot-eval`` command line of one cell, evaluated into ``output_dir``."""
    return lerobot_eval_command(
        config.policies[cell.policy], cell.task, cell.level, cell.split, image_size=config.image_size,
        episodes=config.episodes, device=config.device, output_dir=output_dir, seed=config.seed,
        episode_length=config.episode_length, camera_fault=config.camera_fault, program=config.eval_command,
    )


def _cell_settings(config: StudyConfig, cell: Cell) -> dict[str, Any]:
    return {
        **vars(cell),
        "checkpoint": str(config.policies[cell.policy]),
        "episodes": config.episodes,
        "image_size": config.image_size,
        "episode_length": config.episode_length,
        **{name: getattr(config, name) for name, default in OPTIONAL_SETTINGS.items()
           if getattr(config, name) != default},
    }


def _check_done_cell(final_dir: Path, settings: dict[str, Any]) -> None:
    """A finished cell must come from the same settings, or the report would mix two different studies."""
    info_path = final_dir / CELL_INFO
    if not info_path.is_file():  # evaluated by hand into the layout: nothing to compare against
        return
    previous = {**OPTIONAL_SETTINGS, **json.loads(info_path.read_text())}
    current = {**OPTIONAL_SETTINGS, **settings}
    changed = {key: (previous.get(key), value) for key, value in current.items() if previous.get(key) != value}
    if changed:
        details = ", ".join(f"{key}: {old!r} then, {new!r} now" for key, (old, new) in changed.items())
        raise ValueError(
            f"Cell {final_dir} was evaluated with other settings ({details}); "
            "use another --output-dir or delete that folder."
        )


def _replace_paths(value: Any, old: str, new: str) -> Any:
    if isinstance(value, str):
        return new + value[len(old):] if value.startswith(old) else value
    if isinstance(value, list):
        return [_replace_paths(item, old, new) for item in value]
    if isinstance(value, dict):
        return {key: _replace_paths(item, old, new) for key, item in value.items()}
    return value


def _run_cell(config: StudyConfig, cell: Cell, final_dir: Path) -> None:
    """Evaluates one cell into its partial folder, then moves the folder into place."""
    partial_dir = final_dir.with_name(f".{final_dir.name}.partial")
    shutil.rmtree(partial_dir, ignore_errors=True)  # left by an interrupted run
    partial_dir.mkdir(parents=True)
    log_path = partial_dir / EVAL_LOG
    began = time.monotonic()
    try:
        run_logged(eval_arguments(config, cell, partial_dir), log_path, f"lerobot-eval of {cell}", threads=None)
    except StudyStepError as error:
        raise StudyCellError(str(error)) from error
    info_path = partial_dir / EVAL_INFO
    if not info_path.is_file():
        raise StudyCellError(f"lerobot-eval of {cell} failed (no {EVAL_INFO} written); full log: {log_path}\n"
                             f"{log_tail(log_path)}")
    # lerobot-eval records absolute video paths, which must point into the final folder after the rename.
    info = _replace_paths(json.loads(info_path.read_text()), str(partial_dir), str(final_dir))
    threads = os.environ.get("OMP_NUM_THREADS")
    info["vgdp_study"] = {"seed": config.seed, "camera_fault": config.camera_fault,
                          **measurement_record(eval_arguments(config, cell, final_dir), time.monotonic() - began,
                                               int(threads) if threads and threads.isdigit() else None)}
    write_json_atomically(info_path, info)
    write_json_atomically(partial_dir / CELL_INFO, _cell_settings(config, cell))
    # A folder without eval_info.json at the final path is no finished cell (e.g. made by hand): replace it.
    shutil.rmtree(final_dir, ignore_errors=True)
    os.replace(partial_dir, final_dir)


def run_study(config: StudyConfig) -> list[Cell]:
    """Evaluates every cell of ``config`` that has no ``eval_info.json`` yet; returns the cells it evaluated."""
    with exclusive_use(config.output_dir):  # two studies would delete each other's partial cells
        folders = {cell: cell_dir(config.runs_dir, cell.policy, cell.task, cell.level, cell.split)
                   for cell in config.cells()}
        done = [cell for cell, folder in folders.items() if (folder / EVAL_INFO).is_file()]
        for cell in done:  # check every finished cell first: a settings mismatch fails before any long run
            _check_done_cell(folders[cell], _cell_settings(config, cell))
        todo = [cell for cell in folders if cell not in done]
        logger.info(f"Study {config.output_dir}: {len(folders)} cells, {len(done)} already done, "
                    f"{len(todo)} to evaluate.")
        for index, cell in enumerate(todo, start=1):
            logger.info(f"[{index}/{len(todo)}] lerobot-eval {cell}")
            _run_cell(config, cell, folders[cell])
        return todo
