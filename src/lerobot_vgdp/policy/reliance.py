"""Modality reliance: how much a checkpoint's actions change when one input branch is taken away.

The executed action chunk is sampled with every branch present and with one branch removed, from the same diffusion
noise, and compared (RMS, normalized actions). A branch is removed the way the policy was trained to live without
it (its absent token or feature where dropout trained one, else its mean feature). ``vision`` removes every camera
branch at once; :func:`demonstrated_spread`, :func:`opening_probe_r2` and :func:`condition_scale` give the scales
to read these numbers against. What each number means and how to read it: docs/study.md, "Modality reliance".
"""

from dataclasses import dataclass

import torch
from torch import Tensor

from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy

BRANCHES = ("rgb", "geometry", "state")


@dataclass(frozen=True)
class Reliance:
    """Reliance of one checkpoint on a batch of windows (see the module docstring).

    Args:
        rgb, geometry, state: Mean RMS change of the normalized action chunk when the branch is removed.
        vision: The same with every camera branch replaced by its mean feature at once.
        noise: Mean RMS change between two noise draws, every branch present.
        removal: How each present branch was removed: "absent_token" or "mean_feature".
        frames: Number of observation windows measured.
    """

    rgb: float | None
    geometry: float | None
    state: float
    vision: float
    noise: float
    removal: dict[str, str]
    frames: int


def removal_method(policy: VGDPPolicy, branch: str) -> str:
    """"absent_token" where modality (or state) dropout trained that path, else "mean_feature"."""
    config = policy.config
    if branch == "state":
        return "absent_token" if config.state_dropout_p > 0 else "mean_feature"
    dropout_trained = config.modality_dropout and config.modality_dropout_p > 0
    dropped_in_training = dropout_trained and branch in policy.model.observation_encoder.droppable
    return "absent_token" if dropped_in_training else "mean_feature"


def _chunk_distance(first: Tensor, second: Tensor) -> float:
    """Mean over the batch of the RMS difference of two (B, horizon, A) chunks."""
    return (first - second).pow(2).flatten(start_dim=1).mean(dim=1).sqrt().mean().item()


@torch.no_grad()
def measure_reliance(policy: VGDPPolicy, window: dict[str, Tensor], seed: int = 0) -> Reliance:
    """Reliance of ``policy`` (in eval mode) on ``window``: preprocessed (B, n_obs_steps, ...) observations."""
    policy.eval()
    window = policy.with_validity(window)
    model = policy.inference_model
    encoder = model.observation_encoder
    branches = encoder.encode_branches(window)
    rgb_absent, geometry_absent = policy.absent_branches(window)
    batch_size = window["observation.state"].shape[0]
    shape = (batch_size, policy.config.horizon, policy.config.action_feature.shape[0])
    generator = torch.Generator().manual_seed(seed)
    noise, other_noise = (torch.randn(shape, generator=generator).to(branches["state"]) for _ in range(2))

    start, length = policy.config.n_obs_steps - 1, policy.config.n_action_steps

    def sample(features: dict[str, Tensor], rgb_off: Tensor, geometry_off: Tensor, draw: Tensor) -> Tensor:
        """The executed part of the chunk, as `select_action` would run it."""
        chunk = model.head.sample(encoder.fuse(features, rgb_off, geometry_off), draw)
        return chunk[:, start : start + length]

    full = sample(branches, rgb_absent, geometry_absent, noise)
    changes: dict[str, float | None] = dict.fromkeys(BRANCHES)
    removal: dict[str, str] = {}
    for branch in BRANCHES:
        if branch != "state" and branch not in encoder.feature_branches:
            continue  # a branch the variant lacks, or one with no feature vector (early fusion's raw cloud)
        removal[branch] = removal_method(policy, branch)
        features, rgb_off, geometry_off = dict(branches), rgb_absent, geometry_absent
        if removal[branch] == "absent_token" and branch == "state":
            features["state"] = encoder.state_encoder.absent.expand_as(branches["state"])
        elif removal[branch] == "absent_token":
            everything = torch.ones_like(rgb_absent)
            rgb_off, geometry_off = (everything, geometry_absent) if branch == "rgb" else (rgb_absent, everything)
        else:
            features[branch] = branches[branch].mean(dim=0, keepdim=True).expand_as(branches[branch])
        changes[branch] = _chunk_distance(full, sample(features, rgb_off, geometry_off, noise))
    camera_means = {branch: branches[branch].mean(dim=0, keepdim=True).expand_as(branches[branch])
                    for branch in encoder.feature_branches}
    vision = _chunk_distance(full, sample({**branches, **camera_means}, rgb_absent, geometry_absent, noise))
    return Reliance(
        rgb=changes["rgb"], geometry=changes["geometry"], state=changes["state"], vision=vision,
        noise=_chunk_distance(full, sample(branches, rgb_absent, geometry_absent, other_noise)),
        removal=removal, frames=batch_size,
    )


