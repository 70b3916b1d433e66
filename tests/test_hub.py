"""`push_to_hub` of a VGDP checkpoint with the Hub client replaced at its lowest layer (no network here).

`huggingface_hub.HfApi` is swapped for a fake whose `upload_folder` copies into a local "hub" folder; that folder
is then loaded back with `from_pretrained` and the processors, exactly as a user would after a download.
"""

import dataclasses
import importlib
import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
from huggingface_hub import ModelCard
from lerobot.configs.default import DatasetConfig
from lerobot.configs.train import TrainPipelineConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_policy, make_pre_post_processors
from tabletop_dataset import write_tabletop_dataset

from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy

REPO_ID = "someone/vgdp_tabletop"


class FakeHubApi:
    """What `push_model_to_hub` / `push_to_hub` call on `HfApi`, writing to a local folder per repo."""

    def __init__(self, hub_root: Path):
        self.hub_root = hub_root

    def create_repo(self, repo_id, private=None, exist_ok=False, **kwargs):
        (self.hub_root / repo_id).mkdir(parents=True, exist_ok=True)
        return SimpleNamespace(repo_id=repo_id)

    def upload_folder(self, repo_id, folder_path, allow_patterns=None, **kwargs):
        destination = self.hub_root / repo_id
        for path in Path(folder_path).rglob("*"):
            if path.is_file() and (allow_patterns is None or any(path.match(p) for p in allow_patterns)):
                target = destination / path.relative_to(folder_path)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path, target)
        return SimpleNamespace(repo_url=SimpleNamespace(url=f"https://huggingface.co/{repo_id}"), oid="local")


@pytest.fixture
def fake_hub(tmp_path, monkeypatch):
    api = FakeHubApi(tmp_path / "hub")
    # Where LeRobot 0.6.1 (the first two) and 0.7 (the last two) reach the Hub client.
    for owner in ("lerobot.policies.pretrained", "lerobot.utils.hub", "lerobot.common.train_utils"):
        module = importlib.import_module(owner)
        if hasattr(module, "HfApi"):
            monkeypatch.setattr(module, "HfApi", lambda *a, **k: api)
    monkeypatch.setattr(ModelCard, "validate", lambda self, *a, **k: None)  # it POSTs to the Hub
    return api


def test_push_to_hub_writes_everything_and_loads_back(tmp_path, fake_hub):
    dataset = write_tabletop_dataset(tmp_path / "data", episodes=1, frames=6, size=32)
    from policy_helpers import small_config

    config = small_config(repo_id=REPO_ID, camera_intrinsics=None, camera_extrinsics=None)
    config.input_features = {}
    policy = make_policy(config, ds_meta=dataset.meta)
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    train_config = TrainPipelineConfig(dataset=DatasetConfig(repo_id="local/vgdp_tabletop"), policy=config)

    policy.push_model_to_hub(train_config)
    preprocessor.push_to_hub(REPO_ID)
    postprocessor.push_to_hub(REPO_ID)

    pushed = fake_hub.hub_root / REPO_ID
    names = {p.name for p in pushed.iterdir()}
    assert {"config.json", "model.safetensors", "train_config.json", "README.md",
            "policy_preprocessor.json", "policy_postprocessor.json"} <= names
    card = (pushed / "README.md").read_text()
    assert "Visual-Geometry Diffusion Policy" in card and "fusion=cross_attention" in card

    loaded = VGDPPolicy.from_pretrained(pushed)
    pre, post = make_pre_post_processors(loaded.config, pretrained_path=str(pushed))
    frame = LeRobotDataset("local/vgdp_tabletop", root=tmp_path / "data")[3]
    observation = {k: v for k, v in frame.items() if k.startswith("observation.")}
    noise = torch.randn(1, config.horizon, 8)
    policy.eval()
    expected = policy.predict_action_chunk(preprocessor(dict(observation)), noise=noise)
    actual = loaded.predict_action_chunk(pre(dict(observation)), noise=noise)
    torch.testing.assert_close(actual, expected)
    assert post(actual[:, 0]).shape == (1, 8)


