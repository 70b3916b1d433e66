"""Demonstrations of Meta-World's own scripted policies with depth, written as LeRobotDatasets.

    vgdp-generate-demos --env=metaworld --task box-close [hammer ...] --episodes 10 --root DIR \
        [--image-size 128] [--seed 0] [--repo-id local/vgdp_metaworld_box-close-v3]

As DP3 records them: the task's ``metaworld.policies`` expert, only its successful episodes kept. The dataset holds
``observation.images.corner2`` (RGB video), ``observation.images.corner2_depth`` (LeRobot's depth video, metres in,
``info.is_depth_map: true``, the camera intrinsics/extrinsics and the point-cloud crop box ``workspace_bounds`` in
its ``info``), ``observation.state`` and ``action`` (LeRobot's Meta-World conventions, 4 each) and ``task`` (the
instruction), at Meta-World's 80 fps. With one task ``--root`` is the dataset; with several, each task's dataset
is ``<root>/<task>``, and a task whose expert succeeds too rarely is skipped with a message (no dataset written).
Writing is atomic, as for ``vgdp_franka`` (``lerobot_vgdp.cli.generate_demos.write_dataset``).
"""

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lerobot_vgdp.cli.generate_demos import (
    DEPTH_MAX_M,
    ExpertFailedError,
    check_episodes,
    check_new_root,
    load_lerobot_datasets,
    record_successful_episodes,
    write_dataset,
)
from lerobot_vgdp.envs.metaworld import DEPTH_KEY, RGB_KEY
from lerobot_vgdp.envs.metaworld_tasks import CAMERA, DP3_CAMERA_POSITION, FPS, canonical_task
from lerobot_vgdp.geometry.camera import CameraIntrinsics, camera_feature_info

if TYPE_CHECKING:  # Meta-World and MuJoCo load when demonstrations are made, not for --help
    from lerobot_vgdp.sim.metaworld_env import MetaworldRGBDEnv

# Names of LeRobot 0.7's Meta-World state and action (its sim_settings): hand position + gripper opening, hand
# displacement + gripper command.
STATE_NAMES = ["eef.x", "eef.y", "eef.z", "gripper.opening"]
ACTION_NAMES = ["eef.delta.x", "eef.delta.y", "eef.delta.z", "gripper.command"]
# The point-cloud crop box (base = world frame, metres): Meta-World's hand space in x and y (SawyerXYZEnv's
# _HAND_SPACE, with every object and goal of the tasks), z from 1 cm above the table top (z = 0) as DP3 and
# vgdp_franka crop the table away, up to above the shelves and the hoop.
WORKSPACE_BOUNDS = [[-0.525, 0.3, 0.01], [0.525, 1.05, 0.5]]
# Where the depth encoder's range starts: a pixel with no return (0) comes back as this, below the point-cloud
# step's MIN_DEPTH_M, so it stays invalid (from DEPTH_MIN_M it would come back as a point 10 cm from the camera).
NO_RETURN_DEPTH_M = 0.01


def metaworld_features(image_size: int, intrinsics: CameraIntrinsics, extrinsics: np.ndarray) -> dict:
    """LeRobot features of the demonstrations (the camera is fixed: one static camera pose)."""
    image_names = ["height", "width", "channels"]
    return {
        RGB_KEY: {"dtype": "video", "shape": (image_size, image_size, 3), "names": image_names},
        DEPTH_KEY: {
            "dtype": "video", "shape": (image_size, image_size, 1), "names": image_names,
            "info": {"is_depth_map": True, **camera_feature_info(intrinsics, extrinsics),
                     "workspace_bounds": WORKSPACE_BOUNDS},
        },
        "observation.state": {"dtype": "float32", "shape": (4,), "names": STATE_NAMES},
        "action": {"dtype": "float32", "shape": (4,), "names": ACTION_NAMES},
    }


def run_metaworld_episode(env: "MetaworldRGBDEnv", seed: int) -> tuple[list[dict], bool]:
    """One scripted-policy rollout; frames hold the observation at each step and the action taken from it."""
    observation, _ = env.reset(seed=seed)
    frames, success = [], False
    for _ in range(env.max_episode_steps):
        action = env.expert_action()
        depth = observation[f"{CAMERA}_depth"]
        frames.append({
            RGB_KEY: observation["pixels"][CAMERA],
            # Beyond the encoder's range (the far floor) is "no return", as a depth camera past its range reports,
            # instead of a false surface at the range's end.
            DEPTH_KEY: np.where(depth <= DEPTH_MAX_M, depth, np.float32(0.0)),
            "observation.state": observation["agent_pos"],
            "action": action,
        })
        observation, _, terminated, truncated, info = env.step(action)
        success = info["is_success"]
        if terminated or truncated:
            break
    return frames, success


def generate_metaworld_demos(tasks: list[str], episodes: int, root: str | Path, image_size: int = 128,
                             seed: int = 0, repo_id: str | None = None,
                             camera_position: tuple[float, float, float] = DP3_CAMERA_POSITION) -> list[Path]:
    """Writes ``episodes`` successful scripted-policy episodes of each task; returns the datasets written.

    One task: ``root`` is the dataset, and a failing expert raises :class:`ExpertFailedError`. Several: one dataset
    per task under ``root``, a failing task skipped with a message.
    """
    tasks = [canonical_task(task) for task in tasks]
    check_episodes(episodes)
    roots = [check_new_root(root)] if len(tasks) == 1 else [check_new_root(Path(root) / task) for task in tasks]
    if repo_id is not None and len(tasks) > 1:
        raise ValueError("'repo_id' names one dataset; leave it out for several tasks (local/vgdp_metaworld_<task>).")
    written = []
    for task, task_root in zip(tasks, roots, strict=True):
        try:
            _generate_task(task, episodes, task_root, image_size, seed, repo_id, camera_position)
        except ExpertFailedError as error:
            if len(tasks) == 1:
                raise
            print(f"Skipped {task}: {error} No dataset written.")
            continue
        written.append(task_root)
    return written


def _generate_task(task: str, episodes: int, root: Path, image_size: int, seed: int, repo_id: str | None,
                   camera_position: tuple[float, float, float]) -> None:
    load_lerobot_datasets()
    from lerobot_vgdp.sim.metaworld_env import MetaworldRGBDEnv

    env = MetaworldRGBDEnv(task, image_size=image_size, camera_position=camera_position)
    try:
        features = metaworld_features(image_size, env.intrinsics, env.extrinsics)
        discarded = write_dataset(
            root, repo_id or f"local/vgdp_metaworld_{task}", FPS, features, "sawyer",
            lambda dataset: record_successful_episodes(dataset, episodes, lambda s: run_metaworld_episode(env, s),
                                                       env.task_description, task, seed),
            depth_min_m=NO_RETURN_DEPTH_M,
        )
    finally:
        env.close()
    print(f"Wrote {episodes} successful episodes of {task} to {root}; discarded {discarded} failed episodes.")
