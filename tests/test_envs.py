"""Simulated Franka RGB-D benchmark: experts, randomization, camera geometry, bad arguments."""

import dataclasses
import os
import subprocess
import sys

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from lerobot_vgdp.constants import TASK_NAMES
from lerobot_vgdp.envs.configs import GYM_ID, VgdpFrankaEnv
from lerobot_vgdp.sim import franka_model
from lerobot_vgdp.sim.franka_env import FrankaRGBDEnv
from lerobot_vgdp.sim.randomization import CAMERA_OFFSET_POOLS, HUE_POOLS, TABLE_POSE_POOLS, TEXTURE_POOLS
from lerobot_vgdp.sim.scene import WORKSPACE_BOUNDS
from lerobot_vgdp.sim.tasks import OOD_POSITION_MARGIN, OOD_YAW_MARGIN, TASKS, Placement

IMAGE_SIZE = 64


def run_expert(env: FrankaRGBDEnv, seed: int) -> bool:
    env.reset(seed=seed)
    expert = env.expert()
    for _ in range(env.max_episode_steps):
        _, _, terminated, truncated, info = env.step(expert.act(env.data))
        if terminated or truncated:
            return bool(info["is_success"])
    return False


def test_franka_model_home_pose_and_state_roundtrip():
    model = franka_model.franka_spec().compile()
    data = mujoco.MjData(model)
    indices = franka_model.FrankaIndices.from_model(model)
    np.testing.assert_allclose(model.jnt_range[:7], franka_model.JOINT_LIMITS)
    state = np.append(franka_model.HOME_QPOS, 0.05)
    franka_model.set_joint_positions(model, data, indices, state)
    # Franka's ready pose: hand 0.307 m in front of the base, 0.487 m up, pointing down
    np.testing.assert_allclose(data.site_xpos[indices.end_effector_site], [0.307, 0.0, 0.487], atol=2e-3)
    np.testing.assert_allclose(data.site_xmat[indices.end_effector_site].reshape(3, 3)[:, 2], [0, 0, -1], atol=1e-2)
    mujoco.mj_step(model, data, nstep=500)
    np.testing.assert_allclose(franka_model.read_state(data, indices), state, atol=1e-3)
    with pytest.raises(ValueError, match="action"):
        franka_model.set_action(data, indices, np.zeros(7))


