"""Meta-World with depth (``vgdp_metaworld``): the MuJoCo 4 fix, the camera parameters proven on a recorded frame,
background depth, the scripted-policy demonstrations and bad input."""

import importlib.util
import json

import numpy as np
import pytest

from lerobot_vgdp.constants import MAX_DEPTH_M, MIN_DEPTH_M
from lerobot_vgdp.envs.metaworld_tasks import INSTALL_HINT, MetaworldMissingError, canonical_task, difficulty

pytest.importorskip("metaworld", reason="the Meta-World env needs the metaworld extra (in the test extra)")

from lerobot_vgdp.cli.metaworld_demos import (  # noqa: E402
    DEPTH_KEY,
    generate_metaworld_demos,
    run_metaworld_episode,
)
from lerobot_vgdp.geometry.camera import read_camera_params  # noqa: E402
from lerobot_vgdp.geometry.pointcloud import backproject, transform_points  # noqa: E402
from lerobot_vgdp.sim.metaworld_env import MetaworldRGBDEnv, upright  # noqa: E402

SIZE = 64
SEED = 0
# The tolerance on the table top's height: the depth video's 12-bit log quantization (about 1 mm at 1 m, this camera
# sees the table at 0.6-1.5 m) and the table's pixels' discrete rays.
TABLE_TOLERANCE_M = 0.004


@pytest.fixture(scope="module")
def push_dataset(tmp_path_factory):
    """One recorded push episode at 64 x 64 (seed 0): its root."""
    root = tmp_path_factory.mktemp("metaworld") / "push"
    generate_metaworld_demos(["push"], episodes=1, root=root, image_size=SIZE, seed=SEED)
    return root


def _first_frame_depth_m(root) -> np.ndarray:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/test", root=root, video_backend="pyav", depth_output_unit="m")
    return dataset[0][DEPTH_KEY].numpy()[0]


def _scene_at_reset(task: str, seed: int) -> tuple[MetaworldRGBDEnv, np.ndarray]:
    """The env reset to the recorded episode's scene, and the geom id seen at each pixel of its upright image."""
    env = MetaworldRGBDEnv(task, image_size=SIZE)
    env.reset(seed=seed)
    return env, upright(env.camera.render_segmentation(env.data))


def _base_points(depth_m: np.ndarray, pixels: np.ndarray, root) -> np.ndarray:
    info = json.loads((root / "meta" / "info.json").read_text())["features"]
    intrinsics, extrinsics = read_camera_params(info, DEPTH_KEY)
    return transform_points(backproject(depth_m, intrinsics, np.flatnonzero(pixels)), extrinsics)


def test_weld_reset_writes_metaworld_values_into_mujoco_4s_wider_rows():
    from lerobot_vgdp.sim.metaworld_compat import import_metaworld

    metaworld = import_metaworld()
    benchmark = metaworld.MT1("reach-v3", seed=42)  # building the env runs reset_mocap_welds
    env = benchmark.train_classes["reach-v3"]()
    weld = next(i for i in range(env.model.neq) if env.model.eq_type[i] == 1)  # mjEQ_WELD
    assert env.model.eq_data.shape[1] >= 11
    np.testing.assert_array_equal(env.model.eq_data[weld, :11], [0, 0, 0, 0, 0, 0, -1, 0, 0, 0, 5])
    env.close()


def test_recorded_cloud_puts_the_table_top_at_z0_and_points_on_the_puck(push_dataset):
    depth = _first_frame_depth_m(push_dataset)
    env, geoms = _scene_at_reset("push", SEED)
    table_top = env.model.body("tablelink").geomadr[0]  # the top's box, its face at z = 0
    puck = np.isin(geoms, [g for g in range(env.model.ngeom) if env.model.geom_bodyid[g] == env.model.body("obj").id])
    puck_position = env.data.body("obj").xpos.copy()
    env.close()

    table = _base_points(depth, geoms == table_top, push_dataset)
    assert len(table) > 500
    assert abs(np.median(table[:, 2])) < TABLE_TOLERANCE_M
    assert np.mean(np.abs(table[:, 2]) < TABLE_TOLERANCE_M) > 0.95

    on_puck = _base_points(depth, puck, push_dataset)
    assert len(on_puck) >= 5
    puck_half_size = 0.03  # the puck's collision box is 5 x 5 x 1.5 cm (half sizes), its visual mesh smaller
    assert np.all(np.linalg.norm(on_puck - puck_position, axis=1) < 2 * puck_half_size)
    assert np.linalg.norm(on_puck.mean(axis=0) - puck_position) < puck_half_size


