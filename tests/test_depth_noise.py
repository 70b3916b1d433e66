"""The depth-sensor error model: its statistics on synthetic depth, its pools and seeds, and a real MuJoCo render
with noise through the policy's point-cloud step (no NaN reaches the policy, the crop still finds points)."""

import dataclasses

import numpy as np
import pytest
import torch

from lerobot_vgdp.constants import DEPTH_NOISE_NAMES
from lerobot_vgdp.envs.configs import EnvDepthToImageStep, VgdpFrankaEnv
from lerobot_vgdp.sim.depth_noise import (
    DEPTH_NOISE_PRESETS,
    DEPTH_NOISE_STRENGTH_POOLS,
    DepthNoise,
    apply_depth_noise,
    depth_noise_info,
    sample_depth_noise,
)

# Only one cause of error at a time, so each statistic isolates one part of the model.
NO_DROPOUT = {"edge_dropout": 0.0, "dark_dropout": 0.0, "random_dropout": 0.0}
NO_QUANTIZATION = {"disparity_step_at_1m_m": 0.0, "depth_unit_m": 0.0}
BOX = (slice(40, 80), slice(40, 80))  # a box standing 0.3 m in front of the slanted plane
DARK = (slice(90, 110), slice(10, 30))


def synthetic_scene() -> tuple[np.ndarray, np.ndarray]:
    """(120, 120) depth of a slanted plane (0.74-1.0 m) with a nearer box and a hole, and RGB with a dark patch."""
    rows, cols = np.mgrid[0:120, 0:120]
    depth = 1.0 / (1.0 + 0.002 * cols + 0.001 * rows)  # inverse depth affine in the pixels: a plane
    depth[BOX] -= 0.3
    depth[5:8, 100:103] = 0.0  # no return
    rgb = np.full((120, 120, 3), 200, np.uint8)
    rgb[DARK] = 10
    return depth.astype(np.float32), rgb


def missing_rate(noise: DepthNoise, samples: int = 300) -> np.ndarray:
    depth, rgb = synthetic_scene()
    rng = np.random.default_rng(0)
    return np.mean([apply_depth_noise(depth, noise, rng, rgb=rgb) == 0 for _ in range(samples)], axis=0)


def test_missing_pixels_at_depth_edges_on_dark_surfaces_and_as_speckle():
    noise = DepthNoise(edge_dropout=0.5, dark_dropout=0.6, random_dropout=0.02, edge_width_px=1)
    rate = missing_rate(noise)
    # Flat and slanted bright surfaces away from any edge: speckle only (the plane's slope is no edge).
    assert rate[10:30, 10:30].mean() == pytest.approx(0.02, abs=0.005)
    assert rate[10:30, 90:110].mean() == pytest.approx(0.02, abs=0.005)
    # The box's left border is at column 40: the pixels either side (39, 40), grown by one pixel (38-41).
    band = 1 - 0.98 * 0.5
    assert rate[50:70, 38:42].mean() == pytest.approx(band, abs=0.03)
    assert rate[50:70, 36].mean() == pytest.approx(0.02, abs=0.015)
    assert rate[50:70, 43].mean() == pytest.approx(0.02, abs=0.015)
    assert rate[92:108, 12:28].mean() == pytest.approx(1 - 0.98 * 0.4, abs=0.03)  # dark patch
    assert (rate[5:8, 100:103] == 1).all()  # no return stays missing
    none = missing_rate(dataclasses.replace(noise, **NO_DROPOUT), samples=20)
    assert none[8:, :].max() == 0  # every missing pixel above came from the dropout model


def test_noise_std_grows_with_the_square_of_the_distance():
    noise = DepthNoise(sigma_at_1m_m=0.004, **NO_DROPOUT, **NO_QUANTIZATION)
    rng = np.random.default_rng(1)
    measured = {}
    for distance in (0.5, 1.5):
        frames = [apply_depth_noise(np.full((64, 64), distance, np.float32), noise, rng) for _ in range(20)]
        error = np.stack(frames).astype(np.float64) - distance
        measured[distance] = error.std()
        assert abs(error.mean()) < 0.02 * measured[distance] + 1e-5  # unbiased
        assert measured[distance] == pytest.approx(0.004 * distance**2, rel=0.02)
    assert measured[1.5] / measured[0.5] == pytest.approx(9.0, rel=0.04)


