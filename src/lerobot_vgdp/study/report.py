"""Robustness-study report: success per task × level × split, IID vs OOD gap, relative dispersion (paper Table I).

Everything here but :func:`load_results` and :func:`write_report` is a pure function of a list of
:class:`CellResult`. Success rates are LeRobot's ``pc_success`` (percent); a relative dispersion is a fraction
(``std / mean``, population std, ``ddof=0``), ``None`` where it is undefined: fewer than two tasks (levels), or a
mean success of 0. The paper does not say which std it uses; its Table I follows from its rounded Tables II-III
with neither the population nor the sample std, so the choice here is the plain definition.

- Cross-task dispersion: each task's success averaged over levels (paper Fig. 3a), then std/mean across tasks.
- Cross-level dispersion: each level's success averaged over tasks (paper Table III), then std/mean across levels.

Beside the success cells, a study run by a preset leaves per training a ``train.json`` (steps, wall time, loss
curve, the training config) and a ``reliance.json`` (:mod:`lerobot_vgdp.policy.reliance`); :func:`load_runs` reads
them, and the report adds the training cost, the final loss and the modality reliance of every checkpoint (key
``reliance``; with ``reliance_by_step/<step>.json``, the same of the training's intermediate checkpoints, key
``reliance_over_training`` of the run), the data of paper Fig. 1 (mean success at the highest level against its
IID-OOD gap, key ``fig1``) and which row of the paper's Table V each policy is (from its training config).

The grid is every task, level and split seen in the study. An aggregate (a mean, a dispersion, the mean IID-OOD
gap) is given only when all the cells it covers are present, so that a half-finished study never reports numbers
that silently average different sets of cells; a missing cell shows as ``—`` and is listed under ``missing``.
"""

import json
import statistics
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from lerobot_vgdp.constants import MODALITY_DROPOUT_P, SPLITS, TASK_NAMES
from lerobot_vgdp.geometry.atomic_io import write_bytes_atomically, write_json_atomically
from lerobot_vgdp.study.comparisons import pairwise_tests, pool_seeds
from lerobot_vgdp.study.figures import write_plots
from lerobot_vgdp.study.layout import (
    CELL_INFO,
    CHECKPOINT_STEP_DIR,
    EVAL_INFO,
    RELIANCE_BY_STEP_DIR,
    RELIANCE_RESULT,
    REPORT_JSON,
    REPORT_MD,
    TRAIN_RESULT,
    all_run_dirs,
    parse_run_dir,
    policy_label,
)
from lerobot_vgdp.study.report_markdown import report_markdown
from lerobot_vgdp.study.training_log import checkpoint_commits

RELIANCE_KEYS = ("rgb", "geometry", "vision", "state", "noise")


@dataclass(frozen=True)
class CellResult:
    """The outcome of one ``lerobot-eval`` run of the study.

    Args:
        policy: Policy name given to the study (``--policy NAME=CKPT``).
        task: Task name, one of ``TASK_NAMES``.
        level: Randomization level (0, 1, 2).
        split: ``"iid"`` or ``"ood"``.
        pc_success: Success rate in percent (``overall.pc_success`` of ``eval_info.json``).
        n_episodes: Episodes evaluated (``overall.n_episodes``).
        seed: Training seed of the checkpoint, None for the study's base seed (or a cell of given checkpoints).
        outcomes: Success (1) or not (0) of each episode, in episode order (empty where not recorded).
        eval_seed: Seed of the first evaluation episode: cells of one ``eval_seed`` ran on the same scenes.
        step: Training step of the checkpoint where it is a learning curve's earlier point (``step-<s>/``); None
            for the run's last checkpoint.
    """

    policy: str
    task: str
    level: int
    split: str
    pc_success: float
    n_episodes: int
    seed: int | None = None
    outcomes: tuple[int, ...] = ()
    eval_seed: int | None = None
    step: int | None = None


