"""End to end through LeRobot's own commands, as subprocesses, with no flags beyond what a stock policy takes.

Fast: `lerobot-train --policy.type=vgdp` on a tabletop RGB-D dataset, then `from_pretrained` + the saved
processors + `select_action` in Python. Slow: demonstrations from the MuJoCo Franka suite, `lerobot-train`,
then `lerobot-eval --policy.path=.../pretrained_model --env.type=vgdp_franka`.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import av
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_pre_post_processors
from safetensors.torch import load_file, save_file
from tabletop_dataset import DEPTH_KEY, write_tabletop_dataset

from lerobot_vgdp.constants import POINTCLOUD_KEY
from lerobot_vgdp.lerobot_compat import is_lerobot_07, no_experiment_tracker
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy
from lerobot_vgdp.policy.offline import (
    action_errors,
    dataset_windows,
    episode_starts,
    evenly_spaced,
    load_checkpoint,
    open_dataset,
)

BIN = Path(sys.executable).parent
CPU_POLICY = ["--policy.device=cpu", "--policy.push_to_hub=false", "--policy.down_dims=[32,64]",
              "--policy.num_points=256", *no_experiment_tracker()]


def run_cli(command: str, *args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}
    result = subprocess.run([str(BIN / command), *args], capture_output=True, text=True, env=env, timeout=timeout)
    assert result.returncode == 0, f"{command} failed:\n{result.stdout[-3000:]}\n{result.stderr[-6000:]}"
    return result


def train(dataset_root: Path, repo_id: str, output_dir: Path, steps: int, extra: tuple[str, ...] = ()) -> Path:
    run_cli(
        "lerobot-train", "--policy.type=vgdp", *CPU_POLICY, f"--dataset.repo_id={repo_id}",
        f"--dataset.root={dataset_root}", f"--steps={steps}", "--batch_size=4", "--num_workers=0",
        f"--save_freq={steps}", "--log_freq=1", f"--output_dir={output_dir}", *extra,
    )
    return output_dir / "checkpoints" / "last" / "pretrained_model"


def test_lerobot_train_then_from_pretrained_acts(tmp_path):
    write_tabletop_dataset(tmp_path / "data", episodes=2, frames=12, size=48)
    checkpoint = train(tmp_path / "data", "local/vgdp_tabletop", tmp_path / "run", steps=3)

    saved = json.loads((checkpoint / "policy_preprocessor.json").read_text())
    step = next(s for s in saved["steps"] if s["registry_name"] == "vgdp_depth_to_pointcloud")
    assert step["config"]["camera_intrinsics"]["width"] == 48 and step["config"]["num_points"] == 256
    assert json.loads((checkpoint / "config.json").read_text())["type"] == "vgdp"

    policy = VGDPPolicy.from_pretrained(checkpoint)
    preprocessor, postprocessor = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    frame = LeRobotDataset("local/vgdp_tabletop", root=tmp_path / "data")[5]
    observation = {k: v for k, v in frame.items() if k.startswith("observation.")}
    batch = preprocessor(observation)
    assert batch[POINTCLOUD_KEY].shape == (1, 256, 3)
    assert batch[DEPTH_KEY].max() < 3.0  # metres after the step, not millimetres
    policy.reset()
    action = postprocessor(policy.select_action(batch))
    assert action.shape == (1, 8) and torch.isfinite(action).all()

    # Live faults through the saved pipeline: a depth frame with no valid pixel, then a dropped RGB camera.
    blank_depth = dict(observation, **{DEPTH_KEY: torch.zeros_like(observation[DEPTH_KEY])})
    policy.reset()
    assert torch.isfinite(policy.select_action(preprocessor(blank_depth))).all()
    no_rgb = {k: v for k, v in observation.items() if k != policy.config.rgb_key}
    black_rgb = dict(observation, **{policy.config.rgb_key: torch.zeros_like(observation[policy.config.rgb_key])})
    without_rgb = []
    for frame in (no_rgb, black_rgb, observation):
        policy.reset()
        torch.manual_seed(0)
        without_rgb.append(policy.select_action(preprocessor(frame)))
    assert torch.isfinite(without_rgb[0]).all()
    # A black frame (a dropped colour stream) takes the same absent-RGB path as a missing one, unlike the image.
    torch.testing.assert_close(without_rgb[1], without_rgb[0])
    assert not torch.allclose(without_rgb[2], without_rgb[0])

    # The offline check of `make demo`: executed chunks on dataset windows against the demonstrated ones.
    loaded = load_checkpoint(checkpoint)
    frames = open_dataset(loaded, tmp_path / "data", "local/vgdp_tabletop")
    assert episode_starts(frames) == [0, 12]
    windows = dataset_windows(loaded, frames, evenly_spaced(frames, 6))
    assert windows.window[POINTCLOUD_KEY].shape == (6, 2, 256, 3) and windows.actions.shape == (6, 8, 8)
    stats = LeRobotDataset("local/vgdp_tabletop", root=tmp_path / "data").meta.stats["action"]
    low, high = (torch.as_tensor(stats[k], dtype=torch.float32) for k in ("min", "max"))
    torch.testing.assert_close(windows.normalized_actions, 2 * (windows.actions - low) / (high - low) - 1,
                               atol=1e-5, rtol=1e-5)  # the checkpoint's MIN_MAX normalization of actions
    errors = action_errors(windows)
    demonstrated = LeRobotDataset("local/vgdp_tabletop", root=tmp_path / "data").hf_dataset["action"]
    mean = torch.stack(list(demonstrated)).mean(dim=0)
    expected = ((mean - windows.actions).pow(2).mean(-1) * windows.valid).sum() / windows.valid.sum()
    assert errors["mean action"] == pytest.approx(expected.item(), rel=1e-4)
    assert errors["trained"] != errors["untrained"] and all(v >= 0 for v in errors.values())


def test_resumed_training_replays_the_uninterrupted_run(tmp_path):
    write_tabletop_dataset(tmp_path / "data", episodes=2, frames=12, size=32)
    uninterrupted = train(tmp_path / "data", "local/vgdp_tabletop", tmp_path / "whole", steps=4,
                          extra=["--save_freq=2"])
    resumed = train(tmp_path / "data", "local/vgdp_tabletop", tmp_path / "resumed", steps=2)
    run_cli("lerobot-train", f"--config_path={resumed / 'train_config.json'}", "--resume=true", "--steps=4",
            "--save_freq=4")
    assert (resumed.parent.parent / "000004").is_dir()
    weights = [load_file(path / "model.safetensors") for path in (uninterrupted, resumed)]
    assert weights[0].keys() == weights[1].keys()
    for key in weights[0]:
        torch.testing.assert_close(weights[1][key], weights[0][key], rtol=0, atol=0, msg=key)
    # Not trivially equal: the two halves of the uninterrupted run moved the weights.
    halfway = load_file(tmp_path / "whole" / "checkpoints" / "000002" / "pretrained_model" / "model.safetensors")
    assert any(not torch.equal(halfway[key], weights[0][key]) for key in halfway if key.startswith("model."))


def as_saved_before_the_depth_and_shape_steps(checkpoint: Path) -> None:
    """Rewrites a checkpoint into the layout of an older release: no depth → metres step (the cloud step
    converted mm itself), no shape-check step, a config.json without the newer fields and weights without the
    training-randomness buffers."""
    weights = load_file(checkpoint / "model.safetensors")
    save_file({k: v for k, v in weights.items() if not k.startswith("training_randomness.")},
              checkpoint / "model.safetensors")
    config = json.loads((checkpoint / "config.json").read_text())
    for newer in ("prediction_type", "allow_depth_resize"):
        del config[newer]
    (checkpoint / "config.json").write_text(json.dumps(config))
    pipeline = json.loads((checkpoint / "policy_preprocessor.json").read_text())
    pipeline["steps"] = [s for s in pipeline["steps"]
                         if s.get("registry_name") not in ("vgdp_unpack_depth", "vgdp_depth_to_metres",
                                                           "vgdp_check_input_shapes")]
    cloud = next(s for s in pipeline["steps"] if s.get("registry_name") == "vgdp_depth_to_pointcloud")
    cloud["config"]["depth_unit"] = "mm"
    del cloud["config"]["allow_resize"]
    (checkpoint / "policy_preprocessor.json").write_text(json.dumps(pipeline))


def test_checkpoint_of_the_older_layout_still_loads_and_acts(tmp_path):
    write_tabletop_dataset(tmp_path / "data", episodes=1, frames=8, size=32)
    checkpoint = train(tmp_path / "data", "local/vgdp_tabletop", tmp_path / "run", steps=1)
    frame = LeRobotDataset("local/vgdp_tabletop", root=tmp_path / "data")[3]
    observation = {k: v for k, v in frame.items() if k.startswith("observation.")}

    def act() -> torch.Tensor:
        policy = VGDPPolicy.from_pretrained(checkpoint)
        preprocessor, postprocessor = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
        torch.manual_seed(0)
        return postprocessor(policy.select_action(preprocessor(dict(observation))))

    current = act()
    as_saved_before_the_depth_and_shape_steps(checkpoint)
    torch.testing.assert_close(act(), current)  # the same cloud, the same action


def test_rgbd_baseline_needs_no_point_in_the_crop_box(tmp_path):
    write_tabletop_dataset(tmp_path / "data", episodes=1, frames=8, size=32)
    checkpoint = train(tmp_path / "data", "local/vgdp_tabletop", tmp_path / "run", steps=2,
                       extra=["--policy.encoder=rgbd", "--policy.workspace_bounds=[[5,5,5],[6,6,6]]"])
    steps = [s.get("registry_name") for s in json.loads((checkpoint / "policy_preprocessor.json").read_text())["steps"]]
    assert "vgdp_depth_to_metres" in steps and "vgdp_depth_to_pointcloud" not in steps


@pytest.mark.slow
def test_sim_demos_train_and_lerobot_eval(tmp_path):
    run_cli("vgdp-generate-demos", "--task=close_box", "--level=0", "--episodes=2", f"--root={tmp_path / 'demos'}",
            "--image-size=64")
    checkpoint = train(tmp_path / "demos", "local/vgdp_close_box_l0_iid", tmp_path / "run", steps=4)
    run_cli(
        "lerobot-eval", f"--policy.path={checkpoint}", "--env.type=vgdp_franka", "--env.task=close_box",
        "--env.image_size=64", "--env.episode_length=12", "--eval.n_episodes=2", "--eval.batch_size=1",
        "--env.video_size=128", "--policy.device=cpu", f"--output_dir={tmp_path / 'eval'}",
    )
    overall = json.loads((tmp_path / "eval" / "eval_info.json").read_text())["overall"]
    # A 4-step policy in 12-step episodes: the scripted expert needs at least 33 steps to shut the lid (20 seeds,
    # L0 and L2), so any success here is a success check that passes too easily.
    assert overall["n_episodes"] == 2 and overall["pc_success"] == 0.0
    assert overall["video_paths"] and all(Path(p).is_file() for p in overall["video_paths"])
    with av.open(overall["video_paths"][0]) as video:  # watchable, not the policy's 64² input
        # LeRobot 0.7 records the observation itself (64²) and ignores the env's render(): --env.video_size is 0.6's
        assert (video.streams.video[0].width, video.streams.video[0].height) == ((64, 64) if is_lerobot_07() else
                                                                                 (128, 128))

    # The same checkpoint on a camera of another resolution: a clear error, not a silent run.
    result = subprocess.run(
        [str(BIN / "lerobot-eval"), f"--policy.path={checkpoint}", "--env.type=vgdp_franka", "--env.task=close_box",
         "--env.image_size=96", "--env.episode_length=4", "--eval.n_episodes=1", "--eval.batch_size=1",
         "--policy.device=cpu", f"--output_dir={tmp_path / 'eval96'}"],
        capture_output=True, text=True, env={**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}, timeout=600,
    )
    assert result.returncode != 0
    assert "trained on shape (3, 64, 64) per frame" in result.stderr and "(3, 96, 96)" in result.stderr


def test_dataset_without_camera_params_fails_with_the_fix(tmp_path):
    write_tabletop_dataset(tmp_path / "data", episodes=1, frames=4, size=16, with_camera_params=False)
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result = subprocess.run(
        [str(BIN / "lerobot-train"), "--policy.type=vgdp", *CPU_POLICY, "--dataset.repo_id=local/vgdp_tabletop",
         f"--dataset.root={tmp_path / 'data'}", "--steps=1", "--num_workers=0", f"--output_dir={tmp_path / 'run'}"],
        capture_output=True, text=True, env=env, timeout=300,
    )
    assert result.returncode != 0
    assert "camera_intrinsics" in result.stderr and "vgdp-set-camera" in result.stderr