def test_realsense_preset_std_at_half_and_one_and_a_half_metres_includes_its_quantization():
    noise = dataclasses.replace(DEPTH_NOISE_PRESETS["realsense"], **NO_DROPOUT)
    rng = np.random.default_rng(2)
    for distance, expected in ((0.5, 0.001), (1.5, 0.009)):  # 4 mm x z²
        frames = [apply_depth_noise(np.full((64, 64), distance, np.float32), noise, rng) for _ in range(20)]
        std = (np.stack(frames).astype(np.float64) - distance).std()
        assert std == pytest.approx(expected, rel=0.1), distance


def test_quantization_to_the_depth_unit_and_to_disparity_steps():
    depth = np.random.default_rng(3).uniform(0.5, 2.0, size=(64, 64)).astype(np.float32)
    millimetres = apply_depth_noise(depth, DepthNoise(sigma_at_1m_m=0.0, disparity_step_at_1m_m=0.0, **NO_DROPOUT),
                                    np.random.default_rng(0))
    assert np.abs(millimetres * 1000 - np.rint(millimetres * 1000)).max() < 1e-3
    assert np.abs(millimetres - depth).max() <= 0.0005 + 1e-6
    step = 0.004
    disparity = apply_depth_noise(depth, DepthNoise(sigma_at_1m_m=0.0, disparity_step_at_1m_m=step, depth_unit_m=0.0,
                                                    **NO_DROPOUT), np.random.default_rng(0))
    codes = 1.0 / (disparity.astype(np.float64) * step)
    assert np.abs(codes - np.rint(codes)).max() < 1e-3  # inverse depth on the disparity grid
    assert (np.abs(disparity - depth) <= 0.5 * step * depth.astype(np.float64) ** 2 * 1.01 + 1e-6).all()
    far = np.unique(disparity[(depth > 1.9)])
    assert np.diff(far).min() == pytest.approx(step * 1.95**2, rel=0.1)  # the depth step grows as z²


def test_noise_is_reproducible_by_seed_and_changes_the_depth():
    depth, rgb = synthetic_scene()
    noise = DEPTH_NOISE_PRESETS["realsense"]
    first = apply_depth_noise(depth, noise, np.random.default_rng(7), rgb=rgb)
    again = apply_depth_noise(depth, noise, np.random.default_rng(7), rgb=rgb)
    other = apply_depth_noise(depth, noise, np.random.default_rng(8), rgb=rgb)
    np.testing.assert_array_equal(first, again)
    assert (first != other).mean() > 0.5
    assert (first != depth).mean() > 0.5 and (first == 0).mean() > (depth == 0).mean()
    assert first.dtype == np.float32 and np.isfinite(first).all()


def test_strength_pools_are_disjoint_and_episodes_draw_from_their_split():
    assert not set(DEPTH_NOISE_STRENGTH_POOLS["iid"]) & set(DEPTH_NOISE_STRENGTH_POOLS["ood"])
    assert set(DEPTH_NOISE_PRESETS) == set(DEPTH_NOISE_NAMES) - {"none"}
    rng = np.random.default_rng(0)
    for split in ("iid", "ood"):
        draws = [sample_depth_noise("realsense", split, rng) for _ in range(50)]
        assert {strength for _, strength in draws} == set(DEPTH_NOISE_STRENGTH_POOLS[split])
        for noise, strength in draws:
            assert noise.sigma_at_1m_m == pytest.approx(DEPTH_NOISE_PRESETS["realsense"].sigma_at_1m_m * strength)
            assert noise.disparity_step_at_1m_m == DEPTH_NOISE_PRESETS["realsense"].disparity_step_at_1m_m
    assert sample_depth_noise("none", "iid", rng) == (None, 0.0)
    assert depth_noise_info("none", "iid") == {"name": "none"}
    assert depth_noise_info("heavy", "ood")["strength_pool"] == list(DEPTH_NOISE_STRENGTH_POOLS["ood"])


