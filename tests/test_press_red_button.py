"""press_red_button: three buttons that differ only in colour, so the geometry alone cannot tell the target."""

import dataclasses

import numpy as np
import pytest

from lerobot_vgdp.sim.franka_env import FrankaRGBDEnv
from lerobot_vgdp.sim.randomization import HUE_POOLS, hue_distance
from lerobot_vgdp.sim.tasks import BUTTONS, TARGET_HUE, TASKS, button_pressed

TASK = TASKS["press_red_button"]
TARGET, DISTRACTORS = BUTTONS[0], BUTTONS[1:]


def test_the_buttons_differ_in_nothing_but_colour():
    shapes = {dataclasses.replace(button, name="", rgba=(0, 0, 0, 0)) for button in BUTTONS}
    assert len(shapes) == 1 and len({button.rgba for button in BUTTONS}) == len(BUTTONS)
    assert len({TASK.placements[button.name] for button in BUTTONS}) == 1


@pytest.mark.parametrize(("level", "split"), [(0, "iid"), (2, "ood")])
def test_swapping_the_colours_changes_the_image_and_not_one_depth_value(level, split):
    env = FrankaRGBDEnv(task="press_red_button", level=level, split=split, image_size=48)
    observation, _ = env.reset(seed=4)
    rgb, depth = env.camera.render_rgbd(env.data)
    np.testing.assert_array_equal(depth, observation["front_depth"][..., 0])
    geoms = [[g for g in range(env.model.ngeom) if env.model.geom(g).name.startswith(b.name)] for b in BUTTONS[:2]]
    target_rgba, other_rgba = (env.model.geom_rgba[g[0]].copy() for g in geoms)
    env.model.geom_rgba[geoms[0]], env.model.geom_rgba[geoms[1]] = other_rgba, target_rgba
    swapped_rgb, swapped_depth = env.camera.render_rgbd(env.data)
    np.testing.assert_array_equal(swapped_depth, depth)
    assert np.abs(swapped_rgb.astype(int) - rgb).sum() > 0


@pytest.mark.parametrize("split", ["iid", "ood"])
def test_the_target_is_not_where_a_geometry_only_policy_could_guess_it(split):
    """The start poses are exchangeable: the target is first, second or third by x and by y equally often."""
    env = FrankaRGBDEnv(task="press_red_button", level=1, split=split, image_size=16, render_images=False)
    ranks = {"x": np.zeros(3), "y": np.zeros(3)}
    for seed in range(450):
        env.reset(seed=seed)
        positions = np.array([env.data.body(button.name).xpos for button in BUTTONS])
        for axis, column in (("x", 0), ("y", 1)):
            ranks[axis][int(np.argsort(np.argsort(positions[:, column]))[0])] += 1
    for axis, counts in ranks.items():
        statistic = ((counts - counts.mean()) ** 2 / counts.mean()).sum()
        assert np.exp(-statistic / 2) > 0.001, (axis, counts)  # chi-square test, 2 degrees of freedom


@pytest.mark.parametrize("level", [1, 2])
@pytest.mark.parametrize("split", ["iid", "ood"])
def test_the_target_stays_red_and_every_distractor_keeps_away_from_red(level, split):
    env = FrankaRGBDEnv(task="press_red_button", level=level, split=split, image_size=16, render_images=False)
    for seed in range(20):
        env.reset(seed=seed)
        hues = env.variation.object_hues
        assert hues[TARGET.name] == TARGET_HUE
        others = [hues[b.name] for b in DISTRACTORS]
        assert len(set(others)) == len(others) and set(others) <= set(HUE_POOLS[split])
        assert min(hue_distance(h, TARGET_HUE) for h in others) >= TASK.hue_margin


def pressing(env: FrankaRGBDEnv, button_index: int, seed: int) -> tuple[bool, bool, int]:
    """The expert's motion aimed at one button: (terminated, is_success, steps)."""
    env.reset(seed=seed)
    buttons = list(BUTTONS)
    buttons[0], buttons[button_index] = buttons[button_index], buttons[0]
    positions = {b.name: env.data.body(b.cap).xpos.copy() for b in BUTTONS}
    expert = env.expert()
    shift = positions[buttons[0].name] - positions[TARGET.name]
    expert.waypoints = [dataclasses.replace(w, position=w.position + shift) for w in expert.waypoints]
    for step in range(1, env.max_episode_steps + 1):
        _, _, terminated, truncated, info = env.step(expert.act(env.data))
        if terminated or truncated:
            return terminated, info["is_success"], step
    return False, False, env.max_episode_steps


@pytest.mark.parametrize(("level", "split"), [(0, "iid"), (0, "ood"), (2, "iid"), (2, "ood")])
def test_the_expert_presses_the_red_button(level, split):
    env = FrankaRGBDEnv(task="press_red_button", level=level, split=split, image_size=16, render_images=False)
    for seed in range(2):
        terminated, success, steps = pressing(env, 0, seed)
        assert terminated and success and steps < env.max_episode_steps
        assert button_pressed(env.data, TARGET) and not any(button_pressed(env.data, b) for b in DISTRACTORS)


def test_pressing_a_distractor_ends_the_episode_as_a_failure():
    env = FrankaRGBDEnv(task="press_red_button", level=0, image_size=16, render_images=False)
    terminated, success, steps = pressing(env, 1, seed=0)
    assert terminated and not success and steps < env.max_episode_steps
    assert button_pressed(env.data, DISTRACTORS[0]) and not button_pressed(env.data, TARGET)
