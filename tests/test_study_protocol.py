"""vgdp-study --preset: preset checks, the training-log parser, and (slow) the smoke preset for real: demos →
lerobot-train → lerobot-eval → vgdp-reliance → report, killed mid-run and resumed, and resumed from results alone."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lerobot_vgdp.configs import PRESET_DIR
from lerobot_vgdp.study.preset import PresetError, load_preset
from lerobot_vgdp.study.training_log import (
    START_MARKER,
    TrainingLogError,
    loss_curve,
    step_timings,
    training_attempts,
)

ROOT = Path(__file__).resolve().parents[1]
SMOKE_RESULTS = ["train.json", "iid/eval_info.json", "ood/eval_info.json", "reliance.json"]


def write_study(tmp_path: Path, **changes) -> Path:
    study = json.loads((PRESET_DIR / "smoke.json").read_text())
    study["policies"] = {name: {**spec, "config": str(PRESET_DIR / spec["config"])}
                         for name, spec in study["policies"].items()}
    for key, value in changes.items():
        section, _, field = key.partition("__")
        if field:
            study[section][field] = value
        elif value is None:
            study.pop(section)
        else:
            study[section] = value
    path = tmp_path / "study.json"
    path.write_text(json.dumps(study))
    return path


def test_shipped_presets_load_with_the_papers_grid():
    cpu = load_preset("cpu")
    assert cpu.tasks == ("close_box",) and cpu.levels == (0, 2) and cpu.splits == ("iid", "ood")
    assert set(cpu.policies) == {"vgdp", "dp", "dp3", "vgdp_no_dropout"} and cpu.eval.episodes == 50
    paper = load_preset("paper")
    assert len(paper.policies) == 8 and paper.demos.episodes == 100 and paper.demos.image_size == 256
    assert paper.eval.episodes * len(paper.splits) == 200
    assert load_preset("smoke").train.steps < 10
    experiment = load_preset("cpu_state_dropout")  # comparable with the cpu study's vgdp L0: only the policy differs
    assert (experiment.demos, experiment.train, experiment.eval, experiment.reliance) == (
        cpu.demos, cpu.train, cpu.eval, cpu.reliance)
    assert experiment.policies["vgdp_state_dropout"].config == cpu.policies["vgdp"].config
    assert experiment.policies["vgdp_state_dropout"].args == ("--policy.state_dropout_p=0.2",)


def test_the_documented_preset_example_loads(tmp_path):
    """docs/study.md's example of the format is a preset: a renamed or dropped key would fail here."""
    example = re.search(r"\*\*The preset file\*\*.*?```json\n(.*?)```", (ROOT / "docs" / "study.md").read_text(), re.S)
    study = json.loads(example.group(1))
    (tmp_path / "study").mkdir()
    for spec in study["policies"].values():  # its config paths are relative to the shipped presets' folder
        shutil.copy(PRESET_DIR / spec["config"], tmp_path / Path(spec["config"]).name)
    path = tmp_path / "study" / "example.json"
    path.write_text(json.dumps(study))
    preset = load_preset(path)
    cpu = load_preset("cpu")
    assert (preset.tasks, preset.levels, preset.splits) == (cpu.tasks, cpu.levels, cpu.splits)
    assert (preset.demos, preset.eval, preset.reliance) == (cpu.demos, cpu.eval, cpu.reliance)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"tasks": ["open_door"]}, "'tasks' must list distinct values of"),
        ({"levels": [0, 0]}, "'levels' must list distinct values"),
        ({"train__steps": -1}, "section 'train': 'steps' must be a non-negative integer, got -1"),
        ({"train__args": ["num_points=3"]}, "'args' must be a list of '--key=value' strings"),
        ({"eval": None}, "missing section 'eval'"),
        ({"demos": {"image_size": 64}}, "section 'demos'"),
        ({"train__learning_rate": 1.0}, "unknown key(s) ['learning_rate']"),
        ({"policies": {"vgdp": {"config": "nowhere.json"}}}, "training config"),
        ({"policies": {"a/b": {"config": "x.json"}}}, "a variant name may hold"),
        ({"policies": {}}, "'policies' must map at least one variant"),
    ],
)
def test_bad_presets_are_rejected_naming_the_key(tmp_path, changes, message):
    with pytest.raises(PresetError, match="study file .*study.json") as error:
        load_preset(write_study(tmp_path, **changes))
    assert message in str(error.value)


