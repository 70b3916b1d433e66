"""Study presets: the paper's §IV protocol as one JSON file (``lerobot_vgdp/configs/study/<name>.json`` ships).

A preset names the tasks, levels and splits, the demonstrations of each task × level, the policy variants (each a
``lerobot-train --config_path`` file plus optional extra arguments), the training budget every variant shares, the
evaluation and the modality-reliance diagnostic; optional keys add depth noise, training seeds, sub-grids, learning
curves, another env and a baseline. The format, key by key: docs/study.md ("The preset file"). Paths inside a preset
are relative to the preset file. Every key is checked when the preset is loaded; an unknown or missing key is an error
naming the key and the file.
"""

import json
from dataclasses import asdict, dataclass, field, fields, replace
from itertools import product
from pathlib import Path
from typing import Any

from lerobot_vgdp.configs import PRESET_DIR
from lerobot_vgdp.constants import DEPTH_NOISE_NAMES, LEVELS, SPLITS, TASK_NAMES, check_choices
from lerobot_vgdp.envs.metaworld_tasks import task_names as metaworld_task_names

FRANKA_ENV, METAWORLD_ENV = "vgdp_franka", "vgdp_metaworld"


class PresetError(ValueError):
    """A preset file that cannot be run: the message names the file and the key."""


@dataclass(frozen=True)
class DemoSpec:
    """Scripted-expert demonstrations of each task × level (IID split), shared by every policy.

    Args:
        episodes: Successful episodes per task × level.
        image_size: RGB-D image side in pixels (also the evaluation's ``--env.image_size``).
        seed: Seed of the first episode (``vgdp-generate-demos --seed``).
    """

    episodes: int
    image_size: int
    seed: int = 0


@dataclass(frozen=True)
class TrainSpec:
    """The training budget every policy variant gets (``lerobot-train`` arguments).

    Args:
        steps: Optimizer steps.
        batch_size: Batch size.
        seed: Training seed (``--seed``).
        save_freq: Checkpoint interval in steps; a killed training resumes from its last checkpoint.
        log_freq: Log interval in steps (the loss curve's resolution).
        num_workers: Data-loader workers.
        args: Extra ``lerobot-train`` arguments applied to every variant (after its config file).
        seeds: Training seeds of the grid (default: ``seed`` alone); ``seed`` is the one with the plain layout.
    """

    steps: int
    batch_size: int
    seed: int = 1000
    save_freq: int = 500
    log_freq: int = 25
    num_workers: int = 0
    args: tuple[str, ...] = ()
    seeds: tuple[int, ...] = ()

    @property
    def all_seeds(self) -> tuple[int, ...]:
        return self.seeds or (self.seed,)


@dataclass(frozen=True)
class CellSpec:
    """One sub-grid of ``"cells"``; None takes the preset's value.

    Args:
        tasks, levels, policies, depth_noise, seeds: The axes this sub-grid narrows.
        steps: Training steps of its runs (None: ``train.steps``).
    """

    tasks: tuple[str, ...] | None = None
    levels: tuple[int, ...] | None = None
    policies: tuple[str, ...] | None = None
    depth_noise: tuple[str, ...] | None = None
    seeds: tuple[int, ...] | None = None
    steps: int | None = None


@dataclass(frozen=True)
class BaselineSpec:
    """Cells of another preset's results reported beside this preset's own (``study/baseline.py``).

    Args:
        preset: The other preset's name; its results are read from ``results/<preset>`` beside this preset's.
        policies: Its variants to report, on this preset's tasks, levels, depth noises and seeds.
    """

    preset: str
    policies: tuple[str, ...]


@dataclass(frozen=True, order=True)
class Run:
    """One training of a study grid and what it is measured on (``steps``: None for the preset's ``train.steps``)."""

    policy: str
    task: str
    level: int
    depth_noise: str = "none"
    seed: int = 1000
    steps: int | None = None

    def __str__(self) -> str:
        noise = "" if self.depth_noise == "none" else f"/depth_noise-{self.depth_noise}"
        return f"{self.policy}/{self.task}/L{self.level}{noise}/seed{self.seed}"


