"""Robustness study on the simulated Franka suite (paper §IV): train, evaluate and report, resumably.

    vgdp-study --preset cpu [--output-dir results/cpu] [--work-dir outputs/study/cpu] [--threads 2]

runs a whole preset (``configs/study/<name>.json`` or a path, see :mod:`lerobot_vgdp.study.preset`): the IID
demonstrations of each task × level, one ``lerobot-train`` per policy variant on them, ``lerobot-eval`` of each
checkpoint on the level's IID and OOD scenes and the modality-reliance diagnostic, then the report. Small results go
to ``--output-dir`` (default ``results/<preset>``, meant to be committed), datasets and checkpoints to
``--work-dir``. Rerunning the command resumes: see :mod:`lerobot_vgdp.study.preset_study`.

Given checkpoints instead of a preset, it only evaluates:

    vgdp-study --policy vgdp=outputs/vgdp/checkpoints/last/pretrained_model --policy dp=outputs/dp/... \
        [--tasks close_box stack_cube] [--levels 0 1 2] [--splits iid ood] [--episodes 50] [--image-size 128] \
        [--episode-length N] [--device cuda] [--seed N] [--camera-fault rgb|depth] [--output-dir outputs/study]
    vgdp-study --report-only --output-dir outputs/study
    vgdp-study --front-page README.md --studies cpu cpu_robustness    # the README's one table of every study

Cells already evaluated (``<output-dir>/runs/<policy>/<task>/level<L>/<split>/eval_info.json``) are skipped, so
rerunning the same command resumes an interrupted study. The report covers every finished cell of ``--output-dir``
(success per task × level × split, IID-OOD gap, relative dispersion std/mean across tasks and across levels); it is
written to ``<output-dir>/report.md`` and ``report.json`` and printed.
"""

import argparse
import json
import logging
import os
import shlex
from pathlib import Path

from lerobot_vgdp.constants import CAMERA_FAULTS, LEVELS, SPLITS, TASK_NAMES
from lerobot_vgdp.study.baseline import load_baseline
from lerobot_vgdp.study.checkpoint_study import StudyCellError, StudyConfig, run_study
from lerobot_vgdp.study.layout import REPORT_JSON, RESULTS_DIR, RUNS_DIR, STUDY_FILE
from lerobot_vgdp.study.preset import PresetError, StudyPreset, load_preset
from lerobot_vgdp.study.preset_study import PresetStudy, eval_result
from lerobot_vgdp.study.processes import StudyInUseError, StudyStepError
from lerobot_vgdp.study.provenance import code_marks, code_states, project_commit
from lerobot_vgdp.study.readme import (
    begin_marker,
    end_marker,
    front_section,
    marked_blocks,
    readme_section,
    update_readme,
)
from lerobot_vgdp.study.report import (
    build_report,
    load_results,
    load_runs,
    report_markdown,
    write_report,
)


