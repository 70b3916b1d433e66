"""VGDP served through LeRobot 0.7's remote inference (docs/real_robot.md, section 11): the robot packs its depth map
(``--robot.depth_format=packed``), LeRobot's ``lerobot-policy-server`` runs the checkpoint, whose preprocessor
unpacks it, and ``lerobot-rollout --inference.type=remote`` drives the simulated Franka with the chunks.

The first test keeps watching LeRobot: packing exists because 0.7.1 refuses a depth map in a remote rollout, and the
test fails once a LeRobot accepts one, so that the plugin moves to that instead.
"""

import json
import re
import shlex
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from lerobot_vgdp.lerobot_compat import is_lerobot_07

if not is_lerobot_07():
    pytest.skip("LeRobot 0.7's remote inference", allow_module_level=True)
import draccus  # noqa: E402
from lerobot.configs import parser  # noqa: E402
from lerobot.inference import FeatureSpec  # noqa: E402
from lerobot.policies.factory import make_pre_post_processors  # noqa: E402
from lerobot.policies.utils import prepare_observation_for_inference  # noqa: E402
from lerobot.remote_inference import ServerConfig  # noqa: E402
from lerobot.rollout import context  # noqa: E402
from serving_helpers import (  # noqa: E402
    ACTIONS_PER_CHUNK,
    DEPTH,
    HEIGHT,
    RGB,
    WIDTH,
    environment,
    free_port,
    start,
    stop,
    tiny_checkpoint,
)

from lerobot_vgdp.cameras.configs import MujocoRGBDCameraConfig  # noqa: E402
from lerobot_vgdp.geometry.packed_depth import lerobot_carries_depth_natively, pack_depth  # noqa: E402
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy  # noqa: E402
from lerobot_vgdp.policy.remote_serving import deployment_config  # noqa: E402
from lerobot_vgdp.robots.franka import FrankaConfig  # noqa: E402
from lerobot_vgdp.robots.franka.command_log import read_command_log  # noqa: E402
from lerobot_vgdp.robots.franka.franka import Franka  # noqa: E402

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "real_robot.md"
BIN = Path(sys.executable).parent
PROBE = Path(__file__).resolve().parent / "remote_server_probe.py"
PACKED = f"{DEPTH}_packed"
DOCUMENTED_PORT = "7447"


def test_lerobot_still_refuses_a_depth_map_in_a_remote_rollout():
    depth = {"dtype": "video", "shape": [64, 64, 1], "names": ["height", "width", "channels"],
             "info": {"is_depth_map": True}}
    try:
        context._feature_spec(DEPTH, depth, "depth in mm")
    except ValueError as error:
        assert "RGB features need HWC uint8 with three channels" in str(error)
    else:
        pytest.fail("This LeRobot's remote rollout accepts a (H, W, 1) depth map: serve depth as it is. Make "
                    "remote_serving.deployment_config declare the depth map itself, let the Franka send it with "
                    "depth_format=mm, and retire the packed form in docs/real_robot.md, section 11.")
    assert not lerobot_carries_depth_natively()  # what makes the Franka say packing is no longer needed
    rgb = {"dtype": "video", "shape": [64, 64, 3], "names": ["height", "width", "channels"]}
    assert context._feature_spec(RGB, rgb, "rgb").kind == "rgb"


def _features(config) -> tuple:
    return tuple(FeatureSpec(**feature) for feature in deployment_config(
        config, "ckpt", deployment="d", fps=10, listen="tcp/127.0.0.1:1")["features"])


def test_the_deployment_file_is_what_lerobots_server_and_the_policy_accept(tmp_path):
    checkpoint = tiny_checkpoint(tmp_path / "pretrained_model")
    policy = VGDPPolicy.from_pretrained(checkpoint)
    written = deployment_config(policy.config, str(checkpoint), deployment="franka_vgdp", fps=10,
                                listen="tcp/127.0.0.1:7447")
    server = draccus.decode(ServerConfig, written)
    assert [f.name for f in server.features] == ["observation.state", RGB, PACKED]
    policy.validate_chunk_input_features(tuple(server.features))
    spec = policy.chunk_inference_spec()
    assert (spec.prediction_steps, spec.execution_steps) == (ACTIONS_PER_CHUNK, ACTIONS_PER_CHUNK)