def test_missing_gymnasium_robotics_names_the_package(monkeypatch):
    franka_model.franka_assets_dir.cache_clear()
    monkeypatch.setattr(franka_model.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(ModuleNotFoundError, match="gymnasium-robotics"):
        franka_model.franka_spec()


@pytest.mark.slow  # a fresh interpreter imports LeRobot and torch: ~10-20 s
def test_plugin_import_is_light_and_headless_env_defaults_to_egl():
    script = (
        "import os, sys\n"
        "import lerobot_policy_vgdp\n"  # what every LeRobot CLI imports: it must not load MuJoCo, nor pick its GL
        "print('mujoco' in sys.modules, os.environ.get('MUJOCO_GL'))\n"
        "from lerobot_vgdp.sim.franka_env import FrankaRGBDEnv\n"
        "observation, _ = FrankaRGBDEnv(task='close_box', image_size=16).reset(seed=0)\n"
        "assert observation['pixels']['front'].any()\n"
        "print(os.environ['MUJOCO_GL'], 'gymnasium_robotics' in sys.modules)\n"
    )
    environment = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")}
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=environment,
                            timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.split() == ["False", "None", "egl", "False"]


def test_task_names_match_the_registry():
    assert set(TASK_NAMES) == set(TASKS)
    assert len({task.language for task in TASKS.values()}) == len(TASKS)


@pytest.mark.parametrize("task", ["close_box", "stack_cube"])
def test_expert_succeeds_at_level_0(task):
    env = FrankaRGBDEnv(task=task, level=0, image_size=IMAGE_SIZE, render_images=False)
    assert sum(run_expert(env, seed) for seed in range(2)) == 2


@pytest.mark.slow
@pytest.mark.parametrize("task", sorted(TASKS))
@pytest.mark.parametrize(("level", "split"), [(0, "iid"), (0, "ood"), (2, "iid"), (2, "ood")])
def test_expert_succeeds_on_every_task(task, level, split):
    # The expert reads the simulator's state, not the camera: skipping the rendering (~80 % of an episode's time
    # on llvmpipe) changes nothing it does.
    env = FrankaRGBDEnv(task=task, level=level, split=split, image_size=IMAGE_SIZE, render_images=False)
    assert sum(run_expert(env, seed) for seed in range(3)) >= 3


def test_pools_are_disjoint():
    for pools in (TEXTURE_POOLS, HUE_POOLS, TABLE_POSE_POOLS, CAMERA_OFFSET_POOLS):
        assert pools["iid"] and pools["ood"]
        assert not set(pools["iid"]) & set(pools["ood"])


def test_level_2_changes_pixels_and_camera_but_is_reproducible():
    env = FrankaRGBDEnv(task="stack_cube", level=2, split="iid", image_size=IMAGE_SIZE)
    first, _ = env.reset(seed=1)
    second, _ = env.reset(seed=2)
    again, _ = env.reset(seed=1)
    assert np.abs(first["pixels"]["front"].astype(int) - second["pixels"]["front"]).mean() > 5
    assert not np.allclose(first["front_extrinsics"], second["front_extrinsics"])
    np.testing.assert_array_equal(first["pixels"]["front"], again["pixels"]["front"])
    np.testing.assert_array_equal(first["front_extrinsics"], again["front_extrinsics"])


def test_level_0_scene_is_fixed_and_ood_draws_from_held_out_pools():
    fixed = FrankaRGBDEnv(task="stack_cube", level=0, image_size=IMAGE_SIZE)
    poses = [fixed.reset(seed=seed)[0]["front_extrinsics"] for seed in range(2)]
    np.testing.assert_array_equal(*poses)
    ood = FrankaRGBDEnv(task="stack_cube", level=2, split="ood", image_size=IMAGE_SIZE)
    for seed in range(3):
        ood.reset(seed=seed)
        assert set(ood.variation.textures.values()) <= set(TEXTURE_POOLS["ood"])
        assert ood.variation.table_pose in TABLE_POSE_POOLS["ood"]


def test_ood_start_poses_lie_in_a_ring_around_the_iid_ranges():
    placement = Placement(x=(-0.12, 0.0), y=(-0.15, 0.15), yaw=(-0.25, 0.25))
    rng = np.random.default_rng(0)
    iid, ood = (np.array([placement.draw(rng, split) for _ in range(500)]) for split in ("iid", "ood"))

    def in_iid_rectangle(poses: np.ndarray) -> np.ndarray:
        return (poses[:, 0] >= -0.12) & (poses[:, 0] <= 0.0) & (np.abs(poses[:, 1]) <= 0.15)

    assert in_iid_rectangle(iid).all() and np.abs(iid[:, 2]).max() <= 0.25
    assert not in_iid_rectangle(ood).any()
    assert ood[:, 0].min() >= -0.12 - OOD_POSITION_MARGIN and ood[:, 0].max() <= OOD_POSITION_MARGIN
    assert np.abs(ood[:, 1]).max() <= 0.15 + OOD_POSITION_MARGIN
    assert 0.25 < np.abs(ood[:, 2]).max() <= 0.25 + OOD_YAW_MARGIN


def test_level_0_ood_episodes_are_not_the_iid_ones():
    # Level 0 randomizes nothing but the start poses, so OOD there must differ in them (the same seed once gave
    # the same episode in both splits).
    box = next(iter(TASKS["close_box"].placements))
    envs = {split: FrankaRGBDEnv(task="close_box", level=0, split=split, image_size=IMAGE_SIZE, render_images=False)
            for split in ("iid", "ood")}
    for seed in range(3):
        for env in envs.values():
            env.reset(seed=seed)
        assert np.linalg.norm(envs["iid"].data.body(box).xpos - envs["ood"].data.body(box).xpos) > 1e-3


def test_backprojected_depth_lands_on_the_object_surface_at_level_2():
    env = FrankaRGBDEnv(task="stack_cube", level=2, split="ood", image_size=128)
    observation, _ = env.reset(seed=3)
    cube = env.model.geom("large_cube_geom")
    mask = env.camera.render_segmentation(env.data) == cube.id
    assert mask.sum() > 10
    intrinsics = env.camera.intrinsics
    rows, cols = np.nonzero(mask)
    depth = observation["front_depth"][rows, cols, 0].astype(np.float64)
    camera_points = np.stack([(cols - intrinsics.cx) / intrinsics.fx * depth,
                              (rows - intrinsics.cy) / intrinsics.fy * depth, depth], axis=1)
    extrinsics = observation["front_extrinsics"].astype(np.float64).reshape(4, 4)
    base_points = camera_points @ extrinsics[:3, :3].T + extrinsics[:3, 3]
    # distance of each point to the box surface, in the box's frame
    local = (base_points - env.data.geom_xpos[cube.id]) @ env.data.geom_xmat[cube.id].reshape(3, 3)
    half = env.model.geom_size[cube.id]
    outside = np.linalg.norm(np.maximum(np.abs(local) - half, 0), axis=1)
    inside = (half - np.abs(local)).min(axis=1)
    surface_distance = np.where(outside > 0, outside, np.maximum(inside, 0))
    assert np.percentile(surface_distance, 95) < 1e-3


def _world_corners(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> np.ndarray:
    """The 8 world-frame corners of a geom's bounding box."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    local = model.geom_aabb[geom, :3] + signs * model.geom_aabb[geom, 3:]
    return local @ data.geom_xmat[geom].reshape(3, 3).T + data.geom_xpos[geom]


@pytest.mark.parametrize("task", sorted(TASKS))
def test_workspace_box_keeps_objects_and_cuts_table_top_floor_wall_and_base(task):
    low, high = np.array(WORKSPACE_BOUNDS)
    env = FrankaRGBDEnv(task=task, level=2, split="ood", image_size=16, render_images=False)
    model, data = env.model, env.data
    items = {name: [g for g in range(model.ngeom) if model.geom(g).name.startswith(name)] for name in env.task.colored}
    assert items and all(items.values())
    for seed in range(3):
        observation, _ = env.reset(seed=seed)
        for name, geoms in items.items():  # every item stays in the box in x and y, and stands 2 cm into it
            corners = np.concatenate([_world_corners(model, data, g) for g in geoms])
            assert (corners[:, :2] >= low[:2]).all() and (corners[:, :2] <= high[:2]).all(), (seed, name, corners)
            assert corners[:, 2].max() >= low[2] + 0.02 and (corners[:, 2] <= high[2]).all(), (seed, name, corners)
    assert not observation["pixels"]["front"].any() and env.camera._renderer is None  # nothing was rendered
    assert 0.0 < low[2] < 0.02 < high[2]  # the table top (z = 0) is cropped away, as in DP3
    assert model.geom("floor").pos[2] < low[2] and model.geom("wall").pos[0] < low[0]
    base = [g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(franka_model.BASE_BODY).id]
    assert (np.concatenate([_world_corners(model, data, g) for g in base])[:, 0] < low[0]).all()


def test_bad_arguments_give_clear_errors():
    with pytest.raises(ValueError, match=r"'--env.task' must be one of \['close_box', .*'press_red_button'\], got 'op"):
        VgdpFrankaEnv(task="open_door")
    with pytest.raises(ValueError, match="level"):
        VgdpFrankaEnv(task="close_box", level=3)
    with pytest.raises(ValueError, match="split"):
        VgdpFrankaEnv(task="close_box", split="test")
    with pytest.raises(ValueError, match="'task' must be one of"):
        FrankaRGBDEnv(task="open_door")
    with pytest.raises(ValueError, match="level"):
        FrankaRGBDEnv(task="close_box", level=3)
    with pytest.raises(ValueError, match=r"'video_size' must be an integer in \[16, 1024\], got 8"):
        FrankaRGBDEnv(task="close_box", video_size=8)
    with pytest.raises(ValueError, match=r"'--env.camera_fault' must be one of \['none', 'rgb', 'depth'\], got 'ir'"):
        VgdpFrankaEnv(task="close_box", camera_fault="ir")
    with pytest.raises(ValueError, match=r"'camera_fault' must be one of .*, got 'ir'"):
        FrankaRGBDEnv(task="close_box", camera_fault="ir")


def test_a_camera_fault_blanks_one_stream_and_leaves_the_scene_and_the_other_stream():
    def episode(fault: str) -> list[dict]:
        env = gym.make(GYM_ID, **VgdpFrankaEnv(level=2, split="ood", image_size=32, camera_fault=fault).gym_kwargs)
        frames = [env.reset(seed=3)[0]]
        action = np.append(franka_model.HOME_QPOS + 0.05, 0.02).astype(np.float32)
        frames += [env.step(action)[0] for _ in range(2)]
        assert env.render().std() > 0  # the videos still show the scene
        env.close()
        return frames

    intact, no_rgb, no_depth = episode("none"), episode("rgb"), episode("depth")
    for frame, without_rgb, without_depth in zip(intact, no_rgb, no_depth, strict=True):
        assert frame["pixels"]["front"].std() > 0 and (frame["front_depth"] > 0).all()
        assert not without_rgb["pixels"]["front"].any() and not without_depth["front_depth"].any()
        np.testing.assert_array_equal(without_rgb["front_depth"], frame["front_depth"])
        np.testing.assert_array_equal(without_depth["pixels"]["front"], frame["pixels"]["front"])
        for key in ("agent_pos", "front_extrinsics"):
            np.testing.assert_array_equal(without_rgb[key], frame[key])
            np.testing.assert_array_equal(without_depth[key], frame[key])


def test_video_frames_are_rendered_at_video_size_only_when_asked():
    env = FrankaRGBDEnv(task="close_box", image_size=32, video_size=96)
    observation, _ = env.reset(seed=0)
    assert env._video_camera is None  # observations alone never open the video renderer
    frame = env.render()
    assert observation["pixels"]["front"].shape == (32, 32, 3) and frame.shape == (96, 96, 3)
    # The same camera: the large frame, averaged down to the observation's size, is the observation's picture.
    downscaled = frame.reshape(32, 3, 32, 3, 3).mean(axis=(1, 3))
    assert np.abs(downscaled - observation["pixels"]["front"]).mean() < 12
    env.close()
    same = FrankaRGBDEnv(task="close_box", image_size=32)
    observation, _ = same.reset(seed=0)
    assert same.render() is same._rgb
    same.close()


@pytest.mark.parametrize("task", sorted(TASKS))
def test_no_task_succeeds_at_reset_by_holding_still_or_by_a_motion_that_misses_the_objects(task):
    """A success check that always (or too easily) returns True would pass every evaluation: each task's must stay
    False from reset through an episode of holding still, and through the expert's motion moved 25 cm aside."""
    env = FrankaRGBDEnv(task=task, level=0, image_size=16, render_images=False)
    observation, info = env.reset(seed=0)
    assert not info["is_success"] and not env.task.success(env.model, env.data)
    for _ in range(env.max_episode_steps):
        observation, _, terminated, truncated, info = env.step(observation["agent_pos"])
        assert not info["is_success"] and not terminated
    assert truncated
    env.reset(seed=0)
    expert = env.expert()
    aside = np.array([0.0, 0.25 if env.data.site_xpos[env.indices.end_effector_site][1] < 0.1 else -0.25, 0.0])
    expert.waypoints = [dataclasses.replace(w, position=w.position + aside) for w in expert.waypoints]
    for _ in range(env.max_episode_steps):
        _, _, terminated, truncated, info = env.step(expert.act(env.data))
        assert not info["is_success"]
        if terminated or truncated:
            break