def parse_policy(text: str) -> tuple[str, str]:
    """``NAME=CKPT`` → ``(NAME, CKPT)``; argparse reports a bad one as a ``--policy`` error."""
    name, sep, checkpoint = text.partition("=")
    if not sep or not name or not checkpoint:
        raise argparse.ArgumentTypeError(f"expected NAME=CKPT (e.g. vgdp=.../pretrained_model), got {text!r}")
    return name, checkpoint


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vgdp-study", description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default=None, metavar="NAME|FILE",
                        help="run a whole study: configs/study/NAME.json (e.g. smoke, cpu, paper) or a study file")
    parser.add_argument("--work-dir", type=Path, default=None,
                        help="with --preset: datasets, checkpoints and logs (default outputs/study/<preset>)")
    parser.add_argument("--threads", type=int, default=None,
                        help="threads per subprocess (default: the environment's OMP_NUM_THREADS or all cores)")
    parser.add_argument("--policy", action="append", type=parse_policy, default=[], metavar="NAME=CKPT",
                        help="a policy to evaluate: its name in the report = its pretrained_model folder (repeatable)")
    parser.add_argument("--tasks", nargs="+", default=list(TASK_NAMES), metavar="TASK",
                        help=f"default: all of {' '.join(TASK_NAMES)}")
    parser.add_argument("--levels", nargs="+", type=int, default=list(LEVELS), metavar="LEVEL")
    parser.add_argument("--splits", nargs="+", default=list(SPLITS), metavar="SPLIT")
    parser.add_argument("--episodes", type=int, default=50, help="episodes per cell")
    parser.add_argument("--image-size", type=int, default=128, help="as the policies were trained on")
    parser.add_argument("--episode-length", type=int, default=None, help="steps per episode (default: the task's)")
    parser.add_argument("--device", default="cpu", help="torch device of the policies")
    parser.add_argument("--seed", type=int, default=None,
                        help="lerobot-eval's --seed (default its own); a preset's eval.seed gives its cells' episodes")
    parser.add_argument("--camera-fault", default="none", choices=CAMERA_FAULTS,
                        help="a camera stream that fails in every episode (--env.camera_fault)")
    parser.add_argument("--output-dir", type=Path, default=None,
                        help="results and report (default results/<preset> with --preset, else outputs/study)")
    parser.add_argument("--eval-command", type=shlex.split, default=None,
                        help="command that runs lerobot-eval (default: the lerobot-eval next to this Python)")
    parser.add_argument("--report-only", action="store_true", help="only (re)write the report of --output-dir")
    parser.add_argument("--readme", type=Path, default=None,
                        help="also regenerate the results section of this README (between its vgdp-study markers)")
    parser.add_argument("--front-page", type=Path, default=None, metavar="PAGE",
                        help="rewrite PAGE's one table across --studies (from results/<study>/report.json)")
    parser.add_argument("--studies", nargs="+", default=[], metavar="NAME", help="the studies of --front-page")
    parser.add_argument("--allow-dirty", action="store_true",
                        help="with --preset: run from a checkout with uncommitted changes (recorded as <commit>+dirty)")
    return parser


def _config(parser: argparse.ArgumentParser, args: argparse.Namespace) -> StudyConfig:
    names = [name for name, _ in args.policy]
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        parser.error(f"--policy: the name {duplicates[0]!r} is given twice; each policy needs its own NAME.")
    optional = {} if args.eval_command is None else {"eval_command": args.eval_command}
    try:
        return StudyConfig(
            policies=dict(args.policy), output_dir=args.output_dir, tasks=args.tasks, levels=args.levels,
            splits=args.splits, episodes=args.episodes, image_size=args.image_size,
            episode_length=args.episode_length, device=args.device, seed=args.seed, camera_fault=args.camera_fault,
            **optional,
        )
    except ValueError as error:
        parser.error(str(error))


def pending_cells(output_dir: Path, preset: StudyPreset | None) -> list[str]:
    """The preset's cells (run and split) without an ``eval_info.json`` in ``output_dir`` yet."""
    if preset is None:
        return []
    return [f"{run} {split}" for run in preset.runs() for split in preset.splits
            if not eval_result(output_dir, preset, run, split).is_file()]


def _update_page(page: Path, report: dict, output_dir: Path, preset: StudyPreset | None) -> None:
    """Rewrites the marked results section of ``page`` of the preset, or of the one whose ``study.json`` made
    ``output_dir``."""
    study = output_dir / STUDY_FILE
    name = preset.name if preset else (json.loads(study.read_text())["name"] if study.is_file() else output_dir.name)
    blocks = marked_blocks(page.read_text(), name)
    if not blocks:
        raise ValueError(f"it holds no block of preset {name!r}; add the lines {begin_marker(name)!r} and "
                         f"{end_marker(name)!r} where the results go.")
    shown_dir = os.path.relpath(output_dir.resolve(), page.resolve().parent)
    section = readme_section(report, name, shown_dir, output_dir, pending_cells(output_dir, preset), str(page))
    update_readme(page, {"results": section}, name)


def _update_front_page(parser: argparse.ArgumentParser, page: Path, studies: list[str]) -> None:
    """Rewrites the table of every study in ``page`` from the committed reports."""
    paths = {name: Path(RESULTS_DIR) / name / REPORT_JSON for name in studies}
    missing = [str(path) for path in paths.values() if not path.is_file()]
    if not studies or missing:
        parser.error(f"--front-page needs --studies whose reports exist; missing: {missing or 'no --studies'}.")
    try:
        update_readme(page, {"summary": front_section({n: json.loads(p.read_text()) for n, p in paths.items()})},
                      ", ".join(studies))
    except (OSError, ValueError) as error:
        raise SystemExit(f"--front-page {page}: {error}") from error
    print(f"{page}: table of {', '.join(studies)} written.")