@dataclass(frozen=True)
class EvalSpec:
    """Closed-loop evaluation of each checkpoint on its level's splits (``lerobot-eval``).

    Args:
        episodes: Episodes per split.
        seed: Seed of the first episode (``--seed``); disjoint from the demonstrations' seeds.
        episode_length: Steps per episode; None = each task's own length.
        checkpoints: Training steps whose checkpoint of every run is evaluated too, a learning curve (see the
            module docstring); the last checkpoint always is.
    """

    episodes: int
    seed: int = 1_000_000
    episode_length: int | None = None
    checkpoints: tuple[int, ...] = ()


@dataclass(frozen=True)
class RelianceSpec:
    """The modality-reliance diagnostic on held-out expert episodes (``vgdp-reliance``).

    Args:
        episodes: Held-out IID episodes recorded per task × level (never trained on).
        frames: Frames sampled evenly from them.
        seed: Seed of the first held-out episode; disjoint from the demonstrations' seeds.
    """

    episodes: int = 4
    frames: int = 48
    seed: int = 100_000


@dataclass(frozen=True)
class PolicySpec:
    """One policy variant: a ``lerobot-train --config_path`` file plus extra arguments.

    Args:
        config: Path of the training config (absolute once loaded).
        args: Extra ``lerobot-train`` arguments of this variant.
    """

    config: Path
    args: tuple[str, ...] = ()


@dataclass(frozen=True)
class StudyPreset:
    """A whole study (see the module docstring for the file format).

    Args:
        name: Preset name; results go to ``results/<name>/`` by default.
        description: One line for the report.
        tasks, levels, splits: The grid.
        demos, train, eval, reliance: The stages' settings.
        policies: Variant name → its training config; every variant gets the same demos, seed and budget.
        device: Torch device of training and evaluation.
        depth_noise: Depth-sensor error models (``--env.depth_noise``), one more axis of the grid.
        cells: Sub-grids whose union is the grid (see the module docstring); empty: the whole product.
        baseline: Another preset's cells to report beside this one's (None: none). It trains nothing, so it is
            not part of ``study.json``.
        env: The benchmark, ``FRANKA_ENV`` or ``METAWORLD_ENV`` (``--env.type`` of the evaluation).
    """

    name: str
    tasks: tuple[str, ...]
    levels: tuple[int, ...]
    splits: tuple[str, ...]
    demos: DemoSpec
    train: TrainSpec
    eval: EvalSpec
    policies: dict[str, PolicySpec]
    reliance: RelianceSpec = field(default_factory=RelianceSpec)
    description: str = ""
    device: str = "cpu"
    depth_noise: tuple[str, ...] = ("none",)
    cells: tuple[CellSpec, ...] = ()
    baseline: BaselineSpec | None = None
    env: str = FRANKA_ENV

    def runs(self) -> list[Run]:
        """Every training of the study, in the order the study does them (each once)."""
        grids = self.cells or (CellSpec(),)
        runs: dict[tuple, Run] = {}
        for index, cell in enumerate(grids):
            steps = None if cell.steps in (None, self.train.steps) else cell.steps
            axes = (cell.seeds or self.train.all_seeds, cell.depth_noise or self.depth_noise, cell.tasks or self.tasks,
                    cell.levels or self.levels, cell.policies or tuple(self.policies))
            for seed, noise, task, level, policy in product(*axes):  # the policy varies fastest
                run = Run(policy, task, level, noise, seed, steps)
                earlier = runs.setdefault((policy, task, level, noise, seed), run)
                if earlier.steps != steps:
                    raise PresetError(f"Study {self.name}: cells[{index}] trains {run} for {self.steps_of(run)} "
                                      f"steps, an earlier cell for {self.steps_of(earlier)}.")
        return list(runs.values())

    def steps_of(self, run: Run) -> int:
        """The training steps of ``run``."""
        return self.train.steps if run.steps is None else run.steps

    def curve_steps(self, run: Run) -> tuple[int, ...]:
        """The steps of ``run``'s checkpoints evaluated before its last one (``eval.checkpoints``)."""
        return tuple(step for step in self.eval.checkpoints if step < self.steps_of(run))

    def folder_seed(self, run: Run) -> int | None:
        """The seed ``run``'s folders are named by (:func:`~lerobot_vgdp.study.layout.run_dir`): None for the base."""
        return None if run.seed == self.train.seed else run.seed

    def to_json(self) -> dict[str, Any]:
        """The resolved preset, recorded with the results (``study.json``) to detect a changed study."""
        content = asdict(self)
        content.pop("baseline")  # what is reported beside the study, not what it trains
        content["policies"] = {  # the config's content, not its path: an edited config is a changed study
            name: {"config": spec.config.name, "config_content": json.loads(spec.config.read_text()),
                   "args": list(spec.args)}
            for name, spec in self.policies.items()
        }
        if self.depth_noise == ("none",):  # absent, as in the study.json of studies from before this axis existed
            content.pop("depth_noise")
        if not self.cells:  # likewise for the newer axes
            content.pop("cells")
        for cell in content.get("cells", []):
            if cell["steps"] is None:
                cell.pop("steps")
        if not self.train.seeds:
            content["train"].pop("seeds")
        if not self.eval.checkpoints:
            content["eval"].pop("checkpoints")
        if self.env == FRANKA_ENV:
            content.pop("env")
        return json.loads(json.dumps(content, default=str))


