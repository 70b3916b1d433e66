"""Every shipped training config (`lerobot_vgdp/configs/*.json`) parses as a LeRobot training config with a valid
VGDP policy."""


import draccus
import pytest
from lerobot.configs.train import TrainPipelineConfig

from lerobot_vgdp.configs import training_configs
from lerobot_vgdp.policy.configuration_vgdp import VGDPConfig

CONFIGS = sorted(training_configs().values())


def test_configs_exist_for_vgdp_and_each_baseline():
    names = {path.stem for path in CONFIGS}
    for variant in ("vgdp", "dp_rgb", "rgbd_resnet18", "dp3_pointcloud"):
        assert {f"{variant}_cpu", f"{variant}_gpu"} <= names


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_config_parses(path):
    config = draccus.parse(TrainPipelineConfig, config_path=path, args=["--dataset.repo_id=local/x"])
    assert isinstance(config.policy, VGDPConfig)
    assert config.env.type == "vgdp_franka"
    expected_encoder = {"dp_rgb": "rgb", "rgbd_resnet18": "rgbd", "dp3_pointcloud": "pointcloud"}
    assert config.policy.encoder == expected_encoder.get(path.stem.rsplit("_", 1)[0], "vgdp")
