"""Complementarity-Aware Fusion (paper §III-B) and the ablations it is compared with (Table V).

Choices the paper leaves open, and what is done here:

- **Which branch is dropped.** One uniform draw u per sample: u < p drops RGB, p ≤ u < 2p drops geometry,
  otherwise both survive. Each branch is thus dropped with probability p (0.2), never both, and the
  decision is per sample (not per batch) so every batch mixes the three cases.
- **How a dropped branch is represented.** Its tokens in the shared 256-d space are replaced by a learned
  "absent" embedding of that modality (like BERT's mask token). Zeros would be ambiguous with a genuine
  zero feature and give the attention a degenerate key. The same embedding stands in at inference when a
  modality is missing or invalid (camera dropped, depth all invalid), which is the path dropout trained.
- **Tokens.** Each observation step contributes one token per modality (the global 512-d ResNet feature
  and the global DP3 feature, projected to 256-d), so with n_obs_steps=2 each modality attends over the
  other's 2 tokens. The paper's "light" layer is one `nn.MultiheadAttention` per direction, pre-LayerNorm.
- **Residuals.** token + attention(token, other); with `residual=False` the attention output replaces it.
- **Element-wise dropout** is applied to the concatenated fused tokens, before the state feature joins.
- **No normalization of the fused feature** (the paper names none). ``output_norm=True`` adds a LayerNorm over
  the concatenated tokens, before the element-wise dropout: a deviation, for controlled runs only.
- **Early fusion** ("attention → early fusion"): the projected RGB feature is tiled onto every point and
  concatenated with its coordinates before the DP3 point MLP, so one stream carries both modalities. Only
  the RGB input can be dropped there (the geometry stream is the carrier).
"""

import torch
from torch import Tensor, nn

from lerobot_vgdp.policy.encoders import DP3PointEncoder


def sample_modality_dropout(batch_size: int, p: float, device: torch.device) -> tuple[Tensor, Tensor]:
    """Per-sample (drop_rgb, drop_geometry) masks: each True with probability p, never both."""
    u = torch.rand(batch_size, device=device)
    return u < p, (u >= p) & (u < 2 * p)


def _replace_absent(tokens: Tensor, absent: Tensor, absent_embedding: Tensor) -> Tensor:
    """tokens (B, T, D); absent (B,) bool; absent_embedding (D,)."""
    return torch.where(absent[:, None, None], absent_embedding.expand_as(tokens), tokens)


class ComplementarityAwareFusion(nn.Module):
    """Projects RGB and geometry features into a shared space and fuses them.

    Args:
        rgb_dim: Width of the RGB feature (512 for ResNet-18).
        geometry_dim: Width of the point-cloud feature (64 for DP3).
        shared_dim: Width of the shared space (256 in the paper).
        attention: True: one bidirectional cross-attention layer (VGDP); False: plain concatenation of the
            projected features ("attention → concat").
        residual: Residual connections around the cross-attention.
        num_heads: Attention heads.
        dropout: Element-wise dropout on the fused feature.
        output_norm: A LayerNorm on the fused feature (not in the paper).
    """

    def __init__(
        self,
        rgb_dim: int,
        geometry_dim: int,
        shared_dim: int,
        attention: bool,
        residual: bool,
        num_heads: int,
        dropout: float,
        output_norm: bool = False,
    ):
        super().__init__()
        self.project_rgb = nn.Linear(rgb_dim, shared_dim)
        self.project_geometry = nn.Linear(geometry_dim, shared_dim)
        self.absent_rgb = nn.Parameter(torch.zeros(shared_dim))
        self.absent_geometry = nn.Parameter(torch.zeros(shared_dim))
        nn.init.normal_(self.absent_rgb, std=0.02)
        nn.init.normal_(self.absent_geometry, std=0.02)
        self.attention = attention
        self.residual = residual
        if attention:
            self.norm_rgb = nn.LayerNorm(shared_dim)
            self.norm_geometry = nn.LayerNorm(shared_dim)
            self.rgb_attends_geometry = nn.MultiheadAttention(shared_dim, num_heads, batch_first=True)
            self.geometry_attends_rgb = nn.MultiheadAttention(shared_dim, num_heads, batch_first=True)
        self.output_norm = nn.LayerNorm(2 * shared_dim) if output_norm else nn.Identity()
        self.element_dropout = nn.Dropout(dropout)
        self.feature_dim = 2 * shared_dim

    def forward(self, rgb: Tensor, geometry: Tensor, rgb_absent: Tensor, geometry_absent: Tensor) -> Tensor:
        """rgb (B, T, rgb_dim), geometry (B, T, geometry_dim), *_absent (B,) bool → (B, T, 2·shared_dim)."""
        rgb = _replace_absent(self.project_rgb(rgb), rgb_absent, self.absent_rgb)
        geometry = _replace_absent(self.project_geometry(geometry), geometry_absent, self.absent_geometry)
        if self.attention:
            rgb_n, geometry_n = self.norm_rgb(rgb), self.norm_geometry(geometry)
            rgb_update = self.rgb_attends_geometry(rgb_n, geometry_n, geometry_n, need_weights=False)[0]
            geometry_update = self.geometry_attends_rgb(geometry_n, rgb_n, rgb_n, need_weights=False)[0]
            rgb = rgb + rgb_update if self.residual else rgb_update
            geometry = geometry + geometry_update if self.residual else geometry_update
        return self.element_dropout(self.output_norm(torch.cat([rgb, geometry], dim=-1)))


class EarlyFusion(nn.Module):
    """RGB feature tiled onto every point, then one DP3 point encoder over the joint per-point input.

    Args:
        rgb_dim: Width of the RGB feature.
        point_channels: 3 (xyz) or 6 (xyz+rgb).
        rgb_tile_dim: Width the RGB feature is projected to before tiling.
        hidden_dims, point_feature_dim: DP3 encoder widths.
        shared_dim: Output width (projection of the DP3 feature).
        dropout: Element-wise dropout on the output.
    """

    def __init__(
        self,
        rgb_dim: int,
        point_channels: int,
        rgb_tile_dim: int,
        hidden_dims: tuple[int, ...],
        point_feature_dim: int,
        shared_dim: int,
        dropout: float,
    ):
        super().__init__()
        self.project_rgb = nn.Linear(rgb_dim, rgb_tile_dim)
        self.absent_rgb = nn.Parameter(torch.zeros(rgb_tile_dim))
        nn.init.normal_(self.absent_rgb, std=0.02)
        self.point_encoder = DP3PointEncoder(point_channels + rgb_tile_dim, hidden_dims, point_feature_dim)
        self.project = nn.Linear(point_feature_dim, shared_dim)
        self.element_dropout = nn.Dropout(dropout)
        self.feature_dim = shared_dim

    def forward(self, rgb: Tensor, points: Tensor, rgb_absent: Tensor) -> Tensor:
        """rgb (B, T, rgb_dim), points (B, T, N, C), rgb_absent (B,) → (B, T, shared_dim)."""
        b, t, n, _ = points.shape
        rgb = _replace_absent(self.project_rgb(rgb), rgb_absent, self.absent_rgb)
        joint = torch.cat([points, rgb[:, :, None, :].expand(b, t, n, rgb.shape[-1])], dim=-1)
        feature = self.point_encoder(joint.flatten(0, 1)).unflatten(0, (b, t))
        return self.element_dropout(self.project(feature))
