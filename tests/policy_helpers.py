"""Small VGDP configs and batches for unit tests (CPU-sized: tiny UNet, few points, small images)."""

import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_vgdp.constants import POINTCLOUD_KEY, POINTCLOUD_VALID_KEY
from lerobot_vgdp.policy.configuration_vgdp import VGDPConfig

SIZE = 32
POINTS = 64
RGB_KEY = "observation.images.front"
DEPTH_KEY = "observation.images.front_depth"
IDENTITY = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
INTRINSICS = {"fx": 30.0, "fy": 30.0, "cx": (SIZE - 1) / 2, "cy": (SIZE - 1) / 2, "width": SIZE, "height": SIZE}


def small_config(**overrides) -> VGDPConfig:
    defaults = {
        "device": "cpu", "down_dims": (16, 32), "num_points": POINTS, "fusion_dim": 32, "pointnet_dims": (16, 32),
        "camera_intrinsics": INTRINSICS, "camera_extrinsics": IDENTITY,
    }
    config = VGDPConfig(**(defaults | overrides))
    config.input_features = {
        RGB_KEY: PolicyFeature(FeatureType.VISUAL, (3, SIZE, SIZE)),
        DEPTH_KEY: PolicyFeature(FeatureType.VISUAL, (1, SIZE, SIZE)),
        "observation.state": PolicyFeature(FeatureType.STATE, (8,)),
    }
    config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (8,))}
    return config


def training_batch(config: VGDPConfig, batch_size: int = 4, seed: int = 0) -> dict[str, torch.Tensor]:
    """A preprocessed batch as the policy sees it (after normalization and the point-cloud step)."""
    g = torch.Generator().manual_seed(seed)
    t = config.n_obs_steps
    return {
        RGB_KEY: torch.rand(batch_size, t, 3, SIZE, SIZE, generator=g),
        DEPTH_KEY: torch.rand(batch_size, t, 1, SIZE, SIZE, generator=g) + 0.5,
        "observation.state": torch.randn(batch_size, t, 8, generator=g),
        POINTCLOUD_KEY: torch.rand(batch_size, t, POINTS, 3, generator=g),
        POINTCLOUD_VALID_KEY: torch.ones(batch_size, t, dtype=torch.bool),
        "action": torch.randn(batch_size, config.horizon, 8, generator=g),
        "action_is_pad": torch.zeros(batch_size, config.horizon, dtype=torch.bool),
    }


def online_frame(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The current observation frame of a training batch, as `select_action` receives it."""
    return {k: v[:, -1] for k, v in batch.items() if k not in ("action", "action_is_pad")}


def mean_training_stats(policy, batch: dict[str, torch.Tensor], rounds: int = 4) -> dict[str, float]:
    """Each logged training statistic (e.g. a dropout rate) averaged over ``rounds`` forward passes in train mode."""
    policy.train()
    stats = [policy.forward(batch)[1] for _ in range(rounds)]
    return {key: sum(s[key] for s in stats) / rounds for key in stats[0]}
