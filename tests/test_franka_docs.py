"""docs/real_robot.md's commands exist, and each LeRobot command parses as written into LeRobot's own config.

What they do is run elsewhere: tests/test_real_robot_cli.py runs the dry-run commands (simulated GELLO, MuJoCo
backend and simulated Franka); tests/test_docs_commands.py runs the training line through LeRobot's validation.
The real-robot lines cannot run here, so this file parses each of them the way its LeRobot command does (LeRobot's
``parser.wrap``: plugin discovery, ``--policy.path``, every ``__post_init__``), in a folder holding the files they
name (``hand_eye.json``, the checkpoint's ``config.json``): a renamed flag, a missing ``--robot.model`` or a value
out of range fails here, on each LeRobot release CI runs.
"""

import importlib
import importlib.util
import json
import re
import shlex
import sys
from pathlib import Path

import draccus
import numpy as np
import pytest
from lerobot.configs import parser
from policy_helpers import small_config

from lerobot_vgdp.lerobot_compat import is_lerobot_07
from lerobot_vgdp.robots.franka import FrankaConfig

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "real_robot.md"
BIN = Path(sys.executable).parent
SHELL_TOOLS = {"sudo", "pip", "ping"}
# The LeRobot command → (its module, the config class its main function parses).
LEROBOT_CONFIGS = {
    "lerobot-setup-motors": ("lerobot.scripts.lerobot_setup_motors", "SetupConfig"),
    "lerobot-calibrate": ("lerobot.scripts.lerobot_calibrate", "CalibrateConfig"),
    "lerobot-teleoperate": ("lerobot.scripts.lerobot_teleoperate", "TeleoperateConfig"),
    "lerobot-record": ("lerobot.scripts.lerobot_record", "RecordConfig"),
    "lerobot-replay": ("lerobot.scripts.lerobot_replay", "ReplayConfig"),
    "lerobot-rollout": ("lerobot.scripts.lerobot_rollout", "RolloutConfig"),
}
# LeRobot 0.6's async inference, which 0.7 removed (the guide's section says so).
ASYNC_CLIENT = "lerobot.async_inference.robot_client"
# LeRobot 0.7's remote inference (the guide's section 11), which 0.6 does not have.
REMOTE_SERVER, REMOTE_ROLLOUT = "lerobot-policy-server", "--inference.type=remote"
CHECKPOINT = "outputs/franka_vgdp/checkpoints/last/pretrained_model"


def _commands() -> list[tuple[list[str], bool]]:
    """Every command of the guide, split as the shell would, and whether it is a whole command line (a line of a
    bash block) rather than a program named in the text (an inline code span, maybe with a flag or two)."""
    text = GUIDE.read_text(encoding="utf-8")
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        joined = re.sub(r"\\\n\s*", " ", block)
        for line in joined.splitlines():
            argv = shlex.split(line, comments=True)
            if argv:
                commands.append((argv, True))
    for span in re.findall(r"`((?:lerobot|vgdp)-[a-z-]+(?: [^`]*)?)`", text):
        commands.append((shlex.split(span), False))
    return commands


def _flags(command: list[str], prefix: str) -> list[str]:
    return [f"--{arg[len(prefix) + 3:]}" for arg in command if arg.startswith(f"--{prefix}.")]


COMMANDS = _commands()


@pytest.fixture
def guide_folder(tmp_path, monkeypatch):
    """A working folder with the files the guide's commands name: the hand-eye calibration and a checkpoint."""
    (tmp_path / "hand_eye.json").write_text(json.dumps({"camera_extrinsics": np.eye(4).tolist()}))
    (tmp_path / CHECKPOINT).mkdir(parents=True)
    small_config(push_to_hub=False)._save_pretrained(tmp_path / CHECKPOINT)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _parse_as_lerobot_does(command: list[str], monkeypatch) -> None:
    module, name = LEROBOT_CONFIGS[command[0]]
    config_class = getattr(importlib.import_module(module), name)

    def parsed(config: config_class) -> config_class:
        return config

    monkeypatch.setattr(sys, "argv", command)
    parser.wrap()(parsed)()


def test_the_guide_has_the_steps_from_unboxing_to_rollout():
    programs = {command[0] for command, _ in COMMANDS}
    for needed in ("lerobot-setup-motors", "lerobot-calibrate", "lerobot-teleoperate", "lerobot-record",
                   "lerobot-replay", "lerobot-train", "lerobot-rollout", "vgdp-calibrate-camera"):
        assert needed in programs, f"docs/real_robot.md has no {needed} command"
    text = GUIDE.read_text(encoding="utf-8")
    for step in ("PREEMPT_RT", "realtime", "by-robot-server-version", "LAN port", "ping", "FCI", "Execution",
                 "enabling device", "Homing", "lerobot-find-port", "dialout", "--teleop.build", "--teleop.baudrate",
                 "lerobot-find-cameras realsense", "hf auth login", "--dataset.push_to_hub=false",
                 "--dataset.reset_time_s", "--policy.repo_id", "After a reflex"):
        assert step in text, f"docs/real_robot.md does not mention {step!r}"


@pytest.mark.parametrize(("command", "whole_line"), COMMANDS, ids=[" ".join(c)[:70] for c, _ in COMMANDS])
def test_each_command_exists_and_parses_as_written(command, whole_line, guide_folder, monkeypatch):
    program = command[0]
    if program in SHELL_TOOLS:
        return
    if program == "python":
        assert command[1] in ("-m", "-c"), command
        if command[1] == "-m" and command[2] == ASYNC_CLIENT and is_lerobot_07():
            pytest.skip("LeRobot 0.6's async inference client; LeRobot 0.7 removed it")
        if command[1] == "-m":
            assert importlib.util.find_spec(command[2]) is not None, f"no module {command[2]}"
        return
    if not is_lerobot_07() and (program == REMOTE_SERVER or REMOTE_ROLLOUT in command):
        pytest.skip("LeRobot 0.7's remote inference; LeRobot 0.6 has none")
    assert (BIN / program).is_file(), f"{program} is not installed next to {sys.executable}"
    if whole_line and program in LEROBOT_CONFIGS:
        _parse_as_lerobot_does(command, monkeypatch)
    if program.startswith("vgdp-") and "--robot.type=franka" in command:
        # vgdp-calibrate-camera's own flags are parsed by tests/test_calibration.py; the robot's are checked here.
        flags = [flag for flag in _flags(command, "robot") if not flag.startswith("--type=")]
        draccus.parse(config_class=FrankaConfig, args=flags)