def test_a_deployment_that_omits_or_misdeclares_the_depth_is_refused_naming_it(tmp_path):
    checkpoint = tiny_checkpoint(tmp_path / "pretrained_model")
    policy = VGDPPolicy.from_pretrained(checkpoint)
    features = _features(policy.config)
    without_depth = tuple(f for f in features if f.name != PACKED)
    with pytest.raises(ValueError, match=f"depth map `{DEPTH}`.*declare its packed form `{PACKED}`"):
        policy.validate_chunk_input_features(without_depth)
    small = FeatureSpec(PACKED, (HEIGHT // 2, WIDTH // 2, 3), "uint8", kind="rgb", semantics="packed")
    with pytest.raises(ValueError, match=f"`{PACKED}` with kind/shape/dtype .*{HEIGHT}, {WIDTH}, 3"):
        policy.validate_chunk_input_features((*without_depth, small))
    wrong_rgb = FeatureSpec(RGB, (HEIGHT, WIDTH + 1, 3), "uint8", kind="rgb", semantics="rgb")
    with pytest.raises(ValueError, match=f"`{RGB}`: the checkpoint needs"):
        policy.validate_chunk_input_features(tuple(wrong_rgb if f.name == RGB else f for f in features))

    saved = json.loads((checkpoint / "policy_preprocessor.json").read_text())
    saved["steps"] = [s for s in saved["steps"] if s.get("registry_name") != "vgdp_unpack_depth"]
    (checkpoint / "policy_preprocessor.json").write_text(json.dumps(saved))
    with pytest.raises(ValueError, match=f"`{PACKED}`: this checkpoint's policy_preprocessor.json has no "
                                         "`vgdp_unpack_depth`"):
        VGDPPolicy.from_pretrained(checkpoint).validate_chunk_input_features(features)


def test_only_lerobots_warm_up_acts_without_a_valid_image_or_cloud(tmp_path):
    """LeRobot's server warms up on zeros (black image, no depth): VGDP runs them; any other such frame is refused."""
    policy = VGDPPolicy.from_pretrained(tiny_checkpoint(tmp_path / "pretrained_model"))
    preprocessor, _ = make_pre_post_processors(policy.config, pretrained_path=str(tmp_path / "pretrained_model"))
    zeros = {"observation.state": torch.zeros(8), RGB: torch.zeros(3, HEIGHT, WIDTH),
             DEPTH: torch.zeros(1, HEIGHT, WIDTH, dtype=torch.int32)}
    warmup = preprocessor({**zeros, "task": "warmup"})
    assert torch.isfinite(policy.predict_action_chunk(warmup)).all()
    with pytest.raises(ValueError, match="VGDP needs at least one"):
        policy.predict_action_chunk(preprocessor({**zeros, "task": "move the arm"}))


def test_the_franka_sends_packed_depth_when_asked():
    cameras = {"front": MujocoRGBDCameraConfig(width=WIDTH, height=HEIGHT)}
    packing = Franka(FrankaConfig(backend="mujoco", cameras=cameras, depth_format="packed"))
    plain = Franka(FrankaConfig(backend="mujoco", cameras=cameras))
    assert packing.observation_features["front_depth_packed"] == (HEIGHT, WIDTH, 3)
    assert "front_depth" not in packing.observation_features and "front_depth_packed" not in plain.observation_features
    for robot in (packing, plain):
        robot.connect()
    try:
        packed, raw = packing.get_observation()["front_depth_packed"], plain.get_observation()["front_depth"]
    finally:
        for robot in (packing, plain):
            robot.disconnect()
    assert raw.dtype == np.uint16 and (raw > 0).any()
    np.testing.assert_array_equal(packed, pack_depth(raw))  # the same simulated scene, seen both ways
    with pytest.raises(ValueError, match=r"--robot.depth_format must be one of \('mm', 'packed'\)"):
        FrankaConfig(backend="mujoco", depth_format="jpeg")


def test_packing_is_refused_where_lerobot_has_no_remote_inference(monkeypatch):
    """A robot on LeRobot 0.6 (async inference, which carries uint16 depth as it is) is told to keep mm."""
    from lerobot_vgdp.robots.franka import config_franka

    monkeypatch.setattr(config_franka, "is_lerobot_07", lambda: False)
    with pytest.raises(ValueError, match="depth_format=packed is for LeRobot 0.7's remote inference"):
        FrankaConfig(backend="mujoco", depth_format="packed")


def _dry_run_commands(port: int) -> list[list[str]]:
    """Section 11's LeRobot 0.7 dry run, split as the shell would, with ``port`` for the documented one."""
    text = GUIDE.read_text(encoding="utf-8")
    section = text[text.index("### LeRobot 0.7: remote inference"):text.index("### LeRobot 0.6.1: async inference")]
    block = re.findall(r"```bash\n(.*?)```", section, flags=re.S)[-1]
    lines = re.sub(r"\\\n\s*", " ", block).splitlines()
    commands = [[arg.replace(DOCUMENTED_PORT, str(port)) for arg in shlex.split(line)] for line in lines if line]
    # The programs of this environment, as the user's PATH finds those of theirs.
    return [[sys.executable if program == "python" else str(BIN / program), *args] for program, *args in commands]


def _wait_for(pattern: str, process: subprocess.Popen, output: Path, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pattern in output.read_text():
            return
        if process.poll() is not None:
            break
        time.sleep(0.5)
    raise AssertionError(f"no {pattern!r} within {timeout_s} s:\n{output.read_text()[-4000:]}")


def _run(command: list[str], cwd: Path, timeout_s: float) -> subprocess.CompletedProcess:
    return subprocess.run(command, cwd=cwd, env=environment(), capture_output=True, text=True, timeout=timeout_s)


def _build_rollout_context(command: list[str], monkeypatch) -> None:
    """``lerobot-rollout``'s parsing and context setup for ``command``, without its control loop."""
    from lerobot.rollout.configs import RolloutConfig

    def parsed(config: RolloutConfig) -> RolloutConfig:
        return config

    monkeypatch.setattr(sys, "argv", command)
    context.build_rollout_context(parser.wrap()(parsed)(), threading.Event())


def _output(completed: subprocess.CompletedProcess) -> str:
    return completed.stdout + completed.stderr


def _local_chunk(policy, preprocessor, postprocessor, record) -> torch.Tensor:
    """What a local rollout computes from the robot's own observation: the depth map as the robot measured it, decoded
    from the packed bytes by the format's definition (high byte x 256 + low byte), not by the plugin's code."""
    packed = record[PACKED]
    depth = (packed[..., 0].astype(np.uint16) << 8 | packed[..., 1])[..., None]
    frame = {"observation.state": record["observation.state"], RGB: record[RGB], DEPTH: depth}
    observation = prepare_observation_for_inference(frame, torch.device("cpu"), str(record["task"]), "franka")
    torch.manual_seed(int(record["seed"]))
    return postprocessor(policy.predict_action_chunk(preprocessor(observation)))[0]


@pytest.mark.slow  # a server and two rollouts, each importing LeRobot, then a 10 s control loop: about two minutes
@pytest.mark.xdist_group("simulated_hardware")  # it drives the simulated Franka (tests/conftest.py)
@pytest.mark.timeout(420)
def test_lerobot_rollout_drives_the_simulated_franka_through_lerobots_policy_server(tmp_path, monkeypatch):
    write_deployment, serve, rollout = _dry_run_commands(free_port())
    checkpoint = tiny_checkpoint(tmp_path / next(a.split("=", 1)[1] for a in write_deployment
                                                 if a.startswith("--checkpoint=")))
    written = _run(write_deployment, tmp_path, timeout_s=120)
    assert written.returncode == 0, written.stdout + written.stderr
    records, server_out, command_log = tmp_path / "records", tmp_path / "server.out", tmp_path / "commands.jsonl"
    server = start([sys.executable, str(PROBE), str(records), *serve[1:]], tmp_path, server_out)
    try:
        _wait_for("Policy server ready", server, server_out, timeout_s=120)
        # A loaded test box can stall the control loop: the robot's observation-age limit is widened for that.
        driven = _run([*rollout, f"--robot.command_log_path={command_log}", "--robot.max_observation_age_s=2"],
                      tmp_path, timeout_s=150)
        assert driven.returncode == 0 and "Rollout finished" in _output(driven), _output(driven)[-6000:]
        # The server expects the packed depth a robot without packing does not send: lerobot-rollout's own setup
        # (in this process, which saves a third interpreter start) refuses it before any request, naming it.
        with pytest.raises(ValueError, match=f"Remote observation features differ: expected .*'{PACKED}'"):
            _build_rollout_context([a for a in rollout if a != "--robot.depth_format=packed"], monkeypatch)
    finally:
        stop(server)
    assert "is missing or invalid" not in server_out.read_text()  # every chunk saw a valid image and cloud

    recorded = [dict(np.load(path)) for path in sorted(records.glob("*.npz"))]
    assert len(recorded) >= 2, server_out.read_text()[-4000:]
    policy = VGDPPolicy.from_pretrained(checkpoint)
    preprocessor, postprocessor = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    for record in recorded:
        torch.testing.assert_close(_local_chunk(policy, preprocessor, postprocessor, record),
                                   torch.from_numpy(record["actions"]), rtol=0, atol=1e-6)

    # What reached the arm came from those chunks, in order, from more than one of them (the run then returns the
    # arm to where it started, which is no chunk's).
    rows = {tuple(row): index for index, record in enumerate(recorded) for row in record["actions"].tolist()}
    sent = [tuple(np.float32(record["requested"]).tolist()) for record in read_command_log(command_log)]
    played = [rows[action] for action in sent[:2 * ACTIONS_PER_CHUNK] if action in rows]
    assert len(played) == 2 * ACTIONS_PER_CHUNK and len(set(played)) >= 2, (sent[:8], len(rows))
