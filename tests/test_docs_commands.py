"""Every shell command of the README and docs/ is checked as written, so a copied command cannot fail at once.

Placeholders are substituted (``DATA``, ``me/...`` repos, ``<checkpoint>`` and ``outputs/.../pretrained_model``
paths → a real checkpoint, ``$(vgdp-configs path NAME)`` → the shipped file). Then:

- ``lerobot-train`` / ``lerobot-eval`` lines (also behind ``torchrun`` / ``accelerate launch``) go through LeRobot's
  own config parsing and ``validate()``, which is where a training line without ``--policy.repo_id`` fails;
- the ``vgdp-*`` lines go through their own argument parsers, and a ``python <script>.py`` line (benchmarks/,
  examples/) through its script's ``argparse`` parser, stopped right after parsing;
- the rest is run by a named test: each program must be listed in ``COVERED_ELSEWHERE`` with the test that runs it,
  so a new kind of command cannot be documented untested.
"""

import argparse
import re
import runpy
import shlex
import sys
from pathlib import Path

import pytest
from documented import documented_commands
from lerobot.configs import parser
from lerobot.configs.eval import EvalPipelineConfig
from lerobot.configs.train import TrainPipelineConfig
from policy_helpers import small_config

from lerobot_vgdp.cli import configs, generate_demos, set_camera, study, viz
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy
from lerobot_vgdp.policy.processor_vgdp import make_vgdp_pre_post_processors

REPO = Path(__file__).resolve().parents[1]
ARGPARSE_CLIS = {"vgdp-configs": configs, "vgdp-generate-demos": generate_demos, "vgdp-set-camera": set_camera,
                 "vgdp-study": study, "vgdp-viz": viz}
# Programs whose documented lines run for real in another test (on the MuJoCo backends, a local Hub stand-in).
COVERED_ELSEWHERE = {
    "make": "tests/test_demo.py runs make demo's path; CI runs make test (.ci/run)",
    "pip": "tests/test_wheel.py installs the built wheel",
    "lerobot-record": "tests/test_real_robot_cli.py (franka MuJoCo backend, simulated GELLO)",
    "lerobot-replay": "tests/test_real_robot_cli.py",
    "lerobot-teleoperate": "tests/test_real_robot_cli.py",
    "lerobot-calibrate": "tests/test_real_robot_cli.py",
    "lerobot-rollout": "tests/test_real_robot_cli.py",
    "lerobot-setup-motors": "tests/test_real_robot_cli.py (a factory-new simulated GELLO)",
    "vgdp-calibrate-camera": "tests/test_calibration.py",
    "vgdp-policy-server": "tests/test_policy_server.py",
    "lerobot-policy-server": "tests/test_remote_inference_07.py runs section 11's LeRobot 0.7 dry run as written",
    "lerobot-find-port": "LeRobot's own command (lists serial ports)",
    "lerobot-find-cameras": "LeRobot's own command (lists cameras)",
    "huggingface-cli": "the Hub's own login command",
    "hf": "the Hub's own login command",
    "python": "python -m of LeRobot's robot client and the simulated devices: tests/test_policy_server.py, "
              "tests/test_real_robot_cli.py; of the remote deployment file: tests/test_remote_inference_07.py",
    "sudo": "system setup of the real robot's PC (real-time kernel, groups), docs/real_robot.md",
    "ping": "network check of the real robot, docs/real_robot.md",
}
LAUNCHERS = ("torchrun", "accelerate")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """A real (untrained) checkpoint folder, for the ``--policy.path`` placeholders."""
    folder = tmp_path_factory.mktemp("docs") / "pretrained_model"
    config = small_config(push_to_hub=False)
    VGDPPolicy(config).save_pretrained(folder)
    for pipeline in make_vgdp_pre_post_processors(config):
        pipeline.save_pretrained(folder)
    return folder


def substituted(argv: list[str], checkpoint: Path, data: Path) -> list[str]:
    out = []
    for argument in argv:
        if argument.startswith("--policy.path=") and not re.fullmatch(r"--policy.path=[\w-]+/[\w-]+", argument):
            argument = f"--policy.path={checkpoint}"  # a folder path in the docs (a Hub id stays)
        out.append(re.sub(r"(=)DATA\b", rf"\g<1>{data}", argument))
    return out


def wrapped_program(argv: list[str]) -> list[str]:
    """The command behind a launcher (``torchrun ... lerobot-train ...`` → ``lerobot-train ...``)."""
    if argv[0] in LAUNCHERS:
        start = next(i for i, a in enumerate(argv) if a.startswith("lerobot-"))
        return argv[start:]
    return argv


def check_lerobot_line(argv: list[str], monkeypatch) -> None:
    """What ``lerobot-train`` / ``lerobot-eval`` do with their command line before any work: LeRobot's own
    ``parser.wrap`` (``--config_path``, ``--policy.path``, plugin discovery) and, for training, ``validate()``."""
    program, args = argv[0], argv[1:]
    config_class = {"lerobot-train": TrainPipelineConfig, "lerobot-eval": EvalPipelineConfig}[program]

    def parsed(config: config_class) -> config_class:
        return config

    monkeypatch.setattr(sys, "argv", [program, *args])
    config = parser.wrap()(parsed)()
    if config_class is TrainPipelineConfig:
        config.validate()


class ArgumentsParsed(Exception):  # noqa: N818 (a signal that parsing ended, not an error)
    """Raised by the patched ``argparse`` once a script's command line parsed: the script does no work."""


def check_script_line(argv: list[str], monkeypatch) -> None:
    """A documented ``python <script>.py ...`` line: the script exists and its parser accepts the arguments."""
    script = REPO / argv[1]
    assert script.is_file(), f"`{shlex.join(argv)}`: no such script {script}"
    parse_args = argparse.ArgumentParser.parse_args

    def parse_then_stop(self, args=None, namespace=None):
        parse_args(self, args, namespace)
        raise ArgumentsParsed

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_then_stop)
    monkeypatch.setattr(sys, "argv", [str(script), *argv[2:]])
    monkeypatch.syspath_prepend(str(script.parent))  # the benchmarks import their siblings
    try:
        runpy.run_path(str(script), run_name="__main__")
    except SystemExit as error:
        pytest.fail(f"`{shlex.join(argv)}` is refused by its parser (exit {error.code})")
    except ArgumentsParsed:
        return
    pytest.fail(f"`{shlex.join(argv)}` finished without parsing a command line")


COMMANDS = documented_commands()


def test_the_docs_hold_commands():
    assert len(COMMANDS) > 20 and {page for page, _ in COMMANDS} >= {"README.md", "using.md", "study.md"}


@pytest.mark.parametrize(("page", "argv"), COMMANDS, ids=[f"{p}:{' '.join(a)[:60]}" for p, a in COMMANDS])
def test_a_documented_command_is_valid_as_written(page, argv, checkpoint, tmp_path, monkeypatch):
    argv = wrapped_program(substituted(argv, checkpoint, tmp_path / "data"))
    program = argv[0]
    if program in ("lerobot-train", "lerobot-eval"):
        check_lerobot_line(argv, monkeypatch)
    elif Path(program).name == "python" and argv[1].endswith(".py"):
        check_script_line(argv, monkeypatch)
    elif program in ARGPARSE_CLIS:
        try:
            ARGPARSE_CLIS[program].build_parser().parse_args(argv[1:])
        except SystemExit as error:
            pytest.fail(f"{page}: `{shlex.join(argv)}` is refused by its parser (exit {error.code})")
    else:
        assert program in COVERED_ELSEWHERE, f"{page}: `{program}` is documented but no test runs it"
