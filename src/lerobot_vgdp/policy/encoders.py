"""The three perception encoders of VGDP (paper §III-A): ResNet-18 image, DP3 point cloud, robot-state MLP."""

import torch
import torchvision
from torch import Tensor, nn


class ResNetImageEncoder(nn.Module):
    """ResNet-18 with global average pooling → a 512-d feature (paper: 256×256 RGB → 512-d).

    As in Diffusion Policy: BatchNorm is replaced by GroupNorm (batch statistics are poor with small, highly
    correlated robot batches and EMA weights), and the image is randomly cropped in training and centre
    cropped at eval. With `in_channels=4` the first convolution takes RGB + depth (the RGB-D baseline).

    Args:
        in_channels: 3 for RGB, 4 for RGB-D.
        image_shape: (H, W) of the incoming images.
        crop_ratio: Crop size as a fraction of the image size; 1.0 disables cropping.
        pretrained_weights: torchvision weights name, or None to train from scratch.
        use_group_norm: Replace BatchNorm by GroupNorm (ignored with pretrained weights, whose BN statistics
            would be ruined by the swap).
    """

    feature_dim = 512

    def __init__(
        self,
        in_channels: int,
        image_shape: tuple[int, int],
        crop_ratio: float,
        pretrained_weights: str | None,
        use_group_norm: bool,
    ):
        super().__init__()
        resnet = torchvision.models.resnet18(weights=pretrained_weights)
        if in_channels != 3:
            resnet.conv1 = _widen_first_conv(resnet.conv1, in_channels)
        resnet.fc = nn.Identity()
        if use_group_norm and pretrained_weights is None:
            _batch_norms_to_group_norms(resnet)
        self.backbone = resnet
        crop = tuple(max(1, int(round(s * crop_ratio))) for s in image_shape)
        self.crop = None if crop_ratio >= 1.0 else crop
        self.random_crop = torchvision.transforms.RandomCrop(crop) if self.crop else None
        self.center_crop = torchvision.transforms.CenterCrop(crop) if self.crop else None

    def forward(self, images: Tensor) -> Tensor:
        """(B, C, H, W) → (B, 512)."""
        return self.backbone(self.cropped(images))

    def cropped(self, images: Tensor) -> Tensor:
        """The random (training) or centre (eval) crop, outside ``backbone``: the random crop's offsets are drawn
        on the host (torchvision's ``.item()``), which would break a compiled backbone's graph."""
        if self.crop is None:
            return images
        return self.random_crop(images) if self.training else self.center_crop(images)


def _batch_norms_to_group_norms(module: nn.Module) -> None:
    """Replaces every BatchNorm2d below ``module`` by a GroupNorm of 16 channels per group, in place (the same
    replacement LeRobot's and Diffusion Policy's ResNets make; module names, hence state-dict keys, stay)."""
    for name, child in module.named_children():
        if isinstance(child, nn.BatchNorm2d):
            setattr(module, name, nn.GroupNorm(num_groups=child.num_features // 16, num_channels=child.num_features))
        else:
            _batch_norms_to_group_norms(child)


def _widen_first_conv(conv: nn.Conv2d, in_channels: int) -> nn.Conv2d:
    """A first convolution taking `in_channels`; extra channels start from the mean RGB filter."""
    wide = nn.Conv2d(in_channels, conv.out_channels, conv.kernel_size, conv.stride, conv.padding, bias=False)
    with torch.no_grad():
        wide.weight[:, :3] = conv.weight
        wide.weight[:, 3:] = conv.weight.mean(dim=1, keepdim=True)
    return wide


class DP3PointEncoder(nn.Module):
    """DP3's point-cloud encoder: a per-point MLP with LayerNorm + ReLU, max-pool over points, Linear + LayerNorm.

    Widths 3→64→128→256 then 256→64 as in DP3 ("DP3Encoder", `PointNetEncoderXYZ`). Points are used in metres
    in the robot base frame without further normalization: LayerNorm after each layer makes the encoder
    insensitive to the workspace scale.

    Args:
        in_channels: 3 (xyz), 6 (xyz+rgb) or more when other per-point features are appended (early fusion).
        hidden_dims: Per-point MLP widths.
        out_dim: Width of the global feature.
    """

    def __init__(self, in_channels: int, hidden_dims: tuple[int, ...], out_dim: int):
        super().__init__()
        layers: list[nn.Module] = []
        width = in_channels
        for hidden in hidden_dims:
            layers += [nn.Linear(width, hidden), nn.LayerNorm(hidden), nn.ReLU()]
            width = hidden
        self.point_mlp = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.Linear(width, out_dim), nn.LayerNorm(out_dim))
        self.feature_dim = out_dim

    def forward(self, points: Tensor) -> Tensor:
        """(B, N, C) → (B, out_dim)."""
        return self.head(self.point_mlp(points).max(dim=1).values)


class StateEncoder(nn.Module):
    """The light-weight low-dim encoder: a two-layer MLP lifting joint positions to `out_dim`.

    With ``droppable`` it also holds ``absent``, a learned feature that stands in for a state dropped in training
    (like the fusion's absent tokens); it exists only then, so other checkpoints keep their keys.
    """

    def __init__(self, state_dim: int, out_dim: int, droppable: bool = False):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(state_dim, out_dim), nn.ReLU(), nn.Linear(out_dim, out_dim))
        self.feature_dim = out_dim
        if droppable:
            self.absent = nn.Parameter(torch.zeros(out_dim))
            nn.init.normal_(self.absent, std=0.02)

    def forward(self, state: Tensor, dropped: Tensor | None = None) -> Tensor:
        """state (B, T, state_dim); dropped (B,) bool: samples whose feature is the absent one."""
        feature = self.net(state)
        if dropped is None:
            return feature
        return torch.where(dropped[:, None, None], self.absent.expand_as(feature), feature)