def test_background_depth_is_invalid_in_the_env_and_in_the_dataset(push_dataset):
    env = MetaworldRGBDEnv("push", image_size=SIZE)
    observation, _ = env.reset(seed=SEED)
    _, raw_depth = env.camera.render_rgbd(env.data)
    far_plane = env.model.vis.map.zfar * env.model.stat.extent
    env.close()
    nothing_seen = upright(raw_depth) >= 0.99 * far_plane
    assert nothing_seen.mean() > 0.1 and far_plane > 100  # the sky above the table: the far plane, ~113 m away
    assert np.all(observation["corner2_depth"][..., 0][nothing_seen] == 0)

    recorded = _first_frame_depth_m(push_dataset)
    assert np.all(recorded[nothing_seen] < MIN_DEPTH_M)  # no return stays invalid through the depth video
    valid = (recorded >= MIN_DEPTH_M) & (recorded <= MAX_DEPTH_M)
    camera = json.loads((push_dataset / "meta" / "info.json").read_text())["features"][DEPTH_KEY]["info"]
    points = _base_points(recorded, valid, push_dataset)
    # z-depth within MAX_DEPTH_M: at the image corners that is at most ~1.3x as far along the ray, never ~100 m
    assert np.linalg.norm(points - np.asarray(camera["camera_extrinsics"])[:3, 3], axis=1).max() < 1.5 * MAX_DEPTH_M


def test_dataset_keeps_lerobots_metaworld_state_and_action(push_dataset):
    info = json.loads((push_dataset / "meta" / "info.json").read_text())
    assert info["fps"] == 80 and info["robot_type"] == "sawyer"
    assert info["features"]["observation.state"]["shape"] == [4]
    assert info["features"]["action"]["shape"] == [4]
    depth_info = info["features"][DEPTH_KEY]["info"]
    assert depth_info["is_depth_map"] and depth_info["camera_intrinsics"]["width"] == SIZE
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/test", root=push_dataset, video_backend="pyav")
    assert dataset.meta.tasks.index[0] == "Push the puck to a goal"
    actions = np.stack([dataset[i]["action"].numpy() for i in range(0, len(dataset), 10)])
    assert np.all(np.abs(actions) <= 1.0)


def test_expert_succeeds_and_success_ends_the_episode():
    env = MetaworldRGBDEnv("reach", image_size=16)
    frames, success = run_metaworld_episode(env, seed=3)
    assert success and len(frames) < env.max_episode_steps
    assert env._env.curr_path_length == len(frames)  # stopped at the success step
    env.close()


def test_failing_expert_skips_its_task_with_a_message(tmp_path, monkeypatch, capsys):
    import lerobot_vgdp.cli.metaworld_demos as demos

    def fails_on_push(env, seed):
        if env.task == "push-v3":
            return [], False
        return run_metaworld_episode(env, seed)

    monkeypatch.setattr(demos, "run_metaworld_episode", fails_on_push)
    written = generate_metaworld_demos(["push", "reach"], episodes=1, root=tmp_path, image_size=32)
    assert written == [tmp_path / "reach-v3"]
    assert sorted(path.name for path in tmp_path.iterdir()) == ["reach-v3"]
    assert "Skipped push-v3: The push-v3 expert succeeded in only 0 of 3 episodes." in capsys.readouterr().out


def test_unknown_task_lists_the_valid_names():
    from lerobot.envs.configs import EnvConfig

    message = r"'--env.task' must be a Meta-World task, got 'box-open'; valid tasks: .*box-close"
    with pytest.raises(ValueError, match=message):
        EnvConfig.get_choice_class("vgdp_metaworld")(task="box-open")
    assert canonical_task("metaworld-box-close-v3") == canonical_task("box-close") == "box-close-v3"
    assert [difficulty(t) for t in ("button-press", "box-close", "assembly", "stick-pull")] == [
        "easy", "medium", "hard", "very_hard"]


def test_generate_demos_cli_refuses_unknown_tasks_and_franka_flags(tmp_path, capsys):
    from lerobot_vgdp.cli.generate_demos import main

    for extra in (["--task", "box-open"], ["--task", "push", "--level=1"]):
        with pytest.raises(SystemExit):
            main(["--env=metaworld", *extra, "--episodes=1", f"--root={tmp_path / 'x'}"])
    errors = capsys.readouterr().err
    assert "valid tasks: assembly" in errors and "--level apply to --env=franka only" in errors
    assert not (tmp_path / "x").exists()


def test_missing_metaworld_says_which_extra_to_install(monkeypatch):
    from lerobot.envs.configs import EnvConfig

    from lerobot_vgdp.sim.metaworld_compat import import_metaworld

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *args: None if name == "metaworld" else find_spec(name, *args))
    with pytest.raises(MetaworldMissingError) as error:
        EnvConfig.get_choice_class("vgdp_metaworld")(task="push")
    assert str(error.value) == INSTALL_HINT and "\n" not in INSTALL_HINT
    assert "pip install 'lerobot_policy_vgdp[metaworld]'" in INSTALL_HINT
    monkeypatch.setitem(__import__("sys").modules, "metaworld", None)  # an import of it now fails
    with pytest.raises(MetaworldMissingError, match=r"lerobot_policy_vgdp\[metaworld\]"):
        import_metaworld()


def test_bad_image_size_or_episode_length_is_refused_naming_it():
    with pytest.raises(ValueError, match=r"'image_size' must be an integer in \[16, 1024\], got 8"):
        MetaworldRGBDEnv("push", image_size=8)
    with pytest.raises(ValueError, match=r"'episode_length' must be an integer in \[1, 500\], got 501"):
        MetaworldRGBDEnv("push", episode_length=501)
