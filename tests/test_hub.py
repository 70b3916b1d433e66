"""`push_to_hub` of a VGDP checkpoint with the Hub client replaced at its lowest layer (no network here).

`huggingface_hub.HfApi` is swapped for a fake whose `upload_folder` copies into a local "hub" folder; that folder
is then loaded back with `from_pretrained` and the processors, exactly as a user would after a download.
"""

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
    monkeypatch.setattr("lerobot.policies.pretrained.HfApi", lambda *a, **k: api)
    monkeypatch.setattr("lerobot.utils.hub.HfApi", lambda *a, **k: api)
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
