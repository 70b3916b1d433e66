"""The observation encoder: one class per variant (VGDP, its ablations, the DP / RGB-D / DP3 baselines).

Everything that differs between variants lives in its class, which declares what it reads and does:

- ``modalities``: inputs it reads ("rgb", "depth" — the raw depth image —, "pointcloud");
- ``droppable``: branches modality dropout may remove in training ("rgb", "geometry");
- ``feature_branches``: branches with a feature vector that the reliance diagnostic can replace by its mean;
- :meth:`describe`: the one-line description of the model card;
- :meth:`encode_branches` / :meth:`fuse`: how a window becomes the condition;
- :meth:`check_usable`: what it does when a branch is missing or invalid at inference.

The policy and its processors only ask the variant. A variant registers with :func:`register_encoder` under its
``encoder`` name (and, for VGDP's fusion ablations, its ``fusion`` name); ``VGDPConfig.encoder`` / ``fusion``
select it. Adding one is one class and its registration (see ``policy/paper_encoders.py`` and ``tests``).
Module attribute names (``state_encoder``, ``image_encoder``, ``point_encoder``, ``fusion``) are part of the
checkpoint format: they are the state-dict keys of saved models.
"""

from abc import ABC, abstractmethod
from typing import ClassVar

import torch
from lerobot.utils.constants import OBS_STATE
from torch import Tensor, nn

from lerobot_vgdp.geometry.pointcloud import cloud_channels
from lerobot_vgdp.policy.encoders import DP3PointEncoder, ResNetImageEncoder, StateEncoder

_REGISTRY: dict[tuple[str, str | None], type["ObservationEncoder"]] = {}


def register_encoder(encoder: str, fusion: str | None = None):
    """Class decorator: ``VGDPConfig(encoder=encoder[, fusion=fusion])`` builds this observation encoder."""

    def register(cls: type["ObservationEncoder"]) -> type["ObservationEncoder"]:
        key = (encoder, fusion)
        if key in _REGISTRY and _REGISTRY[key] is not cls:
            raise ValueError(
                f"An observation encoder is already registered for encoder={encoder!r}, fusion={fusion!r}."
            )
        _REGISTRY[key] = cls
        return cls

    return register


def registered_encoders() -> list[str]:
    return sorted({encoder for encoder, _ in _REGISTRY})


def registered_fusions(encoder: str | None = None) -> list[str]:
    """Fusion names registered for ``encoder`` (None: for any encoder)."""
    return sorted({fusion for name, fusion in _REGISTRY if encoder in (None, name) and fusion is not None})


def encoder_class(encoder: str, fusion: str) -> type["ObservationEncoder"]:
    """The class of ``encoder`` (VGDP: of its ``fusion``); a ValueError names the registered choices."""
    from lerobot_vgdp.policy import paper_encoders  # noqa: F401  (registers the shipped encoders)

    if fusion not in registered_fusions():
        raise ValueError(f"`fusion` must be one of {registered_fusions()}; got {fusion!r}.")
    cls = _REGISTRY.get((encoder, fusion)) or _REGISTRY.get((encoder, None))
    if cls is None:
        if encoder not in registered_encoders():
            raise ValueError(f"`encoder` must be one of {registered_encoders()}; got {encoder!r}.")
        raise ValueError(
            f"`fusion` of encoder={encoder!r} must be one of {registered_fusions(encoder)}; got {fusion!r}."
        )
    return cls