def _report(output_dir: Path, readme: Path | None = None, preset: StudyPreset | None = None) -> None:
    """Rebuilds the report of every finished cell under ``output_dir/runs`` (and of the preset's baseline), prints it,
    and updates ``readme``."""
    try:
        baseline_results, baseline_runs = load_baseline(preset, output_dir) if preset else ([], [])
    except ValueError as error:
        raise SystemExit(str(error)) from error
    runs = [*load_runs(output_dir / RUNS_DIR), *baseline_runs]
    report = build_report([*load_results(output_dir / RUNS_DIR), *baseline_results], runs)
    if baseline_runs or baseline_results:
        report["baseline"] = {"preset": preset.baseline.preset, "policies": list(preset.baseline.policies)}
    report["code_marks"] = code_marks(report["runs"])
    report["code_states"] = code_states(report["runs"])
    written = write_report(output_dir, report, runs)
    print(report_markdown(report))
    if readme is not None:
        try:
            _update_page(readme, report, output_dir, preset)
        except (OSError, ValueError) as error:
            raise SystemExit(f"--readme {readme}: {error}") from error
        written.append(readme)
    print("Report written: " + ", ".join(str(path) for path in written))


def _load_preset(parser: argparse.ArgumentParser, name: str) -> StudyPreset:
    try:
        return load_preset(name)
    except PresetError as error:
        parser.error(str(error))


def _run_preset(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.policy:
        parser.error("--preset trains its own policies; it takes no --policy (that mode evaluates checkpoints).")
    if args.seed is not None or args.camera_fault != "none":
        parser.error("--seed and --camera-fault evaluate given checkpoints (--policy); a preset takes its "
                     f"evaluation from its file, got --seed {args.seed} --camera-fault {args.camera_fault}.")
    if args.threads is not None and args.threads < 1:
        parser.error(f"--threads must be a positive integer, got {args.threads}.")
    preset = _load_preset(parser, args.preset)
    commit = project_commit()
    if commit.endswith("+dirty") and not args.allow_dirty:
        parser.error(f"the checkout has uncommitted changes ({commit}): a preset's results must come from a commit "
                     "that others can check out. Commit first (or pass --allow-dirty to record them as dirty).")
    output_dir = args.output_dir or Path(RESULTS_DIR) / preset.name
    work_dir = args.work_dir or Path("outputs") / "study" / preset.name
    protocol = PresetStudy(preset, output_dir, work_dir, args.threads)
    try:
        protocol.run()
    except StudyStepError as error:
        raise SystemExit(f"{error}\nRerun the same command to resume: finished stages are kept.") from error
    except (ValueError, StudyInUseError) as error:  # results of another study in --output-dir, or a busy --work-dir
        raise SystemExit(str(error)) from error
    _report(output_dir, args.readme, preset)


def main(argv: list[str] | None = None) -> None:
    # force: importing LeRobot has already configured the root logger, which would drop these INFO lines
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", force=True)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.front_page is not None:
        _update_front_page(parser, args.front_page, args.studies)
        return
    if args.preset is not None and not args.report_only:
        _run_preset(parser, args)
        return
    preset = _load_preset(parser, args.preset) if args.preset else None
    if args.output_dir is None:
        args.output_dir = Path(RESULTS_DIR) / preset.name if preset else Path("outputs/study")
    if args.report_only:
        if args.policy:
            parser.error("--report-only reads finished cells; it takes no --policy.")
        if not load_results(args.output_dir / RUNS_DIR):
            parser.error(f"--output-dir {args.output_dir} holds no finished cell (runs/*/*/level*/*/eval_info.json).")
        _report(args.output_dir, args.readme, preset)
        return
    config = _config(parser, args)
    try:
        run_study(config)
    except StudyCellError as error:
        raise SystemExit(f"{error}\nRerun the same command to resume: finished cells are kept.") from error
    except (ValueError, StudyInUseError) as error:  # finished cells of other settings, or a busy --output-dir
        raise SystemExit(str(error)) from error
    _report(config.output_dir)


if __name__ == "__main__":
    main()