def test_unknown_preset_lists_the_known_ones(capsys):
    with pytest.raises(PresetError, match=r"Unknown preset 'nope'.*'cpu'.*'smoke'"):
        load_preset("nope")
    from lerobot_vgdp.cli.study import main

    for argv in (["--preset", "nope"], ["--preset", "nope", "--report-only"]):  # a usage error, not a traceback
        with pytest.raises(SystemExit) as stop:
            main(argv)
        assert stop.value.code == 2
        assert "Unknown preset 'nope'" in capsys.readouterr().err


def test_loss_curve_reconstructs_rounded_steps_and_drops_steps_redone_after_a_resume(tmp_path):
    line = "INFO 2026-12-16 ot_train.py:641 step:{shown} smpl:32K ep:9 epch:0.23 loss:{loss} lr:1.6e-05 updt_s:2.0"
    log = tmp_path / "train.log"
    log.write_text("\n".join([
        f"{START_MARKER} 0",
        line.format(shown="500", loss=0.9), line.format(shown="1K", loss=0.5),
        line.format(shown="2K", loss=0.4),  # step 1500, lost when the run was killed before its checkpoint
        "Training:  77%|███████▋  | 1540/2000 [04:29<01:20,  3.70s/step]" + f"{START_MARKER} 1000",  # killed mid-line
        "Training:  50%|█████ | 1000/2000 [00:33<02:40, 3.22s/step]",
        line.format(shown="2K", loss=0.3), line.format(shown="2K", loss=0.2),
    ]) + "\n")
    curve = loss_curve(log, log_freq=500)
    assert [(p["step"], p["loss"]) for p in curve] == [(500, 0.9), (1000, 0.5), (1500, 0.3), (2000, 0.2)]
    assert curve[0]["lr"] == 1.6e-05 and "smpl" not in curve[0]

    log.write_text(f"{START_MARKER} 0\n" + line.format(shown="750", loss=1.0) + "\n")
    with pytest.raises(TrainingLogError, match="expected the line of step 500 .* prints step:750"):
        loss_curve(log, log_freq=500)


def test_step_timings_read_the_same_data_time_from_lerobot_06_and_07_lines():
    # verbatim lines of LeRobot 0.6.1 and 0.7.1 (0.7 prints data_s, prep_s, updt_s in that order)
    output = "\n".join([
        "INFO 2026-12-17 22:58:57 ot_train.py:641 step:700 smpl:22K ep:975 epch:24.37 loss:0.069 grdn:1.326 "
        "lr:1.9e-04 updt_s:0.491 data_s:0.094 smp/s:55 rgb_dropped:0.000 geometry_dropped:0.000",
        "Training:  47%|████▋     | 701/1500 [06:58<09:49,  1.36step/s]",
        "INFO 2026-12-17 20:45:05 ot_train.py:887 step:1K smpl:800 ep:23 epch:0.57 loss:1.066 grdn:2.480 "
        "lr:3.9e-05 data_s:0.638 prep_s:0.139 updt_s:3.926 step_s:4.712 smp/s:7 rgb_dropped:0.000",
    ])
    rows = step_timings(output)
    assert [row["step"] for row in rows] == [700, 1000]
    assert rows[0] == {"step": 700, "loss": 0.069, "grad_norm": 1.326, "updt_s": 0.491, "data_s": 0.094}
    assert rows[1]["updt_s"] == 3.926 and abs(rows[1]["data_s"] - (0.638 + 0.139)) < 1e-12


def test_training_attempts_take_wall_time_from_the_log_even_for_a_killed_attempt(tmp_path):
    log = tmp_path / "train.log"
    log.write_text("\n".join([
        f"{START_MARKER} 0",  # an older marker without timestamp: the first LeRobot line starts the clock
        "INFO 2026-12-16 15:36:07 ot_train.py:272 {'batch_size': 32,",
        "INFO 2026-12-16 16:09:07 ot_train.py:641 step:525 smpl:17K loss:0.092",  # then killed: no more lines
        f"{START_MARKER} 500 at 2026-12-16 16:10:00 threads=2 commit=abc",
        "INFO 2026-12-16 16:10:09 ot_train.py:298 Creating dataset",
        "Training: 100%|██████████| 1500/1500",
        "INFO 2026-12-16 16:40:00 ot_train.py:770 End of training",
    ]) + "\n")
    assert training_attempts(log) == [{"start_step": 0, "threads": None, "commit": None, "wall_s": 1980.0},
                                      {"start_step": 500, "threads": 2, "commit": "abc", "wall_s": 1800.0}]


