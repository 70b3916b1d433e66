"""Where a study keeps what: every file and folder name of a results folder and a work dir, in one place.

A results folder (``results/<preset>/``, committed) holds ``study.json`` (the preset it was made by), the report
(``report.json``, ``report.md``, ``plots/``) and per training ``runs/<policy>/<task>/level<L>/`` with ``train.json``,
``reliance.json``, ``reliance_by_step/<step>.json`` and ``<split>/eval_info.json`` (plus ``cell.json`` for
evaluations of given checkpoints); a learning curve's earlier checkpoints have theirs in ``step-<s>/<split>/``.
A run with depth noise keeps its results one ``depth_noise-<name>`` folder below its noise-free twin, and a run of
another training seed than the preset's base seed one ``seed-<s>`` folder more.
"""

from pathlib import Path

RESULTS_DIR = "results"  # a preset's results folder is results/<preset> of the repository, committed
STUDY_FILE = "study.json"
REPORT_JSON = "report.json"
REPORT_MD = "report.md"
RUNS_DIR = "runs"
EVAL_INFO = "eval_info.json"
TRAIN_RESULT = "train.json"
RELIANCE_RESULT = "reliance.json"
RELIANCE_BY_STEP_DIR = "reliance_by_step"  # <step>.json per intermediate checkpoint, beside reliance.json
CELL_INFO = "cell.json"
EVAL_LOG = "eval.log"
RUN_RECORD = "run.json"  # in the work dir: the id and command of a training
LOCK_FILE = ".vgdp-study.lock"
DEPTH_NOISE_DIR = "depth_noise-"
SEED_DIR = "seed-"
CHECKPOINT_STEP_DIR = "step-"  # a run's checkpoint evaluated before its last one (a learning curve's point)


def run_dir(runs_dir: Path, policy: str, task: str, level: int, depth_noise: str = "none",
            seed: int | None = None) -> Path:
    """Where one training's results live; with depth noise, one ``depth_noise-<name>`` folder further down, and for
    a seed other than the study's base seed (None) one ``seed-<s>`` folder more."""
    level_dir = runs_dir / policy / task / f"level{level}"
    noise_dir = level_dir if depth_noise == "none" else level_dir / f"{DEPTH_NOISE_DIR}{depth_noise}"
    return noise_dir if seed is None else noise_dir / f"{SEED_DIR}{seed}"


def cell_dir(runs_dir: Path, policy: str, task: str, level: int, split: str, depth_noise: str = "none",
             seed: int | None = None) -> Path:
    """Where a cell's ``lerobot-eval`` result lives."""
    return run_dir(runs_dir, policy, task, level, depth_noise, seed) / split


def curve_point_dir(run_dir: Path, step: int | None) -> Path:
    """Where the evaluations of a run's checkpoint at ``step`` live (None: its last checkpoint, the run itself)."""
    return run_dir if step is None else run_dir / f"{CHECKPOINT_STEP_DIR}{step}"


def all_run_dirs(runs_dir: str | Path) -> list[Path]:
    """Every run folder under ``runs_dir``, whatever its noise and seed."""
    runs_dir = Path(runs_dir)
    patterns = ("*/*/level*", f"*/*/level*/{DEPTH_NOISE_DIR}*", f"*/*/level*/{SEED_DIR}*",
                f"*/*/level*/{DEPTH_NOISE_DIR}*/{SEED_DIR}*")
    return sorted(path for pattern in patterns for path in runs_dir.glob(pattern) if path.is_dir())


def parse_run_dir(path: Path) -> tuple[str, str, int, str, int | None]:
    """(policy, task, level, depth noise, seed or None for the base seed) of a :func:`run_dir`."""
    seed = int(path.name.removeprefix(SEED_DIR)) if path.name.startswith(SEED_DIR) else None
    noise_dir = path if seed is None else path.parent
    noise = noise_dir.name.removeprefix(DEPTH_NOISE_DIR) if noise_dir.name.startswith(DEPTH_NOISE_DIR) else "none"
    level_dir = noise_dir if noise == "none" else noise_dir.parent
    return level_dir.parent.parent.name, level_dir.parent.name, int(level_dir.name.removeprefix("level")), noise, seed


def policy_label(policy: str, depth_noise: str) -> str:
    """The policy's name in the report: a run with depth noise is ``<policy>+<noise>`` (a variant name cannot hold
    a ``+``)."""
    return policy if depth_noise == "none" else f"{policy}+{depth_noise}"


def policy_and_noise(label: str) -> tuple[str, str]:
    """The policy and depth noise a report name (:func:`policy_label`) stands for."""
    policy, _, noise = label.partition("+")
    return policy, noise or "none"
