"""Stock lerobot-teleoperate / -record / -replay / -train / -rollout on the Franka MuJoCo backend + a simulated GELLO.

The GELLO is a Dynamixel chain simulated on a pty created by this test process (Protocol 2.0 packets on a
serial line); the subprocess opens it by path with ``--teleop.port=/dev/pts/N``, through LeRobot's own bus.
No ``--*.discover_packages_path`` flag anywhere: LeRobot imports ``lerobot_policy_vgdp`` by itself, which
registers ``franka``, ``gello`` and the ``*_rgbd`` cameras. What reached the arm is read back from the
robot's command log (``--robot.command_log_path``).
"""

import json
import os
import select
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lerobot_vgdp.franka_conventions import GRIPPER_MAX_WIDTH, HOME_QPOS, JOINT_LIMITS
from lerobot_vgdp.robots.franka.command_log import read_command_log
from lerobot_vgdp.teleoperators.gello.simulated_device import SimulatedGelloDevice, gentle_motion, ticks_for_pose

BIN = Path(sys.executable).parent
FPS = 10
# A simulated Franka and a simulated GELLO serve real-time loops: one xdist worker at a time runs simulated hardware
# (tests/conftest.py, "simulated_hardware").
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("simulated_hardware")]


def _answer_prompts(process: subprocess.Popen, prompts_and_actions, timeout_s: float = 120) -> str:
    """Waits for each prompt on the process's stdout, runs its action, then presses ENTER."""
    seen, deadline = b"", time.monotonic() + timeout_s
    for prompt, action in prompts_and_actions:
        while prompt.encode() not in seen:
            if time.monotonic() > deadline or process.poll() is not None:
                raise AssertionError(f"no prompt {prompt!r}; output so far:\n{seen.decode()[-3000:]}")
            if select.select([process.stdout], [], [], 0.5)[0]:
                seen += os.read(process.stdout.fileno(), 4096)
        seen = seen[seen.index(prompt.encode()) + len(prompt):]
        action()
        process.stdin.write(b"\n")
        process.stdin.flush()
    return seen.decode()