def hub_cache_with(folder: Path, repo_id: str, cache: Path) -> Path:
    """``folder`` laid out as the Hugging Face cache holds a downloaded snapshot of ``repo_id`` (what
    ``hf_hub_download`` finds offline): ``models--<owner>--<name>/snapshots/<commit>/`` and ``refs/main``."""
    commit = "0" * 39 + "1"
    repo = cache / f"models--{repo_id.replace('/', '--')}"
    shutil.copytree(folder, repo / "snapshots" / commit)
    (repo / "refs").mkdir(parents=True)
    (repo / "refs" / "main").write_text(commit)
    return cache


@pytest.fixture
def pushed_checkpoint(tmp_path, fake_hub):
    """A checkpoint pushed through the fake Hub, its dataset, and the local folder the push wrote."""
    dataset = write_tabletop_dataset(tmp_path / "data", episodes=1, frames=6, size=32)
    from policy_helpers import small_config

    config = small_config(repo_id=REPO_ID, camera_intrinsics=None, camera_extrinsics=None, num_inference_steps=2)
    config.input_features = {}
    policy = make_policy(config, ds_meta=dataset.meta)
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    policy.push_model_to_hub(TrainPipelineConfig(dataset=DatasetConfig(repo_id="local/vgdp_tabletop"), policy=config))
    preprocessor.push_to_hub(REPO_ID)
    postprocessor.push_to_hub(REPO_ID)
    return fake_hub.hub_root / REPO_ID


def test_a_checkpoint_loads_by_hub_repo_id_offline_exactly_as_from_its_folder(tmp_path, pushed_checkpoint,
                                                                               monkeypatch):
    import huggingface_hub.constants

    cache = hub_cache_with(pushed_checkpoint, REPO_ID, tmp_path / "hf_cache")
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_CACHE", str(cache))
    assert huggingface_hub.constants.HF_HUB_OFFLINE  # tests/conftest.py: nothing may reach the network
    by_id, by_folder = VGDPPolicy.from_pretrained(REPO_ID), VGDPPolicy.from_pretrained(pushed_checkpoint)
    assert dataclasses.replace(by_id.config, pretrained_path=None) == dataclasses.replace(by_folder.config,
                                                                                          pretrained_path=None)
    for (name, a), (_, b) in zip(by_id.state_dict().items(), by_folder.state_dict().items(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=name)
    pre_id, post_id = make_pre_post_processors(by_id.config, pretrained_path=REPO_ID)
    pre_folder, post_folder = make_pre_post_processors(by_folder.config, pretrained_path=str(pushed_checkpoint))
    frame = LeRobotDataset("local/vgdp_tabletop", root=tmp_path / "data")[3]
    observation = {k: v for k, v in frame.items() if k.startswith("observation.")}
    noise = torch.randn(1, by_id.config.horizon, 8)
    expected = post_folder(by_folder.predict_action_chunk(pre_folder(dict(observation)), noise=noise.clone())[:, 0])
    torch.testing.assert_close(post_id(by_id.predict_action_chunk(pre_id(dict(observation)), noise=noise)[:, 0]),
                               expected, rtol=0, atol=0)
    with pytest.raises(Exception, match="someone/not_there|offline|cache"):  # a repo the cache lacks: no guessing
        VGDPPolicy.from_pretrained("someone/not_there")


@pytest.mark.slow
def test_lerobot_eval_runs_a_checkpoint_given_by_hub_repo_id_offline(tmp_path, pushed_checkpoint):
    import json
    import os
    import subprocess
    import sys

    cache = hub_cache_with(pushed_checkpoint, REPO_ID, tmp_path / "hf_cache")
    output = tmp_path / "eval"
    result = subprocess.run(
        [str(Path(sys.executable).parent / "lerobot-eval"), f"--policy.path={REPO_ID}", "--env.type=vgdp_franka",
         "--env.task=close_box", "--env.image_size=32", "--env.episode_length=4", "--eval.n_episodes=1",
         "--eval.batch_size=1", "--policy.device=cpu", f"--output_dir={output}"],
        capture_output=True, text=True, timeout=600,
        env={**os.environ, "HF_HUB_CACHE": str(cache), "HF_HUB_OFFLINE": "1"},
    )
    assert result.returncode == 0, result.stderr[-3000:]
    overall = json.loads((output / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 1 and overall["pc_success"] == 0.0  # 4 steps: the expert needs 33