def preset_path(name_or_path: str | Path) -> Path:
    """A preset file: an existing path, or a shipped preset's name (``vgdp-configs list``)."""
    path = Path(name_or_path)
    if path.suffix == ".json" or path.exists():
        if not path.is_file():
            raise PresetError(f"Study file {path} does not exist.")
        return path.resolve()
    candidate = PRESET_DIR / f"{name_or_path}.json"
    if not candidate.is_file():
        known = sorted(p.stem for p in PRESET_DIR.glob("*.json")) if PRESET_DIR.is_dir() else []
        raise PresetError(
            f"Unknown preset {str(name_or_path)!r}: no {candidate}. Known presets: {known or 'none found'}; "
            "or pass the path of a study JSON file."
        )
    return candidate


def load_preset(name_or_path: str | Path) -> StudyPreset:
    """Reads and checks a preset file (see the module docstring)."""
    path = preset_path(name_or_path)
    try:
        raw = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise PresetError(f"Study file {path} is not valid JSON: {error}") from error
    where = f"study file {path}"
    _check_keys(raw, StudyPreset, where)
    env = raw.get("env", FRANKA_ENV)
    if env not in (FRANKA_ENV, METAWORLD_ENV):
        raise PresetError(f"{where}: 'env' must be {FRANKA_ENV!r} or {METAWORLD_ENV!r}, got {env!r}.")
    policies = raw.get("policies") or {}
    if not isinstance(policies, dict) or not policies:
        raise PresetError(f"{where}: 'policies' must map at least one variant name to {{'config': ...}}.")
    preset = StudyPreset(
        name=_typed(raw, "name", str, where),
        description=raw.get("description", ""),
        tasks=_choices(raw, "tasks", TASK_NAMES if env == FRANKA_ENV else tuple(metaworld_task_names()), where),
        levels=_choices(raw, "levels", LEVELS, where),
        splits=_choices(raw, "splits", SPLITS, where),
        demos=_section(raw, "demos", DemoSpec, where),
        train=_section(raw, "train", TrainSpec, where),
        eval=_section(raw, "eval", EvalSpec, where),
        reliance=_section(raw, "reliance", RelianceSpec, where) if "reliance" in raw else RelianceSpec(),
        policies={name: _policy(name, spec, path.parent, where) for name, spec in policies.items()},
        device=raw.get("device", "cpu"),
        depth_noise=_choices(raw, "depth_noise", DEPTH_NOISE_NAMES, where) if "depth_noise" in raw else ("none",),
        env=env,
    )
    single = (preset.levels, preset.splits, preset.depth_noise)
    if env == METAWORLD_ENV and single != ((0,), ("iid",), ("none",)):
        raise PresetError(f"{where}: Meta-World has one level, one split and no depth-noise model: 'levels', 'splits' "
                          f"and 'depth_noise' must be [0], ['iid'] and ['none'], got {[list(v) for v in single]}.")
    cells = tuple(_cell(index, cell, preset, where) for index, cell in enumerate(raw.get("cells") or []))
    baseline = _baseline(raw["baseline"], preset, f"{where}, section 'baseline'") if "baseline" in raw else None
    uncheckpointed = [step for step in preset.eval.checkpoints if step < 1 or step % preset.train.save_freq]
    if uncheckpointed:
        raise PresetError(f"{where}, section 'eval': 'checkpoints' {uncheckpointed} are not positive multiples of "
                          f"train.save_freq = {preset.train.save_freq}, so no checkpoint is saved there.")
    return replace(preset, cells=cells, baseline=baseline)