def study_command(study: Path, output: Path, work: Path) -> list[str]:
    # --allow-dirty: these tests run from working trees with uncommitted changes (CI's clean clone has none)
    return [str(Path(sys.executable).parent / "vgdp-study"), f"--preset={study}", f"--output-dir={output}",
            f"--work-dir={work}", "--threads=1", "--allow-dirty"]


def mtimes(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in sorted(folder.rglob("*.json"))}


def wait_for(path: Path, process: subprocess.Popen, timeout: float) -> None:
    """Returns within 50 ms of ``path`` appearing: the kill below must land while the 15 steps after the
    checkpoint still run (each step takes ~0.5 s on 2 cores, so the margin is two orders of magnitude)."""
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert process.poll() is None, f"the study ended before {path} appeared"
        assert time.monotonic() < deadline, f"{path} did not appear within {timeout} s"
        time.sleep(0.05)


@pytest.mark.slow
def test_smoke_study_killed_mid_training_resumes_from_its_checkpoint_and_results_alone_rebuild_the_report(tmp_path):
    # one variant, 30 steps with a checkpoint at 15, so that the kill lands mid-training
    study = write_study(tmp_path, train__steps=30, train__save_freq=15, train__log_freq=5, eval__checkpoints=[15],
                        policies={"vgdp": {"config": str(PRESET_DIR / "../vgdp_cpu.json")}})
    output, work = tmp_path / "results", tmp_path / "work"
    command = study_command(study, output, work)
    first = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    vgdp_work = work / "runs" / "vgdp" / "close_box" / "level0"
    try:
        wait_for(vgdp_work / "train" / "checkpoints" / "last" / "training_state" / "training_step.json", first, 600)
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.wait()
    vgdp = output / "runs" / "vgdp" / "close_box" / "level0"
    assert not (vgdp / "train.json").exists()
    finished = mtimes(output)
    dataset_info = (work / "demos" / "close_box" / "level0" / "train" / "meta" / "info.json").stat().st_mtime_ns

    result = subprocess.run(command, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    assert all(mtimes(output)[name] == stamp for name, stamp in finished.items())  # nothing finished was redone
    assert (work / "demos" / "close_box" / "level0" / "train" / "meta" / "info.json").stat().st_mtime_ns == dataset_info
    train = json.loads((vgdp / "train.json").read_text())
    assert [a["start_step"] for a in train["attempts"]] == [0, 15]
    assert f"{START_MARKER} 15" in (vgdp_work / "train.log").read_text()  # resumed from its checkpoint
    assert train["steps"] == 30 and [p["step"] for p in train["loss_curve"]] == list(range(5, 31, 5))
    assert all((vgdp / name).is_file() for name in [*SMOKE_RESULTS, "step-15/iid/eval_info.json",
                                                    "step-15/ood/eval_info.json"])
    for name in [*SMOKE_RESULTS[1:], "step-15/iid/eval_info.json"]:
        content = json.loads((vgdp / name).read_text())
        assert (content.get("vgdp_study") or content)["run_id"] == train["run_id"]

    report = json.loads((output / "report.json").read_text())
    assert report["missing"] == [] and set(report["reliance"]) == {"vgdp/close_box/L0"}
    assert report["reliance"]["vgdp/close_box/L0"]["at_episode_start"]["demonstrated"] > 0  # box poses differ
    assert report["reliance"]["vgdp/close_box/L0"]["opening_probe_r2"] <= 1.0
    scale = report["reliance"]["vgdp/close_box/L0"]["condition_scale"]
    assert 0 < scale["camera"]["variation"] < scale["camera"]["magnitude"]  # frames differ, around a common part
    assert [run["paper_row"] for run in report["runs"]] == ["VGDP"]
    markdown = (output / "report.md").read_text()
    for heading in ("Table V", "Summary (Table I)", "Table II", "Table III", "Fig. 1", "Modality reliance", "Training",
                    "Modality reliance over training", "Condition scale"):
        assert heading in markdown
    assert [[point["step"] for point in cell["points"]] for cell in report["curves"]["cells"]] == [[15, 30]] * 2
    plots = sorted(p.name for p in (output / "plots").glob("*.png"))
    assert plots == ["fig1_success_vs_gap.png", "learning_curves.png", "reliance.png", "reliance_over_training.png",
                     "success.png", "training_loss.png"]
    # every checkpoint saved on the way was diagnosed by the training it came from, then deleted
    assert sorted(path.name for path in (vgdp / "reliance_by_step").iterdir()) == ["15.json"]
    assert {json.loads(path.read_text())["run_id"] for path in (vgdp / "reliance_by_step").iterdir()} == {
        train["run_id"]}
    assert [point["step"] for point in report["runs"][0]["reliance_over_training"]] == [15, 30]
    assert sorted(path.name for path in (vgdp_work / "train" / "checkpoints").iterdir()) == ["000030", "last"]

    # Another machine with only results/: nothing is trained or evaluated again; the report is rebuilt.
    copied = tmp_path / "copied_results"
    shutil.copytree(output, copied)
    (copied / "report.md").unlink()
    result = subprocess.run(study_command(study, copied, tmp_path / "new_work"), capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert not (tmp_path / "new_work" / "runs").exists() and (copied / "report.md").is_file()


def write_results(protocol, run, names: list[str], run_id: str) -> None:
    for name in names:
        path = protocol.result_dir(run) / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"run_id": run_id}))


