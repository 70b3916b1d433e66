"""Builds the diffusion condition c from one batch of observation windows, for every `encoder`/`fusion` switch."""

import torch
from lerobot.utils.constants import OBS_STATE
from torch import Tensor, nn

from lerobot_vgdp.encoders import DP3PointEncoder, ResNetImageEncoder, StateEncoder
from lerobot_vgdp.fusion import ComplementarityAwareFusion, EarlyFusion
from lerobot_vgdp.geometry.pointcloud import cloud_channels
from lerobot_vgdp.policy.configuration_vgdp import POINTCLOUD_KEY, VGDPConfig

EARLY_FUSION_RGB_TILE_DIM = 64


class ObservationEncoder(nn.Module):
    """Encodes (B, T, ...) observation windows into the flattened condition (B, T · feature_dim).

    encoder="rgb" / "rgbd" / "pointcloud" are the single-stream baselines (DP, RGB-D ResNet, DP3): their
    feature goes to the head as is, next to the state feature. encoder="vgdp" fuses the ResNet and DP3
    features through `fusion` (see `lerobot_vgdp.fusion`).
    """

    def __init__(self, config: VGDPConfig):
        super().__init__()
        self.config = config
        self.state_encoder = StateEncoder(config.robot_state_feature.shape[0], config.state_feature_dim)
        point_channels = cloud_channels(config.use_pointcloud_color)
        if config.uses_rgb:
            self.image_encoder = ResNetImageEncoder(
                in_channels=4 if config.encoder == "rgbd" else 3,
                image_shape=tuple(config.input_features[config.rgb_key].shape[1:]),
                crop_ratio=config.crop_ratio,
                pretrained_weights=config.pretrained_backbone_weights,
                use_group_norm=config.use_group_norm,
            )
        self.early_fusion = config.encoder == "vgdp" and config.fusion == "early"
        if config.uses_pointcloud and not self.early_fusion:
            self.point_encoder = DP3PointEncoder(point_channels, config.pointnet_dims, config.pointcloud_feature_dim)
        if self.early_fusion:
            self.fusion = EarlyFusion(
                rgb_dim=ResNetImageEncoder.feature_dim,
                point_channels=point_channels,
                rgb_tile_dim=EARLY_FUSION_RGB_TILE_DIM,
                hidden_dims=config.pointnet_dims,
                point_feature_dim=config.pointcloud_feature_dim,
                shared_dim=config.fusion_dim,
                dropout=config.fusion_dropout,
            )
        elif config.encoder == "vgdp":
            self.fusion = ComplementarityAwareFusion(
                rgb_dim=ResNetImageEncoder.feature_dim,
                geometry_dim=config.pointcloud_feature_dim,
                shared_dim=config.fusion_dim,
                attention=config.fusion == "cross_attention",
                residual=config.fusion_residual,
                num_heads=config.fusion_num_heads,
                dropout=config.fusion_dropout,
            )
        self.feature_dim = self.state_encoder.feature_dim + self._modality_feature_dim()

    def _modality_feature_dim(self) -> int:
        if self.config.encoder == "vgdp":
            return self.fusion.feature_dim
        if self.config.encoder == "pointcloud":
            return self.point_encoder.feature_dim
        return ResNetImageEncoder.feature_dim

    def forward(self, batch: dict[str, Tensor], rgb_absent: Tensor, geometry_absent: Tensor) -> Tensor:
        """batch holds (B, T, ...) windows; *_absent (B,) bool mark branches dropped or missing → (B, T·D)."""
        return self.fuse(self.encode_branches(batch), rgb_absent, geometry_absent)

    def encode_branches(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """The per-branch features before fusion, (B, T, D) each: "state", and "rgb" and/or "geometry".

        "rgb" is the ResNet feature (of the RGB-D image for encoder="rgbd"), "geometry" the DP3 feature; with early
        fusion, "geometry" is the point cloud itself (B, T, N, C), since the point encoder runs after fusion.
        """
        branches = {"state": self.state_encoder(batch[OBS_STATE])}
        if self.config.uses_rgb:
            branches["rgb"] = self._encode_images(batch)
        if self.config.uses_pointcloud:
            points = batch[POINTCLOUD_KEY]
            branches["geometry"] = points if self.early_fusion else self._encode_points(points)
        return branches

    def fuse(self, branches: dict[str, Tensor], rgb_absent: Tensor, geometry_absent: Tensor) -> Tensor:
        """Branch features of :meth:`encode_branches` → the flattened condition (B, T·feature_dim)."""
        features = [branches["state"]]
        if self.config.encoder == "pointcloud":
            features.append(branches["geometry"])
        elif self.config.encoder in ("rgb", "rgbd"):
            features.append(branches["rgb"])
        elif self.early_fusion:
            features.append(self.fusion(branches["rgb"], branches["geometry"], rgb_absent))
        else:
            features.append(self.fusion(branches["rgb"], branches["geometry"], rgb_absent, geometry_absent))
        return torch.cat(features, dim=-1).flatten(start_dim=1)

    def _encode_images(self, batch: dict[str, Tensor]) -> Tensor:
        images = batch[self.config.rgb_key]
        if self.config.encoder == "rgbd":
            depth = batch[self.config.resolved_depth_key] / self.config.max_depth_m
            images = torch.cat([images, depth.clamp(0.0, 1.0)], dim=2)
        b, t = images.shape[:2]
        return self.image_encoder(images.flatten(0, 1)).unflatten(0, (b, t))

    def _encode_points(self, points: Tensor) -> Tensor:
        b, t = points.shape[:2]
        return self.point_encoder(points.flatten(0, 1)).unflatten(0, (b, t))