def demonstrated_spread(chunks: Tensor) -> float:
    """``demonstrated``: mean RMS distance of demonstrated (B, n_action_steps, A) normalized chunks from their mean."""
    return _chunk_distance(chunks, chunks.mean(dim=0, keepdim=True).expand_as(chunks))


def _condition_parts(policy: VGDPPolicy, window: dict[str, Tensor]) -> dict[str, Tensor]:
    """The "state" and "camera" parts of the condition the diffusion head receives, (B, n_obs_steps * width) each."""
    policy.eval()
    window = policy.with_validity(window)
    encoder = policy.inference_model.observation_encoder
    rgb_absent, geometry_absent = policy.absent_branches(window)
    branches = encoder.encode_branches(window)
    camera = encoder.fuse_modalities(branches, rgb_absent, geometry_absent)
    return {"state": branches["state"].flatten(start_dim=1), "camera": camera.flatten(start_dim=1)}


@torch.no_grad()
def camera_features(policy: VGDPPolicy, window: dict[str, Tensor]) -> Tensor:
    """The fused camera feature the diffusion head is conditioned on, (B, n_obs_steps * width)."""
    return _condition_parts(policy, window)["camera"]


@torch.no_grad()
def condition_scale(policy: VGDPPolicy, window: dict[str, Tensor]) -> dict[str, dict[str, float]]:
    """``magnitude`` and ``variation`` (module docstring) of the state and camera parts over ``window``'s frames."""
    scale = {}
    for name, part in _condition_parts(policy, window).items():
        deviation = part - part.mean(dim=0, keepdim=True)
        scale[name] = {"magnitude": part.pow(2).sum(dim=1).mean().sqrt().item(),
                       "variation": deviation.pow(2).sum(dim=1).mean().sqrt().item(), "width": part.shape[1]}
    return scale


def opening_probe_r2(features: Tensor, targets: Tensor, ridge: float = 10.0) -> float:
    """Leave-one-out R² of ridge regression from standardized ``features`` (N, F) to ``targets`` (N, ...)."""
    targets = targets.flatten(start_dim=1).double()
    features = features.double()
    predictions = torch.empty_like(targets)
    for held_out in range(features.shape[0]):
        keep = torch.arange(features.shape[0]) != held_out
        mean, std = features[keep].mean(dim=0), features[keep].std(dim=0).clamp_min(1e-6)
        inputs, target_mean = (features[keep] - mean) / std, targets[keep].mean(dim=0)
        # Dual form: N x N instead of F x F, as there are far fewer episodes than feature dimensions.
        kernel = inputs @ inputs.T + ridge * torch.eye(inputs.shape[0], dtype=inputs.dtype)
        weights = torch.linalg.solve(kernel, targets[keep] - target_mean)
        predictions[held_out] = ((features[held_out] - mean) / std) @ inputs.T @ weights + target_mean
    residual = (predictions - targets).pow(2).sum()
    return 1.0 - (residual / (targets - targets.mean(dim=0)).pow(2).sum()).item()
