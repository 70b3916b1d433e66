"""The paper's §IV protocol, resumable: demonstrations → ``lerobot-train`` → ``lerobot-eval`` (IID, OOD) → reliance.

For each task × level the IID demonstrations are generated once and shared by every variant; each variant is
trained once on them with the preset's seed and step budget, and its checkpoint is evaluated on the level's
IID and OOD scenes and diagnosed for modality reliance on held-out episodes. Two folders:

- ``work_dir`` (large, machine-local): datasets, checkpoints, videos, logs.
  ``demos/<task>/level<L>/{train,heldout}``, ``runs/<policy>/<task>/level<L>/{train/,eval/<split>/,*.log,run.json}``.
- ``output_dir`` (small, committed): ``study.json`` (the preset), and per run
  ``runs/<policy>/<task>/level<L>/{train.json,<split>/eval_info.json,reliance.json}``, then the report. Once a
  training finishes, each checkpoint it saved on its way is diagnosed too (``reliance_by_step/<step>.json``) and
  then deleted, so the report can show how the reliance develops with the steps. Before that, the checkpoints a
  learning curve names (the preset's ``eval.checkpoints``) are evaluated on the same episodes as the last one
  (``step-<s>/<split>/eval_info.json``).

With a preset's ``depth_noise`` axis, a run with noise ``<n>`` other than "none" has its demonstrations recorded
with ``vgdp-generate-demos --depth-noise=<n>`` and is evaluated with ``--env.depth_noise=<n>``; each of its folders
above gets one more component, ``level<L>/depth_noise-<n>/``, so noise-free runs keep the layout above. A run of a
training seed other than the preset's ``train.seed`` (the ``seeds`` axis) gets one more, ``seed-<s>/``; all seeds
of a task × level share its demonstrations.

Resuming: a stage whose result is in ``output_dir`` is never redone, a killed training restarts from its last
checkpoint (``--resume=true``), and finished datasets are reused. Every result of a run carries the ``run_id``
of the training it came from; if a later stage needs a checkpoint that this machine no longer has (a study
continued elsewhere from ``results/`` alone), the run is retrained and its earlier, unreproducible partial
results are replaced, so a run never mixes two trainings. Only one subprocess runs at a time, and only one study
per work dir (a second one is refused while the first runs).
"""

import json
import logging
import shutil
import time
import uuid
from pathlib import Path
from typing import Any

from lerobot_vgdp.geometry.atomic_io import write_json_atomically
from lerobot_vgdp.lerobot_compat import no_experiment_tracker
from lerobot_vgdp.study.commands import flag_unless_none, lerobot_eval_command
from lerobot_vgdp.study.demonstrations import Demonstrations, repo_id
from lerobot_vgdp.study.layout import (
    EVAL_INFO,
    RELIANCE_BY_STEP_DIR,
    RELIANCE_RESULT,
    RUN_RECORD,
    RUNS_DIR,
    STUDY_FILE,
    TRAIN_RESULT,
    curve_point_dir,
    run_dir,
)
from lerobot_vgdp.study.preset import FRANKA_ENV, Run, StudyPreset
from lerobot_vgdp.study.processes import StudyStepError, cli_command, exclusive_use, run_logged
from lerobot_vgdp.study.provenance import hardware, measurement_record, project_commit
from lerobot_vgdp.study.training_log import (
    checkpoint_commits,
    kept_wall_time,
    loss_curve,
    start_marker,
    training_attempts,
)

logger = logging.getLogger(__name__)


def appends_cells(earlier: list[Any], cells: list[Any]) -> bool:
    """Whether ``cells`` is ``earlier`` with more cells appended.

    Appending leaves every earlier run's protocol as it was (a run that two cells give different budgets is refused
    when the preset loads), so the earlier results stay valid and the study may go on in the same folder.
    """
    return bool(earlier) and len(cells) > len(earlier) and cells[:len(earlier)] == earlier


def preset_run_dir(folder: Path, preset: StudyPreset, run: Run) -> Path:
    """A run's folder under a results folder or a work dir (the preset's base seed keeps the plain layout)."""
    return run_dir(Path(folder) / RUNS_DIR, run.policy, run.task, run.level, run.depth_noise, preset.folder_seed(run))


