"""``lerobot-eval --env.type=vgdp_metaworld`` of a VGDP checkpoint trained for a few steps on scripted-policy
demonstrations recorded by ``vgdp-generate-demos --env=metaworld``."""

import json

import pytest
from test_end_to_end import run_cli, train

pytest.importorskip("metaworld", reason="the Meta-World env needs the metaworld extra (in the test extra)")


@pytest.mark.slow
def test_metaworld_demos_train_and_lerobot_eval(tmp_path):
    run_cli("vgdp-generate-demos", "--env=metaworld", "--task=reach", "--episodes=2", f"--root={tmp_path / 'demos'}",
            "--image-size=64")
    checkpoint = train(tmp_path / "demos", "local/vgdp_metaworld_reach-v3", tmp_path / "run", steps=4)
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["camera_intrinsics"]["width"] == 64  # the policy reads the recorded camera parameters
    run_cli(
        "lerobot-eval", f"--policy.path={checkpoint}", "--env.type=vgdp_metaworld", "--env.task=reach",
        "--env.image_size=64", "--env.episode_length=10", "--eval.n_episodes=1", "--eval.batch_size=1",
        "--policy.device=cpu", f"--output_dir={tmp_path / 'eval'}",
    )
    overall = json.loads((tmp_path / "eval" / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 1 and overall["pc_success"] in (0.0, 100.0)