@pytest.fixture(scope="module")
def gello_setup(tmp_path_factory):
    """A moving simulated GELLO and its calibration file, made by ``lerobot-calibrate`` against the device."""
    calibration_dir = tmp_path_factory.mktemp("gello_calibration")
    with SimulatedGelloDevice() as device:
        process = subprocess.Popen(
            [str(BIN / "lerobot-calibrate"), "--teleop.type=gello", f"--teleop.port={device.port}", "--teleop.id=sim",
             f"--teleop.calibration_dir={calibration_dir}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        )
        try:
            _answer_prompts(process, [
                ("with the trigger released (gripper open), then press ENTER", lambda: None),
                ("Squeeze the trigger fully (gripper closed) and press ENTER",
                 lambda: device.set_ticks(ticks_for_pose(HOME_QPOS, 0.0))),
            ])
            assert process.wait(timeout=60) == 0
        finally:
            process.kill()
        assert (calibration_dir / "sim.json").is_file()
        device.motion = gentle_motion
        yield device, calibration_dir


def _teleop_args(gello_setup) -> list[str]:
    device, calibration_dir = gello_setup
    return [
        "--robot.type=franka",
        "--robot.backend=mujoco",
        "--teleop.type=gello",
        f"--teleop.port={device.port}",
        "--teleop.id=sim",
        f"--teleop.calibration_dir={calibration_dir}",
    ]


def _run(command: list[str], timeout: int = 240, expect_success: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run(
        [str(BIN / command[0]), *command[1:]], capture_output=True, text=True, timeout=timeout, env=os.environ.copy()
    )
    if expect_success:
        assert result.returncode == 0, f"{command[0]} failed:\n{result.stdout[-3000:]}\n{result.stderr[-6000:]}"
    return result


def _record_args(root: Path, num_episodes: int, episode_time_s: float) -> list[str]:
    return [
        "--dataset.repo_id=local/franka_gello",
        f"--dataset.root={root}",
        "--dataset.single_task=move around",
        "--dataset.push_to_hub=false",
        f"--dataset.num_episodes={num_episodes}",
        f"--dataset.episode_time_s={episode_time_s}",
        "--dataset.reset_time_s=0",
        f"--dataset.fps={FPS}",
        "--play_sounds=false",
    ]


@pytest.fixture(scope="module")
def recorded_dataset(gello_setup, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("record") / "franka_gello"
    _run(["lerobot-record", *_teleop_args(gello_setup), *_record_args(root, num_episodes=2, episode_time_s=2)])
    return root


def test_teleoperate_runs_and_stops_cleanly(gello_setup):
    result = _run(["lerobot-teleoperate", *_teleop_args(gello_setup), "--teleop_time_s=2", f"--fps={FPS}"])
    assert "Traceback" not in result.stderr


def test_record_writes_rgbd_episodes_with_camera_params(recorded_dataset):
    from lerobot.datasets import LeRobotDataset

    info = json.loads((recorded_dataset / "meta" / "info.json").read_text())
    assert info["robot_type"] == "franka" and info["total_episodes"] == 2
    features = info["features"]
    assert features["observation.state"]["names"] == [f"joint_{i}.pos" for i in range(1, 8)] + ["gripper.pos"]
    assert features["action"]["names"] == features["observation.state"]["names"]
    assert features["observation.images.front"]["shape"] == [96, 128, 3]
    depth_info = features["observation.images.front_depth"]["info"]
    assert depth_info["is_depth_map"] is True and depth_info["depth_unit"] == "mm"
    assert depth_info["camera_intrinsics"]["width"] == 128 and depth_info["camera_intrinsics"]["height"] == 96
    extrinsics = np.array(depth_info["camera_extrinsics"])
    np.testing.assert_allclose(extrinsics[:3, 3], [1.1, 0.0, 0.75], atol=1e-6)  # the default camera position

    dataset = LeRobotDataset("local/franka_gello", root=recorded_dataset, video_backend="pyav")
    depth = dataset[0]["observation.images.front_depth"].numpy()
    assert depth.shape == (1, 96, 128)
    # The floor and arm are 0.5 … 3 m from the camera: millimetres, not metres.
    assert 500 < np.median(depth[depth > 0]) < 3000
    states = np.stack([dataset[i]["observation.state"].numpy() for i in range(len(dataset))])
    assert np.ptp(states[:, 0]) > 0.02, "the arm did not follow GELLO"


def _recorded_states(root: Path, episode: int) -> np.ndarray:
    from lerobot.datasets import LeRobotDataset

    dataset = LeRobotDataset("local/franka_gello", root=root, episodes=[episode], video_backend="pyav")
    return np.stack([dataset[i]["observation.state"].numpy() for i in range(len(dataset))])


def _assert_within_safety_limits(records: list[dict], max_joint_step: float, margin: float) -> None:
    measured = np.array([record["measured"] for record in records])
    sent = np.array([record["sent"] for record in records])
    assert np.all(np.abs(sent[:, :7] - measured[:, :7]) <= max_joint_step + 1e-9), "a step exceeded max_joint_step"
    assert np.all(sent[:, :7] >= JOINT_LIMITS[:, 0] + margin - 1e-9)
    assert np.all(sent[:, :7] <= JOINT_LIMITS[:, 1] - margin + 1e-9)
    assert np.all((sent[:, 7] >= 0) & (sent[:, 7] <= GRIPPER_MAX_WIDTH))


def test_replay_follows_the_recorded_trajectory(recorded_dataset, tmp_path):
    log_path = tmp_path / "replay_commands.jsonl"
    _run(["lerobot-replay", "--robot.type=franka", "--robot.backend=mujoco", f"--robot.command_log_path={log_path}",
          "--dataset.repo_id=local/franka_gello", f"--dataset.root={recorded_dataset}", "--dataset.episode=0",
          "--play_sounds=false"])
    records = read_command_log(log_path)
    recorded = _recorded_states(recorded_dataset, episode=0)
    replayed = np.array([record["measured"] for record in records])
    assert replayed.shape == recorded.shape
    # Both runs start at home and follow the same targets at the same rate; allow one frame of lag.
    np.testing.assert_allclose(replayed[2:, :7], recorded[2:, :7], atol=0.06)
    assert np.ptp(replayed[:, 0]) > 0.02, "the replayed arm did not move"
    _assert_within_safety_limits(records, max_joint_step=0.05, margin=0.01)


@pytest.fixture(scope="module")
def trained_checkpoint(recorded_dataset, tmp_path_factory) -> Path:
    output_dir = tmp_path_factory.mktemp("train") / "vgdp"
    _run(["lerobot-train", "--policy.type=vgdp", "--policy.device=cpu", "--policy.push_to_hub=false",
          "--policy.down_dims=[32,64]", "--policy.num_points=256", "--dataset.repo_id=local/franka_gello",
          f"--dataset.root={recorded_dataset}", "--steps=2", "--batch_size=2", "--num_workers=0", "--save_freq=2",
          f"--output_dir={output_dir}"], timeout=300)
    return output_dir / "checkpoints" / "last" / "pretrained_model"


def test_rollout_drives_the_arm_within_the_safety_limits(trained_checkpoint, tmp_path):
    log_path = tmp_path / "rollout_commands.jsonl"
    # A tight step bound, so an untrained policy's jumpy chunk has to be clamped. A policy call takes seconds on
    # a loaded 2-core CPU box, and the action it returns is that old: the age limit and the duration allow for it.
    _run(["lerobot-rollout", "--strategy.type=base", f"--policy.path={trained_checkpoint}", "--robot.type=franka",
          "--robot.backend=mujoco", "--robot.max_joint_step_rad=0.02", "--robot.max_observation_age_s=30",
          f"--robot.command_log_path={log_path}", "--duration=15", f"--fps={FPS}", "--task=move around",
          "--return_to_initial_position=false", "--play_sounds=false"], timeout=300)
    records = read_command_log(log_path)
    # One policy call yields a chunk of n_action_steps=8 actions, sent one per control step.
    assert len(records) >= 4, f"only {len(records)} actions reached the arm"
    measured = np.array([record["measured"] for record in records])
    assert np.abs(measured[:, :7] - HOME_QPOS).max() > 0.01, "the policy did not move the arm"
    _assert_within_safety_limits(records, max_joint_step=0.02, margin=0.01)


def test_recording_interrupted_by_a_vanished_gello_keeps_the_saved_episode(gello_setup, tmp_path):
    device, _ = gello_setup
    root = tmp_path / "interrupted"

    def unplug_after_first_episode(elapsed_s):
        # save_episode() of episode 0 writes the first data file; from then on the bus is silent.
        if (root / "data").is_dir() and any((root / "data").rglob("*.parquet")):
            device.unplugged_ids = set(device.models)
        return gentle_motion(elapsed_s)

    device.motion = unplug_after_first_episode
    try:
        result = _run(["lerobot-record", *_teleop_args(gello_setup), *_record_args(root, 2, episode_time_s=1)],
                      expect_success=False)
    finally:
        device.motion, device.unplugged_ids = gentle_motion, set()
    assert result.returncode != 0
    assert "GELLO: lost the Dynamixel bus" in result.stderr
    from lerobot.datasets import LeRobotDataset

    dataset = LeRobotDataset("local/franka_gello", root=root, video_backend="pyav")
    # LeRobot's wall-clock loop records at most FPS frames in the 1 s episode, fewer when a step overruns its period.
    assert dataset.num_episodes == 1 and 0 < len(dataset) <= FPS
    assert dataset[len(dataset) - 1]["observation.images.front_depth"].shape == (1, 96, 128)


def test_lerobot_setup_motors_sets_up_a_factory_new_gello():
    # docs/real_robot.md's command, on eight factory-new XL330s (all id 1 at 57,600 baud), plugged in one by one.
    with SimulatedGelloDevice(factory_new=True) as device:
        process = subprocess.Popen(
            [str(BIN / "lerobot-setup-motors"), "--teleop.type=gello", f"--teleop.port={device.port}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        )
        names = ["gripper", *[f"joint_{i}" for i in range(7, 0, -1)]]
        slots = [8, 7, 6, 5, 4, 3, 2, 1]

        def plug_in(slot):
            return lambda: setattr(device, "connected_slots", {slot})

        try:
            prompts = [(f"'{name}' servo only", plug_in(slot)) for name, slot in zip(names, slots, strict=True)]
            _answer_prompts(process, prompts)
            assert process.wait(timeout=120) == 0
        finally:
            process.kill()
        assert [device.servo_settings(slot) for slot in range(1, 9)] == [(slot, 57_600) for slot in range(1, 9)]


@pytest.fixture
def simulated_franka() -> str:
    """The dry run's simulated Franka, started as docs/real_robot.md starts it; yields its address.

    A process of its own: its 1 kHz server loop would starve this process's simulated GELLO of the GIL.
    """
    pytest.importorskip("franky")
    pytest.importorskip("franky_sim")
    process = subprocess.Popen([sys.executable, "-m", "lerobot_vgdp.robots.franka.simulated_franka"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = process.stdout.readline()
        assert line.startswith("Simulated Franka on "), f"unexpected output: {line!r}"
        yield line.split()[3]
    finally:
        process.terminate()
        process.wait(timeout=30)


def test_record_on_the_simulated_franka_through_franky(gello_setup, simulated_franka, tmp_path):
    # docs/real_robot.md's dry run of the real path: franky and libfranka against the simulated Franka.
    device, calibration_dir = gello_setup
    root, log_path = tmp_path / "franky_record", tmp_path / "franky_commands.jsonl"
    _run(["lerobot-record", "--robot.type=franka", "--robot.backend=franky",
          f"--robot.robot_ip={simulated_franka}", "--robot.model=fr3", "--robot.realtime=false",
          f"--robot.command_log_path={log_path}", "--teleop.type=gello",
          f"--teleop.port={device.port}", "--teleop.id=sim", f"--teleop.calibration_dir={calibration_dir}",
          *_record_args(root, num_episodes=1, episode_time_s=3)])
    records = read_command_log(log_path)
    assert len(records) >= 2 * FPS
    measured = np.array([record["measured"] for record in records])
    assert np.ptp(measured[:, 0]) > 0.02, "the simulated Franka did not follow GELLO"
    from lerobot.datasets import LeRobotDataset

    dataset = LeRobotDataset("local/franka_gello", root=root, video_backend="pyav")
    assert dataset.num_episodes == 1 and len(dataset) >= 2 * FPS


def test_plugin_import_loads_no_simulator_or_hardware_sdk():
    heavy = ["mujoco", "gymnasium_robotics", "dynamixel_sdk", "pyrealsense2", "franky"]
    probe = (
        "import sys, lerobot_policy_vgdp; "
        f"print([m for m in {heavy!r} if m in sys.modules])"
    )
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.strip().splitlines()[-1] == "[]"
