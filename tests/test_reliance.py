"""Modality reliance on constructed policies whose answer is known: a disconnected branch has zero reliance."""

import pytest
import torch
from policy_helpers import small_config, training_batch

from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy
from lerobot_vgdp.policy.reliance import (
    camera_features,
    condition_scale,
    demonstrated_spread,
    measure_reliance,
    opening_probe_r2,
    removal_method,
)


def window_of(policy: VGDPPolicy, batch_size: int = 6) -> dict[str, torch.Tensor]:
    batch = training_batch(policy.config, batch_size=batch_size, seed=1)
    return {k: v for k, v in batch.items() if k.startswith("observation.")}


def disconnect(projection: torch.nn.Linear, *absent: torch.nn.Parameter) -> None:
    """Makes a branch's contribution constant: its projection into the shared space (and absent token) is zero."""
    with torch.no_grad():
        projection.weight.zero_()
        projection.bias.zero_()
        for token in absent:
            token.zero_()


def policy_of(seed: int = 0, **overrides) -> VGDPPolicy:
    torch.manual_seed(seed)
    return VGDPPolicy(small_config(use_ema=False, num_inference_steps=3, **overrides)).eval()


@pytest.mark.parametrize(("disconnected", "connected"), [("geometry", "rgb"), ("rgb", "geometry")])
def test_a_disconnected_fusion_branch_has_zero_reliance(disconnected, connected):
    policy = policy_of()
    fusion = policy.model.observation_encoder.fusion
    disconnect(getattr(fusion, f"project_{disconnected}"), getattr(fusion, f"absent_{disconnected}"))
    reliance = measure_reliance(policy, window_of(policy))
    assert getattr(reliance, disconnected) == 0.0
    assert getattr(reliance, connected) > 1e-3 and reliance.state > 1e-3 and reliance.noise > 1e-2
    assert reliance.vision > 1e-3  # the connected branch still carries camera information
    assert reliance.removal == {"rgb": "absent_token", "geometry": "absent_token", "state": "mean_feature"}


def test_disconnected_state_has_zero_state_reliance_and_noise_is_measured_apart():
    policy = policy_of()
    state_out = policy.model.observation_encoder.state_encoder.net[-1]
    with torch.no_grad():
        state_out.weight.zero_()  # the state feature is its bias: the same for every frame
    reliance = measure_reliance(policy, window_of(policy))
    assert reliance.state < 1e-5 and reliance.rgb > 1e-3  # a mean of equal features is equal up to rounding
    assert measure_reliance(policy, window_of(policy), seed=1).noise != reliance.noise  # other draws, other spread


def test_a_policy_blind_to_both_camera_branches_has_zero_vision_reliance():
    policy = policy_of(modality_dropout=False)
    fusion = policy.model.observation_encoder.fusion
    disconnect(fusion.project_rgb, fusion.absent_rgb)
    disconnect(fusion.project_geometry, fusion.absent_geometry)
    reliance = measure_reliance(policy, window_of(policy))
    assert reliance.vision < 1e-5 and reliance.rgb < 1e-5 and reliance.geometry < 1e-5 and reliance.state > 1e-3


def test_same_seed_gives_the_same_numbers():
    policy = policy_of()
    assert measure_reliance(policy, window_of(policy), seed=3) == measure_reliance(policy, window_of(policy), seed=3)


@pytest.mark.parametrize(
    ("overrides", "expected"),
    [
        ({"modality_dropout": False}, {"rgb": "mean_feature", "geometry": "mean_feature", "state": "mean_feature"}),
        ({"encoder": "rgb"}, {"rgb": "mean_feature", "state": "mean_feature"}),
        ({"encoder": "pointcloud"}, {"geometry": "mean_feature", "state": "mean_feature"}),
        ({"fusion": "early"}, {"rgb": "absent_token", "state": "mean_feature"}),
    ],
)
def test_variants_remove_a_branch_the_way_they_were_trained_to_lack_it(overrides, expected):
    policy = policy_of(**overrides)
    reliance = measure_reliance(policy, window_of(policy))
    assert reliance.removal == expected
    assert {name for name in ("rgb", "geometry") if getattr(reliance, name) is not None} == set(expected) - {"state"}
    assert all(removal_method(policy, branch) == method for branch, method in expected.items())