class ObservationEncoder(nn.Module, ABC):
    """Encodes (B, T, ...) observation windows into the flattened condition (B, T · feature_dim).

    Subclasses build their modality modules after calling ``super().__init__(config)`` (which builds the state
    encoder: module creation order fixes the initial weights of a seed) and set ``modality_dim``.
    """

    modalities: ClassVar[frozenset[str]] = frozenset()
    droppable: ClassVar[tuple[str, ...]] = ()
    feature_branches: ClassVar[tuple[str, ...]] = ()

    def __init__(self, config):
        super().__init__()
        self.config = config
        self.state_encoder = StateEncoder(config.robot_state_feature.shape[0], config.state_feature_dim,
                                          droppable=config.state_dropout_p > 0)
        self.modality_dim = 0

    @property
    def feature_dim(self) -> int:
        return self.state_encoder.feature_dim + self.modality_dim

    @classmethod
    @abstractmethod
    def describe(cls, config) -> str:
        """One line saying what this variant is (the model card's)."""

    def forward(self, batch: dict[str, Tensor], rgb_absent: Tensor, geometry_absent: Tensor,
                state_dropped: Tensor | None = None) -> Tensor:
        """batch holds (B, T, ...) windows; *_absent (B,) bool mark branches dropped or missing, state_dropped
        (B,) bool the samples whose state feature is the absent one (state dropout) → (B, T·D)."""
        absent = {"rgb": rgb_absent, "geometry": geometry_absent}
        return self.fuse(self.encode_branches(batch, state_dropped, absent), rgb_absent, geometry_absent)

    def encode_branches(self, batch: dict[str, Tensor], state_dropped: Tensor | None = None,
                        absent: dict[str, Tensor] | None = None) -> dict[str, Tensor]:
        """Per-branch inputs of :meth:`fuse`, (B, T, ...) each: "state" and the variant's own branches.

        ``absent`` maps a branch to its (B,) dropped-or-missing samples; a variant whose fusion replaces those by
        its absent embedding skips their encoder (see :meth:`encode_present`).
        """
        return {"state": self.state_encoder(batch[OBS_STATE], state_dropped),
                **self.encode_modalities(batch, absent or {})}

    @abstractmethod
    def encode_modalities(self, batch: dict[str, Tensor], absent: dict[str, Tensor]) -> dict[str, Tensor]:
        """The variant's own branches of a (B, T, ...) window, by name ("rgb", "geometry"); ``absent`` as in
        :meth:`encode_branches` (a variant that acts on absent samples' features ignores it)."""

    def fuse(self, branches: dict[str, Tensor], rgb_absent: Tensor, geometry_absent: Tensor) -> Tensor:
        """Branches of :meth:`encode_branches` → the flattened condition (B, T·feature_dim)."""
        modality = self.fuse_modalities(branches, rgb_absent, geometry_absent)
        return torch.cat([branches["state"], modality], dim=-1).flatten(start_dim=1)

    @abstractmethod
    def fuse_modalities(self, branches: dict[str, Tensor], rgb_absent: Tensor, geometry_absent: Tensor) -> Tensor:
        """The variant's branches → its (B, T, modality_dim) part of the condition."""

    @abstractmethod
    def check_usable(self, rgb_absent: Tensor, geometry_absent: Tensor) -> list[str]:
        """Raises where the variant cannot act on the absent branches; returns the absent ones it acts without."""

    # ------------------------------------------------------------------ shared building blocks
    def make_image_encoder(self, in_channels: int = 3) -> ResNetImageEncoder:
        config = self.config
        return ResNetImageEncoder(
            in_channels=in_channels,
            image_shape=tuple(config.input_features[config.rgb_key].shape[1:]),
            crop_ratio=config.crop_ratio,
            pretrained_weights=config.pretrained_backbone_weights,
            use_group_norm=config.use_group_norm,
        )

    def make_point_encoder(self) -> DP3PointEncoder:
        config = self.config
        return DP3PointEncoder(cloud_channels(config.use_pointcloud_color), config.pointnet_dims,
                               config.pointcloud_feature_dim)

    def encode_images(self, images: Tensor, absent: Tensor | None = None) -> Tensor:
        return self.encode_present(self.image_encoder, images, absent)

    def encode_points(self, points: Tensor, absent: Tensor | None = None) -> Tensor:
        return self.encode_present(self.point_encoder, points, absent)

    @staticmethod
    def encode_present(encoder: nn.Module, inputs: Tensor, absent: Tensor | None) -> Tensor:
        """``encoder`` over the (B, T, ...) window's frames, run only on the samples not ``absent`` (B,) bool.

        The rows of absent samples hold zeros: the fusion replaces their feature by its absent embedding, so they
        change neither the loss nor any gradient, and the encoder's cost falls with the modality-dropout rate (every
        encoder here treats samples independently: GroupNorm, LayerNorm, per-cloud max-pool).
        """
        b, t = inputs.shape[:2]
        if absent is None or not bool(absent.any()):
            return encoder(inputs.flatten(0, 1)).unflatten(0, (b, t))
        present = ~absent
        features = inputs.new_zeros(b, t, encoder.feature_dim)
        if bool(present.any()):
            features[present] = encoder(inputs[present].flatten(0, 1)).unflatten(0, (-1, t)).to(features.dtype)
        return features
