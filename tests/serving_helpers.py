"""What the end-to-end serving tests share: a tiny VGDP checkpoint for the simulated Franka's camera, and the
subprocess handling of a server and a robot-side client (tests/test_policy_server.py for LeRobot 0.6's async
inference, tests/test_remote_inference_07.py for 0.7's remote inference).

The checkpoint is untrained and saved with its processors, so the server's preprocessor computes the point cloud
from the robot's depth map: the tests prove the plumbing, not the policy.
"""

import os
import signal
import socket
import subprocess
from pathlib import Path

import numpy as np
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.factory import make_pre_post_processors

from lerobot_vgdp.cameras.configs import MujocoRGBDCameraConfig
from lerobot_vgdp.franka_conventions import GRIPPER_MAX_WIDTH, HOME_QPOS
from lerobot_vgdp.policy.configuration_vgdp import VGDPConfig
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy
from lerobot_vgdp.robots.franka import FrankaConfig
from lerobot_vgdp.robots.franka.franka import Franka

WIDTH, HEIGHT = 64, 48
ACTIONS_PER_CHUNK = 4
# The checkpoint's min/max stats, gripper fully open to closed: the state around home, the actions all on one side of
# it, so whatever the untrained policy samples, every joint is driven the same way (a range around home let its
# random targets cancel out, and the arm's net motion had no direction to test).
STATE_LOW = np.append(HOME_QPOS - 0.3, 0.0).astype(np.float32)
STATE_HIGH = np.append(HOME_QPOS + 0.3, GRIPPER_MAX_WIDTH).astype(np.float32)
LOW = np.append(HOME_QPOS + 0.1, 0.0).astype(np.float32)
HIGH = np.append(HOME_QPOS + 0.4, GRIPPER_MAX_WIDTH).astype(np.float32)
RGB, DEPTH = "observation.images.front", "observation.images.front_depth"


def environment() -> dict[str, str]:
    # One thread per process: the test box runs other jobs, and each process here needs only one.
    return os.environ | {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1",
                         "PYTHONUNBUFFERED": "1", "PYTHONFAULTHANDLER": "1"}


def _sim_camera_params() -> tuple[dict[str, float], list[list[float]]]:
    """Intrinsics and extrinsics of the camera the client's simulated robot will have (same config)."""
    camera = MujocoRGBDCameraConfig(width=WIDTH, height=HEIGHT)
    robot = Franka(FrankaConfig(backend="mujoco", cameras={"front": camera}))
    robot.connect()
    try:
        camera = robot.cameras["front"]
        return camera.intrinsics.to_dict(), camera.extrinsics.tolist()
    finally:
        robot.disconnect()


def tiny_checkpoint(directory: Path) -> Path:
    """An untrained CPU-sized VGDP with the franka robot's features, saved as a training run saves it."""
    intrinsics, extrinsics = _sim_camera_params()
    config = VGDPConfig(device="cpu", down_dims=(16, 32), fusion_dim=32, pointnet_dims=(16, 32), horizon=8,
                        n_action_steps=ACTIONS_PER_CHUNK, num_inference_steps=2, use_ema=False, num_points=128,
                        camera_intrinsics=intrinsics, camera_extrinsics=extrinsics, push_to_hub=False)
    config.input_features = {
        RGB: PolicyFeature(FeatureType.VISUAL, (3, HEIGHT, WIDTH)),
        DEPTH: PolicyFeature(FeatureType.VISUAL, (1, HEIGHT, WIDTH)),
        "observation.state": PolicyFeature(FeatureType.STATE, (8,)),
    }
    config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (8,))}
    stats = {"observation.state": {"min": torch.from_numpy(STATE_LOW), "max": torch.from_numpy(STATE_HIGH)},
             "action": {"min": torch.from_numpy(LOW), "max": torch.from_numpy(HIGH)},
             RGB: {"mean": torch.full((3, 1, 1), 0.5), "std": torch.full((3, 1, 1), 0.25)}}
    torch.manual_seed(0)
    policy = VGDPPolicy(config)
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=stats)
    for part in (policy, preprocessor, postprocessor):
        part.save_pretrained(directory)
    return directory


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def start(command: list[str], cwd: Path, output: Path) -> subprocess.Popen:
    cwd.mkdir(parents=True, exist_ok=True)  # LeRobot writes its logs/ folder into the working directory
    with open(output, "wb") as sink:
        return subprocess.Popen(command, cwd=cwd, stdout=sink, stderr=subprocess.STDOUT, env=environment(),
                                preexec_fn=_ctrl_c_as_in_a_shell)


def _ctrl_c_as_in_a_shell() -> None:
    # An ignored or blocked SIGINT survives exec, and Python then installs no KeyboardInterrupt handler: under
    # make test-slow's xdist workers the client ran on for a minute after Ctrl-C in 3 of 4 runs (never alone).
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def stop(process: subprocess.Popen, timeout_s: float = 20) -> None:
    """Ctrl-C, as a user stops it; a process still running after ``timeout_s`` prints every thread's stack
    (PYTHONFAULTHANDLER + SIGABRT) into its output for the failure message, then is killed."""
    if process.poll() is not None:
        return
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=timeout_s)
        return
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGABRT)
    try:
        process.wait(timeout=5)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