def eval_result(output_dir: Path, preset: StudyPreset, run: Run, split: str, step: int | None = None) -> Path:
    """A run's evaluation on ``split``: of its last checkpoint, or (``step``) of a learning curve's earlier one."""
    return curve_point_dir(preset_run_dir(output_dir, preset, run), step) / split / EVAL_INFO


class PresetStudy:
    """Runs a :class:`StudyPreset` (see the module docstring).

    Args:
        preset: The study.
        output_dir: Results folder (committed).
        work_dir: Datasets, checkpoints and logs.
        threads: Threads per subprocess (OpenMP/MKL/OpenBLAS); None keeps the environment's settings.
    """

    def __init__(self, preset: StudyPreset, output_dir: Path, work_dir: Path, threads: int | None):
        self.preset = preset
        self.output_dir = Path(output_dir)
        self.work_dir = Path(work_dir)
        self.threads = threads
        self.demos = Demonstrations(preset, self.work_dir, threads)

    # ------------------------------------------------------------------ layout
    def runs(self) -> list[Run]:
        return self.preset.runs()

    def result_dir(self, run: Run) -> Path:
        return preset_run_dir(self.output_dir, self.preset, run)

    def run_work_dir(self, run: Run) -> Path:
        return preset_run_dir(self.work_dir, self.preset, run)

    def eval_result(self, run: Run, split: str, step: int | None = None) -> Path:
        return eval_result(self.output_dir, self.preset, run, split, step)

    def checkpoint(self, run: Run) -> Path:
        return self.run_work_dir(run) / "train" / "checkpoints" / "last"

    def expected_results(self, run: Run) -> list[Path]:
        result = self.result_dir(run)
        steps = (*self.preset.curve_steps(run), None)
        evals = [self.eval_result(run, split, step) for step in steps for split in self.preset.splits]
        return [result / TRAIN_RESULT, *evals, result / RELIANCE_RESULT]

    # ------------------------------------------------------------------ the whole study
    def run(self) -> list[Run]:
        """Runs every stage that has no result yet; returns the runs that did any work."""
        with exclusive_use(self.work_dir):
            self._check_study_file()
            todo = [run for run in self.runs() if not all(path.is_file() for path in self.expected_results(run))]
            logger.info(f"Study {self.preset.name}: {len(self.runs())} runs, {len(todo)} with stages left.")
            for index, run in enumerate(todo, start=1):
                logger.info(f"[{index}/{len(todo)}] {run}")
                self.complete_run(run)
            return todo

    def _check_study_file(self) -> None:
        """Results of another preset (or of a changed one) must not be mixed into this folder; appended cells may."""
        path = self.output_dir / STUDY_FILE
        current = self.preset.to_json()
        if path.is_file():
            previous = json.loads(path.read_text())
            if previous == current:
                return
            changed = sorted(k for k in current.keys() | previous.keys() if current.get(k) != previous.get(k))
            extended = set(changed) <= {"cells", "description"} and appends_cells(
                previous.get("cells", []), current.get("cells", []))
            if not extended:
                raise ValueError(
                    f"{self.output_dir} holds results of a different study (changed: {changed}); use another "
                    "--output-dir, or delete it to start over."
                )
            added = len(current["cells"]) - len(previous["cells"])
            logger.info(f"Study {self.preset.name} gained {added} cell(s); the results of its earlier cells stay.")
        self.output_dir.mkdir(parents=True, exist_ok=True)
        write_json_atomically(path, current)

    def complete_run(self, run: Run) -> None:
        """Demonstrations, training, evaluations and reliance of one run, skipping what is already there."""
        train_dataset = self.demos.ensure(run.task, run.level, "train", run.depth_noise)
        train_result = self.result_dir(run) / TRAIN_RESULT
        if self._needs_training(run):
            self.train(run, train_dataset)
        self.evaluate_curve(run)  # before the checkpoints on the way are deleted below
        if self._intermediate_checkpoints(run):
            heldout = self.demos.ensure(run.task, run.level, "heldout", run.depth_noise)
            self.diagnose_reliance_over_training(run, heldout, train_dataset)
        if not train_result.is_file():
            self.publish_training(run, train_dataset)
        run_id = json.loads(train_result.read_text())["run_id"]
        for split in self.preset.splits:
            if not self.eval_result(run, split).is_file():
                self.evaluate(run, split, run_id)
        if not (self.result_dir(run) / RELIANCE_RESULT).is_file():
            heldout = self.demos.ensure(run.task, run.level, "heldout", run.depth_noise)
            self.diagnose_reliance(run, heldout, train_dataset, run_id)

    def _needs_training(self, run: Run) -> bool:
        """Whether the run must be trained (or resumed) on this machine before its missing stages can run."""
        record = self._run_record(run)
        finished = record is not None and self._trained_steps(run) == self.preset.steps_of(run)
        published = self.result_dir(run) / TRAIN_RESULT
        if published.is_file():
            published_id = json.loads(published.read_text())["run_id"]
            if (finished and record["run_id"] == published_id) or all(p.is_file() for p in self.expected_results(run)):
                return False
            logger.warning(f"{run}: the checkpoint of training {published_id} is not on this machine; the run is "
                           "trained again and its partial results are replaced.")
            shutil.rmtree(self.result_dir(run))
        return not finished

    # ------------------------------------------------------------------ training
    def _run_record(self, run: Run) -> dict[str, Any] | None:
        path = self.run_work_dir(run) / RUN_RECORD
        return json.loads(path.read_text()) if path.is_file() else None

    def _trained_steps(self, run: Run) -> int:
        state = self.checkpoint(run) / "training_state" / "training_step.json"
        return json.loads(state.read_text())["step"] if state.is_file() else 0

    def training_config(self, run: Run) -> Path:
        """The variant's training config; on Meta-World a copy without its ``env`` section (a simulated-Franka
        env there is never used: the study evaluates after training), written once into the run's work dir."""
        config = self.preset.policies[run.policy].config
        if self.preset.env == FRANKA_ENV:
            return config
        path = self.run_work_dir(run) / f"{config.stem}_without_env.json"
        content = {key: value for key, value in json.loads(config.read_text()).items() if key != "env"}
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomically(path, content)
        return path

    def train_command(self, run: Run, dataset: Path) -> list[str]:
        p, policy = self.preset, self.preset.policies[run.policy]
        env = ([f"--env.task={run.task}", f"--env.level={run.level}", f"--env.image_size={p.demos.image_size}",
                *flag_unless_none("--env.depth_noise", run.depth_noise)] if p.env == FRANKA_ENV else [])
        return [
            *cli_command("lerobot-train"), f"--config_path={self.training_config(run)}",
            f"--dataset.repo_id={repo_id(run.task, run.level, 'train', run.depth_noise)}",
            f"--dataset.root={dataset}",
            f"--output_dir={self.run_work_dir(run) / 'train'}", f"--steps={p.steps_of(run)}",
            f"--batch_size={p.train.batch_size}", f"--seed={run.seed}", f"--save_freq={p.train.save_freq}",
            f"--log_freq={p.train.log_freq}", f"--num_workers={p.train.num_workers}", "--env_eval_freq=0",
            *no_experiment_tracker(), f"--policy.device={p.device}", "--policy.push_to_hub=false",
            *env, *p.train.args, *policy.args,
        ]

    def train(self, run: Run, dataset: Path) -> None:
        """Trains (or resumes) one run until its last checkpoint holds the preset's step count."""
        work = self.run_work_dir(run)
        record = self._run_record(run)
        start = self._trained_steps(run)
        if record is None or start == 0:  # nothing to resume: start clean (a run killed before its first save)
            shutil.rmtree(work / "train", ignore_errors=True)
            work.mkdir(parents=True, exist_ok=True)
            record = {"run_id": uuid.uuid4().hex[:12], "command": self.train_command(run, dataset)}
            write_json_atomically(work / RUN_RECORD, record)
        steps = self.preset.steps_of(run)
        if start >= steps:
            return
        if start == 0:
            command = record["command"]
        else:
            command = [*cli_command("lerobot-train"),
                       f"--config_path={self.checkpoint(run) / 'pretrained_model' / 'train_config.json'}",
                       "--resume=true"]
        log = work / "train.log"
        with log.open("a") as handle:
            handle.write("\n" + start_marker(start, self.threads, project_commit()) + "\n")  # may follow a cut line
        logger.info(f"lerobot-train {run} from step {start} to {steps} (log: {log})")
        run_logged(command, log, f"lerobot-train of {run}", self.threads, append=True)
        if self._trained_steps(run) != steps:
            raise StudyStepError(f"lerobot-train of {run} exited at step {self._trained_steps(run)}, expected "
                                 f"{steps}; see {log}")

    def _prune_checkpoints(self, run: Run) -> None:
        """Keeps only the final checkpoint (each holds weights, EMA and optimizer state: ~300 MB on CPU configs)."""
        checkpoints = self.run_work_dir(run) / "train" / "checkpoints"
        final = self.checkpoint(run).resolve()
        for folder in checkpoints.iterdir():
            if folder.is_dir() and not folder.is_symlink() and folder.resolve() != final:
                shutil.rmtree(folder)

    def publish_training(self, run: Run, dataset: Path) -> None:
        """Writes ``train.json``: settings, steps, wall time, loss curve, hardware and commit of the training."""
        record = self._run_record(run)
        log = self.run_work_dir(run) / "train.log"
        attempts = training_attempts(log, self.preset.train.log_freq)
        kept_s, discarded_s = kept_wall_time(attempts)
        train_config = self.checkpoint(run) / "pretrained_model" / "train_config.json"
        info = json.loads((dataset / "meta" / "info.json").read_text())
        result = {
            "run_id": record["run_id"],
            "policy": run.policy, "task": run.task, "level": run.level,
            **({} if run.depth_noise == "none" else {"depth_noise": run.depth_noise}),
            "policy_config": self.preset.policies[run.policy].config.name,
            "steps": self._trained_steps(run),
            "batch_size": self.preset.train.batch_size,
            "seed": run.seed,
            "wall_s": kept_s,
            "discarded_wall_s": discarded_s,
            "attempts": attempts,
            "dataset": {"episodes": info["total_episodes"], "frames": info["total_frames"],
                        "image_size": self.preset.demos.image_size, "seed": self.preset.demos.seed},
            "command": record["command"],
            "loss_curve": loss_curve(log, self.preset.train.log_freq),
            "hardware": hardware(threads=None),  # threads and commit of each attempt are in "attempts"
            "commit": checkpoint_commits(attempts),
            "train_config": json.loads(train_config.read_text()),
        }
        self.result_dir(run).mkdir(parents=True, exist_ok=True)
        write_json_atomically(self.result_dir(run) / TRAIN_RESULT, result)

    # ------------------------------------------------------------------ evaluation
    def eval_command(self, run: Run, split: str, output_dir: Path, checkpoint: Path | None = None) -> list[str]:
        p = self.preset
        return lerobot_eval_command(
            (checkpoint or self.checkpoint(run)) / "pretrained_model", run.task, run.level, split,
            image_size=p.demos.image_size, episodes=p.eval.episodes, device=p.device, output_dir=output_dir,
            seed=p.eval.seed, episode_length=p.eval.episode_length, depth_noise=run.depth_noise, env=p.env,
        )

    def evaluate(self, run: Run, split: str, run_id: str, step: int | None = None,
                 checkpoint: Path | None = None) -> None:
        """``lerobot-eval`` of the run's last checkpoint (or of ``checkpoint``, saved at ``step``) on one split;
        publishes its ``eval_info.json``."""
        output = curve_point_dir(self.run_work_dir(run) / "eval", step) / split
        shutil.rmtree(output, ignore_errors=True)  # an interrupted evaluation starts over
        command = self.eval_command(run, split, output, checkpoint)
        at_step = "" if step is None else f" at step {step}"
        logger.info(f"lerobot-eval {run}{at_step} {split} ({self.preset.eval.episodes} episodes)")
        began = time.monotonic()
        log = self.run_work_dir(run) / (f"eval_{split}.log" if step is None else f"eval_step{step}_{split}.log")
        run_logged(command, log, f"lerobot-eval of {run}{at_step} {split}", self.threads)
        info = json.loads((output / EVAL_INFO).read_text())
        info["overall"].pop("video_paths", None)  # videos stay in the work dir; results hold numbers only
        info["vgdp_study"] = {"run_id": run_id, "split": split, "seed": self.preset.eval.seed,
                              "checkpoint_step": self.preset.steps_of(run) if step is None else step,
                              **measurement_record(command, time.monotonic() - began, self.threads),
                              **({} if run.depth_noise == "none" else {"depth_noise": run.depth_noise})}
        final = self.eval_result(run, split, step)
        final.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomically(final, info)

    def evaluate_curve(self, run: Run) -> None:
        """``lerobot-eval`` of each earlier checkpoint of the learning curve whose result is missing."""
        missing = [(step, split) for step in self.preset.curve_steps(run) for split in self.preset.splits
                   if not self.eval_result(run, split, step).is_file()]
        if not missing:
            return
        checkpoints = self._intermediate_checkpoints(run)
        lost = sorted({step for step, _ in missing} - set(checkpoints))
        if lost:
            raise StudyStepError(f"{run}: the learning curve needs the checkpoints at steps {lost}, which "
                                 f"{self.run_work_dir(run) / 'train' / 'checkpoints'} no longer holds; delete "
                                 f"{self.result_dir(run)} to train the run again.")
        run_id = self._run_record(run)["run_id"]
        for step, split in missing:
            self.evaluate(run, split, run_id, step, checkpoints[step])

    # ------------------------------------------------------------------ modality reliance
    def _reliance(self, run: Run, checkpoint: Path, output: Path, heldout: Path, train_dataset: Path, run_id: str,
                  step: int | None = None) -> None:
        """``vgdp-reliance`` of the run's final ``checkpoint`` (or of the one saved at ``step``) on the held-out
        episodes, the opening probe also on the training episodes' first frames; writes ``output``."""
        at_step = "" if step is None else f" at step {step}"
        logger.info(f"vgdp-reliance {run}{at_step}")
        command = [
            *cli_command("vgdp-reliance"), f"--checkpoint={checkpoint / 'pretrained_model'}",
            f"--dataset-root={heldout}",
            f"--repo-id={repo_id(run.task, run.level, 'heldout', run.depth_noise)}",
            f"--frames={self.preset.reliance.frames}", f"--output={output}", f"--run-id={run_id}",
            f"--probe-dataset-root={train_dataset}",
            f"--probe-repo-id={repo_id(run.task, run.level, 'train', run.depth_noise)}",
        ]
        run_logged(command, self.run_work_dir(run) / "reliance.log", f"vgdp-reliance of {run}{at_step}", self.threads,
                   append=step is not None)

    def diagnose_reliance(self, run: Run, heldout: Path, train_dataset: Path, run_id: str) -> None:
        """The reliance of the run's final checkpoint; publishes ``reliance.json``."""
        self._reliance(run, self.checkpoint(run), self.result_dir(run) / RELIANCE_RESULT, heldout, train_dataset,
                       run_id)

    def _intermediate_checkpoints(self, run: Run) -> dict[int, Path]:
        """The checkpoints a finished training saved on its way, by step (the final one excluded)."""
        folder = self.run_work_dir(run) / "train" / "checkpoints"
        if self._trained_steps(run) != self.preset.steps_of(run) or not folder.is_dir():
            return {}
        final = self.checkpoint(run).resolve()
        return {int(path.name): path for path in sorted(folder.iterdir())
                if path.name.isdigit() and path.resolve() != final and (path / "pretrained_model").is_dir()}

    def diagnose_reliance_over_training(self, run: Run, heldout: Path, train_dataset: Path) -> None:
        """``vgdp-reliance`` of each intermediate checkpoint (``reliance_by_step/<step>.json``, skipping steps
        already published), then keeps only the final checkpoint: how the reliance develops with training."""
        run_id = self._run_record(run)["run_id"]
        for step, checkpoint in self._intermediate_checkpoints(run).items():
            output = self.result_dir(run) / RELIANCE_BY_STEP_DIR / f"{step}.json"
            if not output.is_file():
                self._reliance(run, checkpoint, output, heldout, train_dataset, run_id, step)
        self._prune_checkpoints(run)
