"""``vgdp-policy-server`` + LeRobot's own robot client, end to end on the Franka MuJoCo backend, on CPU.

Two subprocesses, as a user runs them: the server (this plugin's entry, LeRobot's ``serve()``) and LeRobot's
unchanged ``python -m lerobot.async_inference.robot_client`` driving ``--robot.type=franka --robot.backend=mujoco``
(a 64x48 simulated RGB-D camera). The checkpoint is a tiny untrained VGDP saved with its processors, so the
server's preprocessor computes the point cloud from the robot's depth map: the test proves the plumbing (depth
and state survive LeRobot's observation mapping, chunks come back, the arm executes them), not the policy. What
reached the arm is read from the robot's command log; the latency from LeRobot's own server log file.
"""

import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("lerobot.async_inference", reason="vgdp-policy-server serves LeRobot 0.6 (0.7 removed it)")
from lerobot.configs.types import FeatureType, PolicyFeature
from serving_helpers import (
    ACTIONS_PER_CHUNK,
    DEPTH,
    HEIGHT,
    HIGH,
    LOW,
    RGB,
    WIDTH,
    free_port,
    start,
    stop,
    tiny_checkpoint,
)

from lerobot_vgdp.cli.policy_server import with_integer_depth
from lerobot_vgdp.franka_conventions import HOME_QPOS, MOTOR_NAMES
from lerobot_vgdp.robots.franka.command_log import read_command_log

BIN = Path(sys.executable).parent
FPS = 10
CAMERAS = f"{{front: {{type: mujoco_rgbd, width: {WIDTH}, height: {HEIGHT}}}}}"
ACTIONS_TO_EXECUTE = 2 * ACTIONS_PER_CHUNK  # at least two chunks