def _episode_outcomes(info: dict) -> tuple[int, ...]:
    """Each episode's success from LeRobot's ``per_task`` metrics (one task per evaluation here)."""
    tasks = info.get("per_task") or []
    return tuple(int(bool(value)) for task in tasks for value in task.get("metrics", {}).get("successes", []))


def _evaluation_seed(path: Path, info: dict) -> int | None:
    """The first episode's seed: a preset's ``vgdp_study`` record, or the ``cell.json`` of a given checkpoint's."""
    if "vgdp_study" in info:
        return info["vgdp_study"].get("seed")
    cell = path.parent / CELL_INFO
    return json.loads(cell.read_text()).get("seed") if cell.is_file() else None


def load_results(runs_dir: str | Path) -> list[CellResult]:
    """Reads every ``<split>/eval_info.json`` of every run folder (:mod:`~lerobot_vgdp.study.layout`) under
    ``runs_dir``, and those of its learning curve's earlier checkpoints; a cell with depth noise is policy
    ``<policy>+<noise>``."""
    results = []
    for directory in all_run_dirs(runs_dir):
        policy, task, level, noise, seed = parse_run_dir(directory)
        last = [(path, None) for path in sorted(directory.glob(f"*/{EVAL_INFO}"))]
        curve = [(path, int(path.parent.parent.name.removeprefix(CHECKPOINT_STEP_DIR)))
                 for path in sorted(directory.glob(f"{CHECKPOINT_STEP_DIR}*/*/{EVAL_INFO}"))]
        for path, step in [*last, *curve]:
            info = json.loads(path.read_text())
            outcomes = _episode_outcomes(info)
            results.append(CellResult(
                policy=policy_label(policy, noise), task=task, level=level, split=path.parent.name,
                pc_success=float(info["overall"]["pc_success"]), n_episodes=int(info["overall"]["n_episodes"]),
                seed=seed, outcomes=outcomes if len(outcomes) == int(info["overall"]["n_episodes"]) else (),
                eval_seed=_evaluation_seed(path, info), step=step,
            ))
    return results


@dataclass(frozen=True)
class RunRecord:
    """What a preset's study measured on one training besides success (``train.json``, ``reliance.json``).

    Args:
        policy, task, level: The run (``policy`` as in :class:`CellResult`).
        seed: Its training seed, None for the study's base seed.
        train: Content of ``train.json``, or None when the study did not train it (checkpoints given).
        reliance: Content of ``reliance.json``, or None before that stage ran.
        reliance_by_step: Content of ``reliance_by_step/<step>.json`` by step (the intermediate checkpoints).
        eval_commits: The project commits its evaluations ran from (``vgdp_study.commit`` of each split's
            ``eval_info.json``).
    """

    policy: str
    task: str
    level: int
    train: dict | None
    reliance: dict | None
    reliance_by_step: dict[int, dict] = field(default_factory=dict)
    seed: int | None = None
    eval_commits: tuple[str, ...] = ()

    @property
    def key(self) -> str:
        """``<policy>/<task>/L<level>``, and ``/seed<s>`` for another seed than the base one."""
        return f"{self.policy}/{self.task}/L{self.level}" + ("" if self.seed is None else f"/seed{self.seed}")


def load_runs(runs_dir: str | Path) -> list[RunRecord]:
    """Reads the ``<policy>/<task>/level<L>/[depth_noise-<name>/]{train,reliance}.json`` files under ``runs_dir``."""
    records = []
    for directory in all_run_dirs(runs_dir):
        files = {name: directory / name for name in (TRAIN_RESULT, RELIANCE_RESULT)}
        if not any(path.is_file() for path in files.values()):
            continue
        content = {name: json.loads(path.read_text()) if path.is_file() else None for name, path in files.items()}
        policy, task, level, noise, seed = parse_run_dir(directory)
        by_step = {int(path.stem): json.loads(path.read_text())
                   for path in sorted((directory / RELIANCE_BY_STEP_DIR).glob("*.json"))}
        eval_commits = sorted({json.loads(path.read_text()).get("vgdp_study", {}).get("commit") or "not recorded"
                               for path in directory.glob(f"*/{EVAL_INFO}")})
        records.append(RunRecord(
            policy=policy_label(policy, noise), task=task, level=level, train=content[TRAIN_RESULT],
            reliance=content[RELIANCE_RESULT], reliance_by_step=by_step, seed=seed, eval_commits=tuple(eval_commits),
        ))
    return records


