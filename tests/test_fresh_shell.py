"""Every console script and every simulated documented command works from a fresh shell.

The rest of the suite runs after tests/conftest.py imported ``lerobot_policy_vgdp``, which registers all of the
plugin's types with LeRobot; a user's new shell has imported nothing. Here each command runs in a subprocess whose
environment is built from scratch (this venv's scripts on PATH, as after activating it, a temp HOME, the Hub
offline, one thread per process to share the cores), so a command that needs the plugin's types and does not
register them itself fails here, e.g. ``--robot.type=franka``: "invalid choice: 'franka' (choose from )".
"""

import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from documented import REPO, documented_commands

SCRIPTS = sorted(tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"])
BIN = Path(sys.executable).parent
# docs/real_robot.md's simulated calibrations (MuJoCo backend, board in the scene): run as written, to hand_eye.json.
# LeRobot's own commands the docs use (they discover the plugin themselves), and the types of the plugin each lists.
LEROBOT_PROGRAMS = sorted({argv[0] for _, argv in documented_commands() if argv[0].startswith("lerobot-")})
PLUGIN_TYPES = {"robot": "franka", "teleop": "gello", "policy": "vgdp", "env": "vgdp_franka"}
SIMULATED_CALIBRATIONS = [argv for _, argv in documented_commands()
                          if argv[0] == "vgdp-calibrate-camera" and "--robot.backend=mujoco" in argv]


def fresh_shell(home: Path) -> dict[str, str]:
    return {"PATH": os.pathsep.join([str(BIN), "/usr/bin", "/bin"]), "HOME": str(home), "HF_HUB_OFFLINE": "1",
            "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def run_fresh(argv: list[str], cwd: Path, timeout_s: float) -> subprocess.CompletedProcess:
    result = subprocess.run(argv, cwd=cwd, env=fresh_shell(cwd), capture_output=True, text=True, timeout=timeout_s)
    assert result.returncode == 0, f"`{' '.join(argv)}` exited {result.returncode}:\n{result.stderr[-3000:]}"
    return result


@pytest.mark.parametrize("script", SCRIPTS)
def test_every_console_script_answers_help_from_a_fresh_shell(script, tmp_path):
    assert f"usage: {script}" in run_fresh([script, "--help"], tmp_path, 120).stdout


@pytest.mark.slow  # each imports torch and LeRobot: ~20-60 s on 2 busy cores
@pytest.mark.parametrize("program", LEROBOT_PROGRAMS)
def test_a_documented_lerobot_command_lists_the_plugins_types_from_a_fresh_shell(program, tmp_path):
    if shutil.which(program, path=str(BIN)) is None:
        pytest.skip(f"{program} is not a command of this LeRobot release")
    printed = run_fresh([program, "--help"], tmp_path, 300).stdout
    assert f"usage: {program}" in printed
    for kind, name in PLUGIN_TYPES.items():
        listed = re.search(rf"--{kind}\.type \{{([^}}]*)\}}", printed)
        assert listed is None or name in listed[1].split(","), f"--{kind}.type lists {listed[1]}, not {name}"


def test_vgdp_configs_lists_the_shipped_configs_from_a_fresh_shell(tmp_path):
    assert "  vgdp_cpu " in run_fresh(["vgdp-configs", "list"], tmp_path, 120).stdout


def test_vgdp_generate_demos_writes_a_dataset_from_a_fresh_shell(tmp_path):
    run_fresh(["vgdp-generate-demos", "--task=close_box", "--level=0", "--episodes=1", "--root=data",
               "--image-size=32"], tmp_path, 300)
    info = json.loads((tmp_path / "data" / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 1


def test_docs_hold_both_simulated_calibrations():
    assert sorted(next(a for a in argv if a.startswith("--mode=")) for argv in SIMULATED_CALIBRATIONS) == [
        "--mode=board_on_table", "--mode=eye_to_hand"]


@pytest.mark.parametrize("argv", [
    pytest.param(argv, id=mode, marks=[pytest.mark.slow] if mode == "eye_to_hand" else [])  # 10 poses: ~30 s
    for argv in SIMULATED_CALIBRATIONS
    for mode in [next(a for a in argv if a.startswith("--mode=")).removeprefix("--mode=")]
])
def test_a_documented_simulated_calibration_runs_as_written_from_a_fresh_shell(argv, tmp_path):
    run_fresh(argv, tmp_path, 600)
    output = next(a for a in argv if a.startswith("--output=")).removeprefix("--output=")
    error = json.loads((tmp_path / output).read_text())["simulated_error"]
    assert error["mm"] < 10 and error["deg"] < 1, error