def test_bad_parameters_name_the_key_and_the_value():
    with pytest.raises(ValueError, match=r"'edge_dropout' must be in \[0, 1\], got 1.5"):
        DepthNoise(edge_dropout=1.5)
    with pytest.raises(ValueError, match="'sigma_at_1m_m' must be a finite number >= 0, got -0.1"):
        DepthNoise(sigma_at_1m_m=-0.1)
    with pytest.raises(ValueError, match="'edge_width_px' must be an integer, got 1.5"):
        DepthNoise(edge_width_px=1.5)
    names = r"\['none', 'realsense', 'heavy'\]"
    with pytest.raises(ValueError, match=rf"'depth_noise' must be one of {names}, got 'kinect'"):
        sample_depth_noise("kinect", "iid", np.random.default_rng(0))
    with pytest.raises(ValueError, match="'--env.depth_noise' must be one of"):
        VgdpFrankaEnv(task="close_box", depth_noise="kinect")
    with pytest.raises(ValueError, match=r"RGB image of shape \(4, 4, 3\), got \(4, 5, 3\)"):
        apply_depth_noise(np.ones((4, 4), np.float32), DepthNoise(), np.random.default_rng(0),
                          rgb=np.zeros((4, 5, 3), np.uint8))
    assert VgdpFrankaEnv(task="close_box", depth_noise="heavy").gym_kwargs["depth_noise"] == "heavy"


def _cloud(observation: dict, env) -> dict:
    """The env processor's integer-mm depth through the policy's ``vgdp_depth_to_pointcloud`` step."""
    from lerobot.processor import DataProcessorPipeline

    from lerobot_vgdp.geometry.processor_step import DepthToPointCloudStep
    from lerobot_vgdp.sim.scene import WORKSPACE_BOUNDS

    depth = EnvDepthToImageStep().observation({"observation.front_depth": observation["front_depth"][None]})
    step = DepthToPointCloudStep(
        camera_intrinsics=env.camera.intrinsics.to_dict(), workspace_bounds=[list(c) for c in WORKSPACE_BOUNDS],
        camera_extrinsics=observation["front_extrinsics"].astype(np.float64).reshape(4, 4).tolist(),
        num_points=1024, use_cache=False,  # more than survive the crop: the cloud holds every one of them
    )
    return DataProcessorPipeline(steps=[step], name="policy_preprocessor")(depth)


def test_real_render_with_noise_reaches_the_cloud_step_without_nan_and_the_crop_finds_points():
    from lerobot_vgdp.sim.franka_env import FrankaRGBDEnv

    clean_env = FrankaRGBDEnv(task="stack_cube", level=2, split="iid", image_size=128)
    noisy_env = FrankaRGBDEnv(task="stack_cube", level=2, split="iid", image_size=128, depth_noise="realsense")
    clean, _ = clean_env.reset(seed=4)
    noisy, _ = noisy_env.reset(seed=4)
    again = noisy_env.reset(seed=4)[0]["front_depth"]
    np.testing.assert_array_equal(clean["pixels"]["front"], noisy["pixels"]["front"])  # the same scene
    np.testing.assert_array_equal(noisy["front_depth"], again)  # and the same noise, by seed
    assert noisy_env.depth_noise_strength in DEPTH_NOISE_STRENGTH_POOLS["iid"]
    depth = noisy["front_depth"][..., 0]
    assert np.isfinite(depth).all() and 0.03 < (depth == 0).mean() < 0.4 and not (clean["front_depth"] == 0).any()
    hit = depth > 0
    assert (depth[hit] != clean["front_depth"][..., 0][hit]).mean() > 0.3
    clouds = {name: _cloud(obs, noisy_env) for name, obs in (("clean", clean), ("noisy", noisy))}
    noisy_cloud = clouds["noisy"]["observation.pointcloud"][0].numpy()
    assert clouds["noisy"]["observation.pointcloud_is_valid"].all() and np.isfinite(noisy_cloud).all()
    # The clean crop holds only the cubes; the noisy one still finds them, a few mm off (it also gains table points
    # that the noise lifts over the crop's 1 cm floor, as real depth does).
    object_points = clouds["clean"]["observation.pointcloud"][0].numpy()
    nearest = np.linalg.norm(object_points[:, None] - noisy_cloud[None], axis=-1).min(axis=1)
    assert np.median(nearest) < 0.015  # about a pixel's footprint at 128 px
    metres = clouds["noisy"]["observation.images.front_depth"]
    assert torch.isfinite(metres).all() and (metres == 0).any()  # missing pixels reach the policy as 0, not NaN


def test_ood_env_draws_its_noise_strength_from_the_held_out_pool():
    from lerobot_vgdp.sim.franka_env import FrankaRGBDEnv

    env = FrankaRGBDEnv(task="close_box", level=0, split="ood", image_size=16, depth_noise="heavy",
                        render_images=False)
    strengths = set()
    for seed in range(8):
        env.reset(seed=seed)
        strengths.add(env.depth_noise_strength)
    assert strengths <= set(DEPTH_NOISE_STRENGTH_POOLS["ood"]) and len(strengths) > 1
