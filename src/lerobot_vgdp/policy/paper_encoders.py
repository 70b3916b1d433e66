"""The observation encoders of the paper's Tables II and V, one class each (see ``observation_encoder.py``).

- ``encoder="vgdp"``: ResNet-18 + DP3 through the Complementarity-Aware Fusion (``fusion="cross_attention"``, the
  paper) or its "attention → concat" ablation (``fusion="concat"``); ``fusion="early"`` is "attention → early
  fusion" (the RGB feature tiled onto every point before one DP3 stream).
- ``encoder="rgb"``: Diffusion Policy's RGB-only ResNet-18 (DP); ``"rgbd"``: a 4-channel RGB-D ResNet-18;
  ``"pointcloud"``: DP3's point-cloud-only encoder.
"""

from abc import abstractmethod

import torch
from torch import Tensor

from lerobot_vgdp.constants import POINTCLOUD_KEY
from lerobot_vgdp.geometry.pointcloud import cloud_channels
from lerobot_vgdp.policy.encoders import ResNetImageEncoder
from lerobot_vgdp.policy.fusion import ComplementarityAwareFusion, EarlyFusion
from lerobot_vgdp.policy.observation_encoder import ObservationEncoder, register_encoder

EARLY_FUSION_RGB_TILE_DIM = 64


def _dropout_text(config) -> str:
    return f"p={config.modality_dropout_p}" if config.modality_dropout else "off"


@register_encoder("vgdp", fusion="cross_attention")
@register_encoder("vgdp", fusion="concat")
class FusedEncoder(ObservationEncoder):
    """VGDP: the ResNet-18 and DP3 features projected into a shared space and fused (cross-attention or concat)."""

    modalities = frozenset({"rgb", "pointcloud"})
    droppable = ("rgb", "geometry")
    feature_branches = ("rgb", "geometry")

    def __init__(self, config):
        super().__init__(config)
        self.image_encoder = self.make_image_encoder()
        self.point_encoder = self.make_point_encoder()
        self.fusion = ComplementarityAwareFusion(
            rgb_dim=ResNetImageEncoder.feature_dim,
            geometry_dim=config.pointcloud_feature_dim,
            shared_dim=config.fusion_dim,
            attention=config.fusion == "cross_attention",
            residual=config.fusion_residual,
            num_heads=config.fusion_num_heads,
            dropout=config.fusion_dropout,
            output_norm=config.fusion_output_norm,
        )
        self.modality_dim = self.fusion.feature_dim

    @classmethod
    def describe(cls, config) -> str:
        norm = ", LayerNorm on the fused feature" if config.fusion_output_norm else ""
        return (f"VGDP (RGB + point cloud, fusion={config.fusion}, modality dropout {_dropout_text(config)}, "
                f"residual {'on' if config.fusion_residual else 'off'}{norm})")

    def encode_modalities(self, batch: dict[str, Tensor], absent: dict[str, Tensor]) -> dict[str, Tensor]:
        return {"rgb": self.encode_images(batch[self.config.rgb_key], absent.get("rgb")),
                "geometry": self.encode_points(batch[POINTCLOUD_KEY], absent.get("geometry"))}

    def fuse_modalities(self, branches, rgb_absent, geometry_absent) -> Tensor:
        return self.fusion(branches["rgb"], branches["geometry"], rgb_absent, geometry_absent)

    def check_usable(self, rgb_absent: Tensor, geometry_absent: Tensor) -> list[str]:
        if (rgb_absent & geometry_absent).any():
            raise ValueError(
                f"Both the RGB image `{self.config.rgb_key}` and the point cloud from "
                f"`{self.config.resolved_depth_key}` are missing or invalid: VGDP needs at least one."
            )
        return [name for name, absent in (("rgb", rgb_absent), ("geometry", geometry_absent)) if absent.any()]