def _wait_for_port(port: int, process: subprocess.Popen, output: Path, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise AssertionError(f"vgdp-policy-server exited with {process.returncode}:\n{output.read_text()[-4000:]}")
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return
        except OSError:
            time.sleep(0.5)
    raise AssertionError(f"vgdp-policy-server did not listen on {port} in {timeout_s} s:\n{output.read_text()[-4000:]}")


def _wait_for_actions(log: Path, client: subprocess.Popen, output: Path, count: int, timeout_s: float) -> list[dict]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        records = read_command_log(log) if log.is_file() else []
        if len(records) >= count:
            return records
        if client.poll() is not None:
            break
        time.sleep(0.5)
    raise AssertionError(f"{len(records)} actions reached the arm (want {count}); client output:\n"
                         f"{output.read_text()[-6000:]}")


def _server_latencies_ms(server_dir: Path) -> dict[str, list[float]]:
    """LeRobot's per-chunk timings from the server's DEBUG log file (logs/policy_server_<t>.log), in ms."""
    text = "".join(path.read_text() for path in (server_dir / "logs").glob("policy_server_*.log"))
    number = r"([0-9.]+)ms"
    steps = re.findall(rf"Prepare time: {number} \| Preprocessing time: {number} \| Inference time: {number} \| "
                       rf"Postprocessing time: {number} \| Total time: {number}", text)
    columns = [[float(v) for v in column] for column in zip(*steps, strict=True)] or [[]] * 5
    names = ("prepare", "preprocess", "inference", "postprocess", "total")
    return {"one_way": [float(v) for v in re.findall(rf"One-way latency: {number}", text)]} | dict(
        zip(names, columns, strict=True))


def test_integer_depth_passes_lerobots_conversion_unchanged():
    from lerobot.async_inference.helpers import raw_observation_to_observation
    from lerobot.utils.feature_utils import hw_to_dataset_features

    # What the robot client sends for the franka robot (Franka.observation_features, mapped as the client does).
    hardware = dict.fromkeys(MOTOR_NAMES, float) | {"front": (HEIGHT, WIDTH, 3), "front_depth": (HEIGHT, WIDTH, 1)}
    features = hw_to_dataset_features(hardware, "observation", use_video=False)
    image_features = {RGB: PolicyFeature(FeatureType.VISUAL, (3, HEIGHT, WIDTH)),
                      DEPTH: PolicyFeature(FeatureType.VISUAL, (1, HEIGHT, WIDTH))}
    depth = np.random.default_rng(0).integers(0, 4000, (HEIGHT, WIDTH, 1), dtype=np.uint16)
    raw = dict(zip(MOTOR_NAMES, np.linspace(0, 1, 8), strict=True)) | {
        "front": np.zeros((HEIGHT, WIDTH, 3), np.uint8), "front_depth": depth, "task": ""}
    # LeRobot 0.6.1 as shipped (if this stops raising, the upstream fix in docs/real_robot.md has landed).
    with pytest.raises(NotImplementedError, match="UInt16"):
        raw_observation_to_observation(raw, features, image_features)
    observation = with_integer_depth(raw_observation_to_observation)(raw, features, image_features)
    assert not observation[DEPTH].dtype.is_floating_point and observation[DEPTH].shape == (1, 1, HEIGHT, WIDTH)
    np.testing.assert_array_equal(observation[DEPTH][0, 0].numpy(), depth[..., 0])
    np.testing.assert_allclose(observation["observation.state"][0].numpy(), np.linspace(0, 1, 8), rtol=1e-6)
    small = {DEPTH: PolicyFeature(FeatureType.VISUAL, (1, HEIGHT // 2, WIDTH // 2)), RGB: image_features[RGB]}
    with pytest.raises(ValueError, match="trained at 32x24"):
        with_integer_depth(raw_observation_to_observation)(raw, features, small)


def test_a_missing_checkpoint_folder_is_named_by_the_server(tmp_path, monkeypatch):
    """LeRobot's own ``SendPolicyInstructions``, with the gRPC layer replaced by its request and peer objects."""
    monkeypatch.chdir(tmp_path)  # the server writes its log file into ./logs
    import pickle
    from types import SimpleNamespace

    from lerobot.async_inference.configs import PolicyServerConfig
    from lerobot.async_inference.helpers import RemotePolicyConfig
    from lerobot.async_inference.policy_server import PolicyServer

    from lerobot_vgdp.cli.policy_server import enable_vgdp_serving

    enable_vgdp_serving()
    missing = tmp_path / "outputs" / "train" / "checkpoints" / "last" / "pretrained_model"
    specs = RemotePolicyConfig(policy_type="vgdp", pretrained_name_or_path=str(missing), lerobot_features={},
                               actions_per_chunk=ACTIONS_PER_CHUNK)
    server = PolicyServer(PolicyServerConfig(host="127.0.0.1", port=free_port(), fps=FPS))
    context = SimpleNamespace(peer=lambda: "ipv4:127.0.0.1:1")
    with pytest.raises(FileNotFoundError, match=re.escape(f"No such checkpoint folder: `{missing}`")):
        server.SendPolicyInstructions(SimpleNamespace(data=pickle.dumps(specs)), context)


@pytest.mark.slow  # two processes importing LeRobot, then a live control loop: over a minute
@pytest.mark.xdist_group("simulated_hardware")  # it drives the simulated Franka (tests/conftest.py)
@pytest.mark.timeout(240)
def test_robot_client_drives_the_simulated_franka_through_vgdp_policy_server(tmp_path):
    port = free_port()
    server_out, client_out = tmp_path / "server.out", tmp_path / "client.out"
    # Started first: the server loads the checkpoint only when the client asks, so it is made while the server starts.
    server = start([str(BIN / "vgdp-policy-server"), "--host=127.0.0.1", f"--port={port}", f"--fps={FPS}",
                     "--inference_latency=0", "--obs_queue_timeout=1"], tmp_path / "server", server_out)
    client = None
    try:
        checkpoint = tiny_checkpoint(tmp_path / "pretrained_model")
        _wait_for_port(port, server, server_out, timeout_s=90)
        command_log = tmp_path / "commands.jsonl"
        # A loaded test box can stall the control loop: the robot's observation-age limit is widened for that.
        client = start([sys.executable, "-m", "lerobot.async_inference.robot_client", "--robot.type=franka",
                         "--robot.backend=mujoco", f"--robot.cameras={CAMERAS}",
                         f"--robot.command_log_path={command_log}", "--robot.max_observation_age_s=2",
                         "--task=move the arm", f"--server_address=127.0.0.1:{port}", "--policy_type=vgdp",
                         f"--pretrained_name_or_path={checkpoint}", "--policy_device=cpu",
                         f"--actions_per_chunk={ACTIONS_PER_CHUNK}", f"--fps={FPS}"], tmp_path / "client", client_out)
        records = _wait_for_actions(command_log, client, client_out, ACTIONS_TO_EXECUTE, timeout_s=120)
        stop(client)
    finally:
        for process in (client, server):
            if process is not None:
                stop(process)

    server_log = server_out.read_text()
    assert "Policy type: vgdp" in server_log and "Error in StreamActions" not in server_log, server_log[-4000:]
    # VGDP chunks of actions_per_chunk actions, computed with a valid cloud (else VGDP warns it acts without it).
    assert server_log.count(f"action shape: torch.Size([1, {ACTIONS_PER_CHUNK}, 8])") >= 2, server_log[-4000:]
    assert "is missing or invalid" not in server_log, server_log[-4000:]
    client_log = client_out.read_text()
    assert "Client stopped" in client_log, f"client exit code {client.returncode}:\n{client_log[-4000:]}"

    requested = np.array([record["requested"] for record in records])
    measured = np.array([record["measured"] for record in records])
    sent = np.array([record["sent"] for record in records])
    # The postprocessor unnormalized the chunks into the checkpoint's action range.
    assert np.all((requested >= LOW - 1e-4) & (requested <= HIGH + 1e-4)) and np.ptp(requested[:, 0]) > 0
    # The arm executed them: it left home towards the side every target lies on.
    moved = measured[-1, :7] - HOME_QPOS
    assert np.abs(moved).max() > 0.005 and moved @ (sent[:, :7].mean(axis=0) - HOME_QPOS) > 0, measured

    latency = _server_latencies_ms(tmp_path / "server")
    assert latency["one_way"] and latency["inference"] and latency["total"], latency
    print(f"\nasync inference ({len(records)} actions executed): " + " | ".join(
        f"{name} median {np.median(values):.1f} ms (max {max(values):.1f}, n={len(values)})"
        for name, values in latency.items()))
