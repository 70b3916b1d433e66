"""A bad ``--policy.*`` value is reported by LeRobot's commands with the plugin's own message (key, expected,
received), not draccus's "Couldn't instantiate class VGDPConfig using the given arguments."
(``lerobot_vgdp.config_errors``).

One fresh interpreter calls each command's console entry point (``lerobot-train`` with ``--policy.type=vgdp``,
``lerobot-eval`` and ``lerobot-rollout`` with ``--policy.path`` overrides of a checkpoint) once per bad value, as
the console script does; starting one interpreter per case would cost ~20 s each on 2 cores.
"""

import importlib.metadata
import json
import subprocess
import sys

import pytest
from policy_helpers import small_config

# family: (key, bad value, what the message must say is expected)
CASES = {
    "choice": [("encoder", "bogus", "'vgdp'"), ("fusion", "bogus", "'cross_attention'"),
               ("inference_scheduler", "bogus", "'DDIM'"), ("prediction_type", "bogus", "'epsilon'")],
    "range": [("modality_dropout_p", "1.5", "[0, 0.5]")],
    "unit": [("depth_unit", "cm", "['mm', 'm']")],
}
COMMANDS = ("lerobot-train", "lerobot-eval", "lerobot-rollout")
SEPARATOR = "=== "
DRIVER = """
import json, sys
from importlib.metadata import entry_points

SEPARATOR = sys.argv[2]

for program, argv in json.loads(sys.argv[1]):
    (entry,) = entry_points(group="console_scripts", name=program)
    main = entry.load()
    sys.argv = [program, *argv]
    print(f"{SEPARATOR}{program} {argv[-1]}", file=sys.stderr, flush=True)
    try:
        main()
    except SystemExit as error:
        print(f"{SEPARATOR}exit {error.code}", file=sys.stderr, flush=True)
    except Exception as error:
        print(f"{SEPARATOR}raised {type(error).__name__}: {error}", file=sys.stderr, flush=True)
"""


def installed(program: str) -> bool:
    return bool(importlib.metadata.entry_points(group="console_scripts", name=program))


def command_line(program: str, checkpoint: str, key: str, value: str) -> list[str]:
    bad = f"--policy.{key}={value}"
    if program == "lerobot-train":
        return ["--policy.type=vgdp", "--policy.push_to_hub=false", "--dataset.repo_id=me/task", bad]
    if program == "lerobot-eval":
        return [f"--policy.path={checkpoint}", "--env.type=vgdp_franka", bad]
    return ["--strategy.type=base", f"--policy.path={checkpoint}", "--robot.type=franka", "--robot.backend=mujoco",
            bad]


@pytest.fixture(scope="module", params=[
    pytest.param(program, marks=[] if program == "lerobot-train" else [pytest.mark.slow]) for program in COMMANDS])
def reports(request, tmp_path_factory) -> dict[str, str]:
    """key → what the command (the param) printed on stderr and how it ended, for every case; one interpreter
    per command (~20 s on 2 cores: ``lerobot-train`` runs in the default suite, the others with -m slow)."""
    program = request.param
    if not installed(program):
        pytest.skip(f"{program} is not a command of this LeRobot release")
    checkpoint = tmp_path_factory.mktemp("config_errors") / "pretrained_model"
    checkpoint.mkdir()
    small_config(push_to_hub=False)._save_pretrained(checkpoint)
    runs = [(program, command_line(program, str(checkpoint), key, value))
            for cases in CASES.values() for key, value, _ in cases]
    result = subprocess.run([sys.executable, "-c", DRIVER, json.dumps(runs), SEPARATOR], capture_output=True, text=True,
                            timeout=600, cwd=checkpoint.parent)
    sections = result.stderr.split(SEPARATOR)[1:]
    printed = {}
    for header, ending in zip(sections[0::2], sections[1::2], strict=True):
        bad = header.split(maxsplit=2)[1]
        printed[bad.removeprefix("--policy.").partition("=")[0]] = header + ending
    assert len(printed) == len(runs), result.stderr[-3000:]
    return printed


@pytest.mark.parametrize("family", sorted(CASES))
def test_a_bad_policy_value_is_reported_with_the_plugins_message(reports, family):
    for key, value, expected in CASES[family]:
        report = reports[key]
        assert "Couldn't instantiate" not in report, report[-2000:]
        message = next((line for line in report.splitlines() if f"{key}`" in line or f"{key}'" in line), None)
        assert message is not None and value in message and expected in message, report[-2000:]
        assert report.rstrip().endswith("exit 1"), report[-2000:]