@register_encoder("vgdp", fusion="early")
class EarlyFusedEncoder(ObservationEncoder):
    """"Attention → early fusion": the projected RGB feature rides on every point through one DP3 stream."""

    modalities = frozenset({"rgb", "pointcloud"})
    droppable = ("rgb",)  # the point stream carries both modalities: it cannot be dropped
    feature_branches = ("rgb",)  # the geometry branch is the raw cloud, not a feature

    def __init__(self, config):
        super().__init__(config)
        self.image_encoder = self.make_image_encoder()
        self.fusion = EarlyFusion(
            rgb_dim=ResNetImageEncoder.feature_dim,
            point_channels=cloud_channels(config.use_pointcloud_color),
            rgb_tile_dim=EARLY_FUSION_RGB_TILE_DIM,
            hidden_dims=config.pointnet_dims,
            point_feature_dim=config.pointcloud_feature_dim,
            shared_dim=config.fusion_dim,
            dropout=config.fusion_dropout,
        )
        self.modality_dim = self.fusion.feature_dim

    @classmethod
    def describe(cls, config) -> str:
        return f"VGDP with early fusion (RGB feature tiled onto the points, modality dropout {_dropout_text(config)})"

    def encode_modalities(self, batch: dict[str, Tensor], absent: dict[str, Tensor]) -> dict[str, Tensor]:
        return {"rgb": self.encode_images(batch[self.config.rgb_key], absent.get("rgb")),
                "geometry": batch[POINTCLOUD_KEY]}

    def fuse_modalities(self, branches, rgb_absent, geometry_absent) -> Tensor:
        return self.fusion(branches["rgb"], branches["geometry"], rgb_absent)

    def check_usable(self, rgb_absent: Tensor, geometry_absent: Tensor) -> list[str]:
        if geometry_absent.any():
            raise ValueError("encoder='vgdp' with fusion='early' cannot act without a valid point cloud.")
        return ["rgb"] if rgb_absent.any() else []


class _SingleStreamEncoder(ObservationEncoder):
    """A baseline with one modality branch; it refuses to act when that branch is missing."""

    branch: str

    def fuse_modalities(self, branches, rgb_absent, geometry_absent) -> Tensor:
        return branches[self.branch]

    def check_usable(self, rgb_absent: Tensor, geometry_absent: Tensor) -> list[str]:
        if (rgb_absent if self.branch == "rgb" else geometry_absent).any():
            raise ValueError(self.missing_input_message())
        return []

    @abstractmethod
    def missing_input_message(self) -> str:
        """The error when the one branch is missing: names the key and what the baseline needs."""


@register_encoder("rgb")
class RGBEncoder(_SingleStreamEncoder):
    """Diffusion Policy's RGB-only ResNet-18 (DP)."""

    modalities = frozenset({"rgb"})
    feature_branches = ("rgb",)
    branch = "rgb"
    image_channels = 3

    def __init__(self, config):
        super().__init__(config)
        self.image_encoder = self.make_image_encoder(in_channels=self.image_channels)
        self.modality_dim = ResNetImageEncoder.feature_dim

    @classmethod
    def describe(cls, config) -> str:
        return "the RGB-only Diffusion Policy baseline (DP)"

    def encode_modalities(self, batch: dict[str, Tensor], absent: dict[str, Tensor]) -> dict[str, Tensor]:
        return {"rgb": self.encode_images(batch[self.config.rgb_key])}

    def missing_input_message(self) -> str:
        return f"encoder={self.config.encoder!r} needs a valid `{self.config.rgb_key}` image in every frame."


@register_encoder("rgbd")
class RGBDEncoder(RGBEncoder):
    """A 4-channel ResNet-18 on RGB + depth (depth in metres scaled by ``max_depth_m`` into [0, 1])."""

    modalities = frozenset({"rgb", "depth"})
    image_channels = 4

    @classmethod
    def describe(cls, config) -> str:
        return "the RGB-D (4-channel ResNet-18) baseline"

    def encode_modalities(self, batch: dict[str, Tensor], absent: dict[str, Tensor]) -> dict[str, Tensor]:
        depth = batch[self.config.resolved_depth_key] / self.config.max_depth_m
        images = torch.cat([batch[self.config.rgb_key], depth.clamp(0.0, 1.0)], dim=2)
        return {"rgb": self.encode_images(images)}


@register_encoder("pointcloud")
class PointCloudEncoder(_SingleStreamEncoder):
    """DP3's point-cloud-only encoder."""

    modalities = frozenset({"pointcloud"})
    feature_branches = ("geometry",)
    branch = "geometry"

    def __init__(self, config):
        super().__init__(config)
        self.point_encoder = self.make_point_encoder()
        self.modality_dim = config.pointcloud_feature_dim

    @classmethod
    def describe(cls, config) -> str:
        return "the point-cloud-only baseline (DP3)"

    def encode_modalities(self, batch: dict[str, Tensor], absent: dict[str, Tensor]) -> dict[str, Tensor]:
        return {"geometry": self.encode_points(batch[POINTCLOUD_KEY])}

    def missing_input_message(self) -> str:
        return f"encoder='pointcloud' needs points in the crop box from `{self.config.resolved_depth_key}`."