def write_finished_checkpoint(protocol, run, run_id: str) -> None:
    work = protocol.run_work_dir(run)
    state = protocol.checkpoint(run) / "training_state" / "training_step.json"
    state.parent.mkdir(parents=True)
    state.write_text(json.dumps({"step": protocol.preset.train.steps}))
    (work / "run.json").write_text(json.dumps({"run_id": run_id, "command": []}))


def test_partial_results_are_kept_only_with_the_checkpoint_of_the_training_that_made_them(tmp_path):
    from lerobot_vgdp.study.preset_study import PresetStudy

    protocol = PresetStudy(load_preset(write_study(tmp_path)), tmp_path / "results", tmp_path / "work", threads=1)
    run = protocol.runs()[0]
    partial = SMOKE_RESULTS[:2]  # trained and evaluated on one split; the other split and the reliance missing
    write_results(protocol, run, partial, "old")
    # another machine, no checkpoint: the missing stages cannot be run on the old weights, so it trains afresh
    assert protocol._needs_training(run) and not protocol.result_dir(run).exists()

    write_results(protocol, run, SMOKE_RESULTS, "old")  # complete results need no checkpoint at all
    assert not protocol._needs_training(run) and all((protocol.result_dir(run) / n).is_file() for n in SMOKE_RESULTS)

    shutil.rmtree(protocol.result_dir(run))
    write_results(protocol, run, partial, "old")
    write_finished_checkpoint(protocol, run, "old")  # the checkpoint they came from: only the missing stages run
    assert not protocol._needs_training(run) and all((protocol.result_dir(run) / n).is_file() for n in partial)

    # a finished checkpoint of another training: its results replace the partial ones, without training again
    (protocol.run_work_dir(run) / "run.json").write_text(json.dumps({"run_id": "new", "command": []}))
    assert not protocol._needs_training(run) and not protocol.result_dir(run).exists()


def test_a_changed_preset_does_not_mix_into_earlier_results(tmp_path):
    from lerobot_vgdp.study.preset_study import PresetStudy

    output = tmp_path / "results"
    PresetStudy(load_preset(write_study(tmp_path)), output, tmp_path / "work", threads=1)._check_study_file()
    changed = load_preset(write_study(tmp_path, train__steps=5))
    with pytest.raises(ValueError, match=r"different study \(changed: \['train'\]\)"):
        PresetStudy(changed, output, tmp_path / "work", threads=1)._check_study_file()
    edited_config = tmp_path / "configs" / "vgdp_cpu.json"  # same name, other content
    edited_config.parent.mkdir()
    edited_config.write_text(json.dumps({**json.loads((PRESET_DIR / "../vgdp_cpu.json").read_text()), "steps": 1}))
    dp3 = str(PRESET_DIR / "../dp3_pointcloud_cpu.json")
    policies = {"vgdp": {"config": str(edited_config)}, "dp3": {"config": dp3}}
    edited = load_preset(write_study(tmp_path, policies=policies))
    with pytest.raises(ValueError, match=r"changed: \['policies'\]"):
        PresetStudy(edited, output, tmp_path / "work", threads=1)._check_study_file()