def _baseline(raw: Any, preset: StudyPreset, where: str) -> BaselineSpec:
    _check_keys(raw, BaselineSpec, where)
    name, policies = _typed(raw, "preset", str, where), _typed(raw, "policies", list, where)
    if name == preset.name:
        raise PresetError(f"{where}: 'preset' must name another preset than {name!r}.")
    if not policies or not all(isinstance(p, str) for p in policies):
        raise PresetError(f"{where}: 'policies' must list variant names of preset {name!r}, got {policies!r}.")
    shared = sorted(set(policies) & set(preset.policies))
    if shared:
        raise PresetError(f"{where}: {shared} would name both this preset's variants and the baseline's; rename "
                          "this preset's.")
    return BaselineSpec(preset=name, policies=tuple(policies))


def _cell(index: int, raw: Any, preset: StudyPreset, where: str) -> CellSpec:
    """A ``"cells"`` entry, each axis a subset of the preset's own."""
    where = f"{where}, cells[{index}]"
    _check_keys(raw, CellSpec, where)
    axes = {"tasks": preset.tasks, "levels": preset.levels, "policies": tuple(preset.policies),
            "depth_noise": preset.depth_noise, "seeds": preset.train.all_seeds}
    steps = raw.get("steps")
    if steps is not None and (not isinstance(steps, int) or isinstance(steps, bool) or steps < 1):
        raise PresetError(f"{where}: 'steps' must be a positive integer, got {steps!r}.")
    return CellSpec(**{axis: _choices(raw, axis, allowed, where) for axis, allowed in axes.items() if axis in raw},
                    steps=steps)


def _check_keys(raw: Any, cls: type, where: str) -> None:
    if not isinstance(raw, dict):
        raise PresetError(f"{where}: expected a JSON object for {cls.__name__}, got {type(raw).__name__}.")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise PresetError(f"{where}: unknown key(s) {unknown}; expected some of {sorted(known)}.")


def _typed(raw: dict, key: str, kind: type, where: str) -> Any:
    if key not in raw:
        raise PresetError(f"{where}: missing key {key!r}.")
    value = raw[key]
    if not isinstance(value, kind) or isinstance(value, bool) and kind is int:
        raise PresetError(f"{where}: {key!r} must be a {kind.__name__}, got {value!r}.")
    return value


def _choices(raw: dict, key: str, choices: tuple, where: str) -> tuple:
    values = _typed(raw, key, list, where)
    try:
        check_choices(repr(key), values, choices)
    except ValueError as error:
        raise PresetError(f"{where}: {error}") from None
    return tuple(values)


def _section(raw: dict, key: str, cls: type, where: str) -> Any:
    section = raw.get(key)
    if section is None:
        raise PresetError(f"{where}: missing section {key!r}.")
    where = f"{where}, section {key!r}"
    _check_keys(section, cls, where)
    values = {}
    for spec in fields(cls):
        if spec.name not in section:
            continue
        value = section[spec.name]
        if spec.name == "args":
            value = _arguments(value, where)
        elif spec.name in ("seeds", "checkpoints"):
            if (not isinstance(value, list) or not value or len(set(value)) != len(value)
                    or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in value)):
                raise PresetError(f"{where}: {spec.name!r} must list distinct non-negative integers, got {value!r}.")
            value = tuple(value)
        elif value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 0):
            raise PresetError(f"{where}: {spec.name!r} must be a non-negative integer, got {value!r}.")
        values[spec.name] = value
    try:
        return cls(**values)
    except TypeError as error:  # a required field is missing
        raise PresetError(f"{where}: {error}") from error


def _policy(name: str, spec: Any, base: Path, where: str) -> PolicySpec:
    where = f"{where}, policy {name!r}"
    if not name.replace("_", "").replace("-", "").isalnum():
        raise PresetError(f"{where}: a variant name may hold letters, digits, '_' and '-' (it names a folder).")
    _check_keys(spec, PolicySpec, where)
    config = (base / _typed(spec, "config", str, where)).resolve()
    if not config.is_file():
        raise PresetError(f"{where}: training config {config} does not exist.")
    return PolicySpec(config=config, args=_arguments(spec.get("args", []), where))


def _arguments(value: Any, where: str) -> tuple[str, ...]:
    """Extra ``lerobot-train`` arguments (a preset's, or one variant's)."""
    if not isinstance(value, list) or not all(isinstance(a, str) and a.startswith("--") for a in value):
        raise PresetError(f"{where}: 'args' must be a list of '--key=value' strings, got {value!r}.")
    return tuple(value)
