"""``lerobot-eval --env.type=vgdp_franka`` runs a real (tiny, untrained, RGB-only) LeRobot ACT policy.

The run uses LeRobot's async vector env (2 forkserver workers), the harder path: each worker must rebuild the
env from the pickled config alone, headless, without the test's ``MUJOCO_GL``.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from lerobot.configs import FeatureType, NormalizationMode, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.factory import make_pre_post_processors

IMAGE_SIZE = 64


def tiny_act_checkpoint(directory: Path) -> Path:
    config = ACTConfig(
        input_features={
            "observation.images.front": PolicyFeature(type=FeatureType.VISUAL, shape=(3, IMAGE_SIZE, IMAGE_SIZE)),
            "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(8,)),
        },
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(8,))},
        normalization_mapping=dict.fromkeys(("VISUAL", "STATE", "ACTION"), NormalizationMode.IDENTITY),
        pretrained_backbone_weights=None, use_vae=False, chunk_size=4, n_action_steps=4, dim_model=32,
        n_heads=2, dim_feedforward=64, n_encoder_layers=1, n_decoder_layers=1, device="cpu", push_to_hub=False,
    )
    policy = ACTPolicy(config)
    preprocessor, postprocessor = make_pre_post_processors(config)
    for part in (policy, preprocessor, postprocessor):
        part.save_pretrained(directory)
    return directory


@pytest.mark.slow
def test_lerobot_eval_runs_a_policy_on_the_env(tmp_path):
    checkpoint = tiny_act_checkpoint(tmp_path / "policy")
    output = tmp_path / "eval"
    command = [
        sys.executable, "-m", "lerobot.scripts.lerobot_eval", f"--policy.path={checkpoint}", "--policy.device=cpu",
        "--env.type=vgdp_franka", "--env.task=close_box", "--env.level=2", "--env.split=ood",
        f"--env.image_size={IMAGE_SIZE}", "--env.episode_length=8", "--eval.n_episodes=2", "--eval.batch_size=2",
        "--eval.use_async_envs=true",
        f"--output_dir={output}",
    ]
    environment = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")}
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, env=environment)
    assert result.returncode == 0, result.stderr[-4000:]
    info = json.loads((output / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2
    # An untrained ACT in 8-step episodes (the scripted expert needs at least 33 steps to shut the lid): 0 %.
    assert info["overall"]["pc_success"] == 0.0
    assert list(output.rglob("*.mp4"))