def test_a_preset_may_gain_cells_and_keep_its_earlier_results(tmp_path):
    from lerobot_vgdp.study.preset_study import PresetStudy

    def check(cells: list[dict], **changes) -> None:
        preset = load_preset(write_study(tmp_path, cells=cells, train__seeds=[1000, 1001], **changes))
        PresetStudy(preset, output, tmp_path / "work", threads=1)._check_study_file()

    output, first, second = tmp_path / "results", {"policies": ["vgdp"]}, {"policies": ["dp3"], "seeds": [1001]}
    third = {"policies": ["dp3"], "seeds": [1000]}
    check([first])
    described = "now DP3 at a second seed too"
    check([first, second], description=described)  # appended: accepted and recorded
    assert [cell["policies"] for cell in json.loads((output / "study.json").read_text())["cells"]] == [
        ["vgdp"], ["dp3"]]
    with pytest.raises(ValueError, match=r"changed: \['cells'\]"):
        check([second, first, third], description=described)  # one more cell, but the earlier ones reordered
    with pytest.raises(ValueError, match=r"changed: \['cells', 'train'\]"):
        check([first, second, third], description=described, train__steps=5)  # one more, and another budget


HOLD_THE_LOCK = """
import sys
from pathlib import Path
from lerobot_vgdp.study.processes import exclusive_use, run_logged
with exclusive_use(Path(sys.argv[1])):
    print("holding", flush=True)
    child = "import os, sys, time; open(sys.argv[1], 'w').write(str(os.getpid())); time.sleep(600)"
    run_logged([sys.executable, "-c", child, sys.argv[1] + "/child_started"], Path(sys.argv[1]) / "child.log",
               "a child", threads=1)
"""


def test_a_second_study_on_a_busy_work_dir_is_refused_and_a_killed_study_takes_its_subprocess_with_it(tmp_path):
    from lerobot_vgdp.cli.study import main
    from lerobot_vgdp.study.processes import exclusive_use

    work = tmp_path / "work"
    holder = subprocess.Popen([sys.executable, "-c", HOLD_THE_LOCK, str(work)], stdout=subprocess.PIPE, text=True,
                              start_new_session=True)
    try:
        assert holder.stdout.readline().strip() == "holding"
        with pytest.raises(SystemExit, match=rf"work is in use by another vgdp-study \(pid {holder.pid}, since"):
            main(["--preset", str(write_study(tmp_path)), f"--output-dir={tmp_path / 'results'}",
                  f"--work-dir={work}", "--threads=1", "--allow-dirty"])
        assert not (tmp_path / "results").exists()  # refused before writing anything
        wait_for(work / "child_started", holder, 60)
        child = int((work / "child_started").read_text())
        os.kill(holder.pid, signal.SIGKILL)  # no handler runs: the kernel must end the child
        holder.wait()
        deadline = time.monotonic() + 60  # the kernel's SIGTERM is immediate; the child sleeps for 600 s otherwise
        while _alive(child):
            assert time.monotonic() < deadline, "the killed study's subprocess outlived it"
            time.sleep(0.05)
    finally:
        os.killpg(holder.pid, signal.SIGKILL)
    with exclusive_use(work):  # gone with every process that held it
        assert (work / ".vgdp-study.lock").read_text().startswith(f"pid {os.getpid()},")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}").is_dir() and "zombie" not in Path(f"/proc/{pid}/status").read_text().lower()


def test_the_commit_is_dirty_for_changed_code_and_not_for_a_rewritten_report(tmp_path, monkeypatch):
    from lerobot_vgdp.study import provenance

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True, text=True).stdout

    git("init", "-q")
    (tmp_path / "src").mkdir()
    (tmp_path / "results" / "cpu").mkdir(parents=True)
    (tmp_path / "src" / "policy.py").write_text("steps = 1500\n")
    (tmp_path / "results" / "cpu" / "report.md").write_text("vgdp 6 %\n")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "code and its results")
    head = git("rev-parse", "HEAD").strip()
    monkeypatch.setattr(provenance, "REPOSITORY", tmp_path)

    (tmp_path / "results" / "cpu" / "report.md").write_text("vgdp 6 %, vgdp_fused_norm 6 %\n")
    assert provenance.project_commit() == head
    (tmp_path / "src" / "policy.py").write_text("steps = 3000\n")
    assert provenance.project_commit() == f"{head}+dirty"


def test_a_preset_run_from_a_checkout_with_uncommitted_changes_is_refused(tmp_path, monkeypatch, capsys):
    from lerobot_vgdp.cli import study

    monkeypatch.setattr(study, "project_commit", lambda: "0123abc+dirty")
    with pytest.raises(SystemExit):
        study.main(["--preset", str(write_study(tmp_path)), f"--output-dir={tmp_path / 'results'}",
                    f"--work-dir={tmp_path / 'work'}"])
    assert "uncommitted changes (0123abc+dirty)" in capsys.readouterr().err
    assert not (tmp_path / "results").exists() and not (tmp_path / "work").exists()