def paper_row(train_config: dict | None) -> str | None:
    """The row of the paper's Table V a training config is (None for variants outside that table)."""
    policy = (train_config or {}).get("policy") or {}
    encoder = policy.get("encoder", "vgdp")
    if policy.get("state_dropout_p", 0.0) > 0 or policy.get("fusion_output_norm", False):
        return None  # the paper never drops the state, nor normalizes the fused feature
    if encoder != "vgdp":
        return {"rgb": "DP (RGB-only)", "pointcloud": "DP3 (PC-only)"}.get(encoder)
    dropout = policy.get("modality_dropout", True)
    if dropout and policy.get("modality_dropout_p", MODALITY_DROPOUT_P) != MODALITY_DROPOUT_P:
        return None  # the paper drops at 0.2 wherever it drops
    if policy.get("fusion", "cross_attention") != "cross_attention":
        return {"concat": "attention→concat", "early": "attention→early fusion"}.get(policy["fusion"])
    if not dropout:
        return "w/o Dropout"
    return "VGDP" if policy.get("fusion_residual", True) else "w/o Residual"


def _run_summary(record: RunRecord) -> dict:
    train = record.train or {}
    curve = train.get("loss_curve") or []
    steps = train.get("steps")
    tail = [point["loss"] for point in curve[-max(1, len(curve) // 10):]]  # last tenth: one noisy batch misleads
    summary = {
        "key": record.key, "policy": record.policy, "task": record.task, "level": record.level, "seed": record.seed,
        "paper_row": paper_row(train.get("train_config")), "steps": steps, "wall_s": train.get("wall_s"),
        "s_per_step": train["wall_s"] / steps if steps and train.get("wall_s") else None,
        "epochs": _epochs(steps, train.get("batch_size"), train.get("dataset")),
        "final_loss": statistics.fmean(tail) if tail else None,
        "hardware": train.get("hardware"), "dataset": train.get("dataset"),
        "commits": _training_commits(train),
        "eval_commits": list(record.eval_commits),
        "threads": sorted({a["threads"] for a in train.get("attempts", []) if a.get("threads")}),
    }
    if record.reliance is not None:
        summary["reliance"] = _reliance_summary(record.reliance)
    if record.reliance_by_step:
        final = {steps: record.reliance} if steps and record.reliance is not None else {}
        summary["reliance_over_training"] = [
            {"step": step, **_reliance_summary(reliance)}
            for step, reliance in sorted({**record.reliance_by_step, **final}.items())
        ]
    return summary


def _reliance_summary(reliance: dict) -> dict:
    summary = {key: reliance.get(key) for key in RELIANCE_KEYS}
    start = reliance.get("at_episode_start") or {}
    summary["at_episode_start"] = ({key: start.get(key) for key in (*RELIANCE_KEYS, "demonstrated", "condition_scale")}
                                   if start else None)
    summary["removal"] = reliance.get("removal")
    summary["condition_scale"] = reliance.get("condition_scale")
    summary["opening_probe_r2"] = (reliance.get("opening_probe") or {}).get("r2")
    return summary


def _epochs(steps: int | None, batch_size: int | None, dataset: dict | None) -> float | None:
    """Passes over the demonstration frames the training made (samples drawn / frames)."""
    frames = (dataset or {}).get("frames")
    return steps * batch_size / frames if steps and batch_size and frames else None


def _training_commits(train: dict) -> list[str]:
    """The commits behind the checkpoint: from the attempts where they carry their steps (a result written before
    ``checkpoint_commits`` listed also the attempts a restart threw away), else the recorded ``commit``."""
    attempts = train.get("attempts") or []
    if attempts and all("last_step" in attempt for attempt in attempts):
        return checkpoint_commits(attempts)
    value = train.get("commit")
    return [] if value is None else [value] if isinstance(value, str) else list(value)


def _fig1(report: dict) -> dict:
    """Paper Fig. 1 per policy at the study's highest level: mean of IID and OOD success, and their gap."""
    level = max(report["levels"])
    points = {}
    for policy, entry in report["policies"].items():
        iid, ood = (entry["splits"][s]["level_mean"][level] for s in SPLITS)
        if iid is not None and ood is not None:
            points[policy] = {"mean_success": (iid + ood) / 2, "iid_ood_gap": iid - ood}
    return {"level": level, "points": points}


def relative_dispersion(values: Sequence[float]) -> float | None:
    """Population std / mean of ``values``; ``None`` for a single value or a mean of 0 (every cell failed)."""
    if len(values) < 2:  # one task (level) has no spread to measure; 0 would read as "perfectly stable"
        return None
    mean = statistics.fmean(values)
    return statistics.pstdev(values) / mean if mean > 0 else None


def _mean(values: Iterable[float | None]) -> float | None:
    values = list(values)
    return None if not values or None in values else statistics.fmean(values)


def _ordered_tasks(tasks: Iterable[str]) -> list[str]:
    # The suite's own order (TASK_NAMES), so reports of different studies line up row by row.
    tasks = set(tasks)
    return [name for name in TASK_NAMES if name in tasks] + sorted(tasks - set(TASK_NAMES))


def _split_summary(success: dict[str, dict[int, float | None]], tasks: list[str], levels: list[int]) -> dict:
    """Means and dispersions of one policy × split; ``success[task][level]`` is ``None`` for a missing cell."""
    task_mean = {task: _mean(success[task][level] for level in levels) for task in tasks}
    level_mean = {level: _mean(success[task][level] for task in tasks) for level in levels}
    complete = None not in task_mean.values()
    return {
        "success": success,
        "task_mean": task_mean,
        "level_mean": level_mean,
        "mean": _mean(task_mean.values()),
        "cross_task_dispersion": relative_dispersion(list(task_mean.values())) if complete else None,
        "cross_level_dispersion": relative_dispersion(list(level_mean.values())) if complete else None,
    }


def _iid_ood_gap(splits: dict[str, dict], tasks: list[str], levels: list[int]) -> dict:
    """IID minus OOD success (percentage points) per task × level, and its mean over the grid."""
    iid, ood = splits["iid"]["success"], splits["ood"]["success"]
    gap = {
        task: {
            level: None if iid[task][level] is None or ood[task][level] is None else iid[task][level] - ood[task][level]
            for level in levels
        }
        for task in tasks
    }
    return {"per_cell": gap, "mean": _mean(value for row in gap.values() for value in row.values())}


def build_report(results: Sequence[CellResult], runs: Sequence[RunRecord] = ()) -> dict:
    """The study's tables as one JSON-ready dict (see the module docstring for what each number means).

    Levels are int keys here and string keys once dumped to JSON (``report.json``).
    """
    if not results:
        raise ValueError("No study results to report: no eval_info.json found under the study's runs folder.")
    base_seeds = {(run.train or {}).get("seed") for run in runs if run.seed is None} - {None}
    base_seed = base_seeds.pop() if len(base_seeds) == 1 else None
    by_seed = [result for result in results if result.step is None]
    curve_points = [result for result in results if result.step is not None]
    results, seed_rows = pool_seeds(by_seed, base_seed)
    seen = {(r.policy, r.task, r.level, r.split): r for r in results}
    policies = sorted({r.policy for r in results})
    tasks = _ordered_tasks(r.task for r in results)
    levels = sorted({r.level for r in results})
    splits = [split for split in SPLITS if any(r.split == split for r in results)]

    def success(policy: str, split: str) -> dict[str, dict[int, float | None]]:
        cells = {task: {level: seen.get((policy, task, level, split)) for level in levels} for task in tasks}
        return {task: {lv: None if c is None else c.pc_success for lv, c in row.items()} for task, row in cells.items()}

    report = {"tasks": tasks, "levels": levels, "splits": splits, "policies": {}}
    for policy in policies:
        per_split = {split: _split_summary(success(policy, split), tasks, levels) for split in splits}
        entry = {"splits": per_split}
        if len(splits) == 2:
            entry["iid_ood_gap"] = _iid_ood_gap(per_split, tasks, levels)
        report["policies"][policy] = entry
    report["missing"] = [
        {"policy": p, "task": t, "level": lv, "split": s}
        for p in policies for t in tasks for lv in levels for s in splits if (p, t, lv, s) not in seen
    ]
    report["cells"] = [_cell_record(r) for r in results]
    if len(results) != len(by_seed):
        report["cells_by_seed"] = [_cell_record(r) for r in by_seed]
    report["seeds"] = seed_rows
    report["comparisons"] = pairwise_tests(by_seed)
    if curve_points:
        report["curves"] = learning_curves(curve_points, by_seed, runs, base_seed)
    if set(SPLITS) <= set(splits):
        report["fig1"] = _fig1(report)
    report["runs"] = [_run_summary(record) for record in runs]
    report["reliance"] = {run["key"]: run["reliance"] for run in report["runs"] if "reliance" in run}
    return report


def learning_curves(points: Sequence[CellResult], finals: Sequence[CellResult], runs: Sequence[RunRecord],
                    base_seed: int | None) -> dict:
    """Success against the training step of every cell with a learning curve (its earlier checkpoints' ``points``
    and its last checkpoint among ``finals``, at the run's steps), seeds pooled per step, and the pairwise
    comparisons at each step."""
    trained = {(run.policy, run.task, run.level, run.seed): (run.train or {}).get("steps") for run in runs}
    curved = {(p.policy, p.task, p.level, p.split) for p in points}
    ends = [replace(cell, step=trained.get((cell.policy, cell.task, cell.level, cell.seed)))
            for cell in finals if (cell.policy, cell.task, cell.level, cell.split) in curved]
    cells = [*points, *(cell for cell in ends if cell.step is not None)]
    rows: dict[tuple, list] = {}
    for step in sorted({cell.step for cell in cells}):
        for pooled in pool_seeds([cell for cell in cells if cell.step == step], base_seed)[0]:
            rows.setdefault((pooled.policy, pooled.task, pooled.level, pooled.split), []).append(
                {"step": step, "pc_success": pooled.pc_success, "n_episodes": pooled.n_episodes})
    comparisons = [{**test, "step": step} for step in sorted({cell.step for cell in cells})
                   for test in pairwise_tests([cell for cell in cells if cell.step == step])]
    return {"cells": [{"policy": policy, "task": task, "level": level, "split": split, "points": found}
                      for (policy, task, level, split), found in sorted(rows.items())],
            "comparisons": comparisons}


def _cell_record(result: CellResult) -> dict:
    """A cell in ``report.json``: its numbers, without the episodes' outcomes (they stay in ``eval_info.json``)."""
    record = asdict(result)
    record.pop("outcomes")
    return record


def write_report(output_dir: str | Path, report: dict, runs: Sequence[RunRecord] = ()) -> list[Path]:
    """Writes ``report.json``, ``report.md`` and the plots into ``output_dir`` atomically; returns their paths."""
    output_dir = Path(output_dir)
    json_path, md_path = output_dir / REPORT_JSON, output_dir / REPORT_MD
    write_json_atomically(json_path, report)
    write_bytes_atomically(md_path, report_markdown(report).encode())
    train_records = {r.key: r.train for r in runs if r.train is not None}
    return [json_path, md_path, *write_plots(report, train_records, output_dir)]