def test_single_modality_baseline_with_a_constant_feature_has_zero_reliance_on_it():
    policy = policy_of(encoder="pointcloud")
    head = policy.model.observation_encoder.point_encoder.head[0]
    with torch.no_grad():
        head.weight.zero_()  # after the LayerNorm the DP3 feature is its (constant) bias
    assert measure_reliance(policy, window_of(policy)).geometry < 1e-5


def test_demonstrated_spread_is_the_rms_distance_of_each_chunk_from_their_mean():
    chunks = torch.zeros(4, 3, 2)
    assert demonstrated_spread(chunks) == 0.0
    chunks[:2], chunks[2:] = 0.5, -0.5
    assert demonstrated_spread(chunks) == pytest.approx(0.5)
    chunks[0, 0, 0] = 0.5 + 12 * 0.1  # one action of one chunk off by 1.2: its chunk's RMS grows
    assert demonstrated_spread(chunks) > 0.5


def test_opening_probe_finds_a_linear_readout_and_not_noise():
    generator = torch.Generator().manual_seed(0)
    scene = torch.randn(40, 3, generator=generator)  # e.g. a box pose, seen through a wide feature
    features = scene @ torch.randn(3, 64, generator=generator) + 0.01 * torch.randn(40, 64, generator=generator)
    linear = torch.einsum("ns,sab->nab", scene, torch.randn(3, 3, 2, generator=generator))
    assert opening_probe_r2(features, linear, ridge=1e-2) > 0.99
    unrelated = torch.randn(40, 3, 2, generator=generator)
    assert opening_probe_r2(features, unrelated) < 0.1


def test_camera_features_are_what_the_head_is_conditioned_on():
    policy = policy_of()
    window = window_of(policy)
    features = camera_features(policy, window)
    encoder = policy.model.observation_encoder
    validity = policy.with_validity(window)
    conditioning = encoder(validity, *policy.absent_branches(validity)).view(6, policy.config.n_obs_steps, -1)
    state_width = encoder.state_encoder.feature_dim
    torch.testing.assert_close(features, conditioning[..., state_width:].flatten(start_dim=1))


def test_condition_scale_is_the_size_of_the_state_and_camera_parts_and_of_their_variation_across_frames():
    policy = policy_of()
    window = window_of(policy)
    scale = condition_scale(policy, window)
    camera = camera_features(policy, window)
    assert scale["camera"]["width"] == camera.shape[1]
    assert scale["camera"]["magnitude"] == pytest.approx(camera.norm(dim=1).pow(2).mean().sqrt().item(), rel=1e-5)
    deviation = camera - camera.mean(dim=0)
    assert scale["camera"]["variation"] == pytest.approx(deviation.norm(dim=1).pow(2).mean().sqrt().item(), rel=1e-5)
    assert 0 < scale["camera"]["variation"] < scale["camera"]["magnitude"]

    same_frame = {key: value[:1].expand_as(value).clone() for key, value in window.items()}
    repeated = condition_scale(policy, same_frame)
    assert repeated["state"]["variation"] == pytest.approx(0.0, abs=1e-5)
    assert repeated["camera"]["variation"] == pytest.approx(0.0, abs=1e-5)
    assert repeated["state"]["magnitude"] > 0 and repeated["camera"]["magnitude"] > 0

    doubled = {**window, "observation.state": window["observation.state"] * 2}  # the state part alone changes
    assert condition_scale(policy, doubled)["camera"] == pytest.approx(scale["camera"])
    assert condition_scale(policy, doubled)["state"]["variation"] != pytest.approx(scale["state"]["variation"])
