"""A preset's baseline: cells of another preset's results reported beside its own, on the same protocol.

Controlled runs change one thing from a policy that another preset already trained (issue 19's colour controls:
cpu_robustness's VGDP on press_red_button L0). Training that policy again would cost the same hours for the same
numbers, so the preset names it instead (``"baseline": {"preset": "cpu_robustness", "policies": ["vgdp"]}``) and its
report shows those cells, with Fisher's tests against the new ones, as if the preset had run them. That holds only on
the same protocol: :func:`load_baseline` refuses a baseline whose demonstrations, training budget and base seed,
evaluation, reliance diagnostic or device differ, naming the setting and both values, and a baseline cell trained for
another number of steps than the shared budget or one this preset gives that cell (so a control of one policy
trained longer can stand beside its baseline's shorter training). Only the cells on this preset's own tasks, levels,
depth noises and seeds are taken.
"""

import json
from pathlib import Path

from lerobot_vgdp.study.layout import RUNS_DIR, STUDY_FILE, policy_and_noise
from lerobot_vgdp.study.preset import StudyPreset
from lerobot_vgdp.study.report import CellResult, RunRecord, load_results, load_runs

PROTOCOL = ("demos", "train", "eval", "reliance", "device")


def load_baseline(preset: StudyPreset, output_dir: Path) -> tuple[list[CellResult], list[RunRecord]]:
    """The baseline's cells and runs that this preset's grid covers (none without a baseline)."""
    if preset.baseline is None:
        return [], []
    folder = output_dir.parent / preset.baseline.preset  # results/<baseline> beside results/<preset>
    study_file = folder / STUDY_FILE
    if not study_file.is_file():
        raise ValueError(f"Baseline {preset.baseline.preset!r} of study {preset.name}: no {study_file} (run that "
                         "preset, or copy its committed results folder there).")
    theirs, mine = json.loads(study_file.read_text()), preset.to_json()
    for key in PROTOCOL:
        their_value, my_value = _protocol_value(theirs, key), _protocol_value(mine, key)
        if their_value != my_value:
            raise ValueError(f"Baseline {preset.baseline.preset!r} of study {preset.name} ran another protocol: "
                             f"{key!r} is {their_value!r} there and {my_value!r} here.")
    missing = sorted(set(preset.baseline.policies) - set(theirs.get("policies", {})))
    if missing:
        raise ValueError(f"Baseline {preset.baseline.preset!r} of study {preset.name} has no policy {missing}; it has "
                         f"{sorted(theirs.get('policies', {}))}.")
    budgets: dict[tuple, set[int]] = {}  # per grid point: the shared budget and the budgets of this study's runs
    for run in preset.runs():
        point = (run.task, run.level, run.depth_noise, preset.folder_seed(run))
        budgets.setdefault(point, {preset.train.steps}).add(preset.steps_of(run))

    def covered(policy_label: str, task: str, level: int, seed: int | None) -> bool:
        policy, noise = policy_and_noise(policy_label)
        return policy in preset.baseline.policies and (task, level, noise, seed) in budgets

    runs = [r for r in load_runs(folder / RUNS_DIR) if covered(r.policy, r.task, r.level, r.seed)]
    for run in runs:
        noise = policy_and_noise(run.policy)[1]
        trained, expected = (run.train or {}).get("steps"), budgets[(run.task, run.level, noise, run.seed)]
        if trained is not None and trained not in expected:  # a cell of the baseline may have had its own budget
            raise ValueError(f"Baseline {preset.baseline.preset!r} of study {preset.name}: {run.key} trained "
                             f"{trained} steps, this study's cell {' or '.join(map(str, sorted(expected)))}.")
    results = [r for r in load_results(folder / RUNS_DIR) if covered(r.policy, r.task, r.level, r.seed)]
    return results, runs


def _protocol_value(study: dict, key: str):
    """A protocol setting of a ``study.json``; the training seeds are the grid's, not the protocol's."""
    value = study.get(key)
    return {k: v for k, v in value.items() if k != "seeds"} if key == "train" else value
