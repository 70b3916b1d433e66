"""Observation-encoder variants are objects: one defined here, outside the policy's files, trains and acts; the
policy's processors give each variant only the depth steps it reads."""

import json

import pytest
import torch
from policy_helpers import DEPTH_KEY, RGB_KEY, online_frame, small_config, training_batch
from torch import nn

from lerobot_vgdp.constants import POINTCLOUD_KEY
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy, model_card_section
from lerobot_vgdp.policy.observation_encoder import ObservationEncoder, register_encoder, registered_encoders
from lerobot_vgdp.policy.processor_vgdp import make_vgdp_pre_post_processors


@register_encoder("test_centroid")
class CentroidEncoder(ObservationEncoder):
    """A toy geometric baseline: the centroid and spread of the point cloud through an MLP."""

    modalities = frozenset({"pointcloud"})
    feature_branches = ("geometry",)

    def __init__(self, config):
        super().__init__(config)
        self.centroid_mlp = nn.Sequential(nn.Linear(6, 32), nn.ReLU(), nn.Linear(32, 32))
        self.modality_dim = 32

    @classmethod
    def describe(cls, config) -> str:
        return "a point-cloud centroid baseline (test)"

    def encode_modalities(self, batch, absent):
        points = batch[POINTCLOUD_KEY]
        return {"geometry": self.centroid_mlp(torch.cat([points.mean(dim=-2), points.std(dim=-2)], dim=-1))}

    def fuse_modalities(self, branches, rgb_absent, geometry_absent):
        return branches["geometry"]

    def check_usable(self, rgb_absent, geometry_absent):
        if geometry_absent.any():
            raise ValueError("test_centroid needs a point cloud.")
        return []


def test_a_variant_registered_outside_the_policy_trains_and_acts():
    assert "test_centroid" in registered_encoders()
    policy = VGDPPolicy(small_config(encoder="test_centroid", num_inference_steps=2))
    assert isinstance(policy.model.observation_encoder, CentroidEncoder)
    assert policy.config.uses_pointcloud and not policy.config.uses_rgb
    batch = training_batch(policy.config)
    del batch["observation.images.front"]  # it reads no camera
    optimizer = torch.optim.Adam(policy.get_optim_params(), lr=1e-3)
    policy.train()
    before = [p.detach().clone() for p in policy.model.observation_encoder.centroid_mlp.parameters()]
    loss, _ = policy.forward(batch)
    loss.backward()
    optimizer.step()
    after = policy.model.observation_encoder.centroid_mlp.parameters()
    assert any(not torch.equal(b, p) for b, p in zip(before, after, strict=True))
    policy.eval()
    action = policy.select_action(online_frame(batch))
    assert action.shape == (4, 8) and torch.isfinite(action).all()
    assert "This checkpoint is a point-cloud centroid baseline (test)" in model_card_section(policy.config)
    with pytest.raises(ValueError, match="test_centroid needs a point cloud"):
        policy.reset()
        frame = online_frame(batch)
        frame["observation.pointcloud_is_valid"] = torch.zeros(4, dtype=torch.bool)
        policy.select_action(frame)


def test_unknown_encoder_or_fusion_lists_the_registered_ones():
    with pytest.raises(ValueError, match=r"`encoder` must be one of \[.*'pointcloud'.*'rgb'.*'vgdp'"):
        small_config(encoder="vit_rgbd")
    with pytest.raises(ValueError, match=r"`fusion` must be one of \['concat', 'cross_attention', 'early'\]"):
        small_config(fusion="film")


@pytest.mark.parametrize(
    ("overrides", "steps"),
    [
        ({}, ["vgdp_unpack_depth", "vgdp_check_input_shapes", "vgdp_depth_to_metres", "vgdp_depth_to_pointcloud"]),
        ({"encoder": "rgbd"}, ["vgdp_unpack_depth", "vgdp_check_input_shapes", "vgdp_depth_to_metres"]),
        ({"encoder": "rgb"}, ["vgdp_check_input_shapes"]),
        ({"encoder": "pointcloud"}, ["vgdp_unpack_depth", "vgdp_check_input_shapes", "vgdp_depth_to_metres",
                                     "vgdp_depth_to_pointcloud"]),
    ],
)
def test_each_variant_gets_only_the_depth_steps_it_reads(tmp_path, overrides, steps):
    preprocessor, _ = make_vgdp_pre_post_processors(small_config(**overrides))
    preprocessor.save_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    saved = json.loads((tmp_path / "policy_preprocessor.json").read_text())["steps"]
    assert [s["registry_name"] for s in saved if s.get("registry_name", "").startswith("vgdp_")] == steps


def test_samples_whose_branch_is_dropped_skip_its_encoder_and_change_no_loss_or_gradient(monkeypatch):
    """The fusion replaces a dropped branch's feature by its absent embedding, so its encoder is run only on the
    other samples; loss and every gradient equal those of encoding the whole batch."""
    policy = VGDPPolicy(small_config(num_inference_steps=2, modality_dropout_p=0.4))
    batch = training_batch(policy.config, batch_size=12)
    encoded_rows = {}
    for module in (policy.model.observation_encoder.image_encoder, policy.model.observation_encoder.point_encoder):
        module.register_forward_hook(lambda m, inputs, output: encoded_rows.setdefault(type(m).__name__, []).append(
            inputs[0].shape[0]))

    def loss_and_gradients():
        policy.training_randomness.forwards.zero_()  # the same dropout draws each time
        policy.zero_grad()
        policy.train()
        loss, stats = policy.forward(dict(batch))
        loss.backward()
        gradients = {n: p.grad.clone() for n, p in policy.model.named_parameters() if p.grad is not None}
        return loss.detach(), stats, gradients

    loss, stats, gradients = loss_and_gradients()
    assert 0 < stats["rgb_dropped"] < 1 and 0 < stats["geometry_dropped"] < 1, "the draw must drop some samples"
    frames = 12 * policy.config.n_obs_steps
    assert encoded_rows["ResNetImageEncoder"][-1] == round(frames * (1 - stats["rgb_dropped"]))
    assert encoded_rows["DP3PointEncoder"][-1] == round(frames * (1 - stats["geometry_dropped"]))
    encode_all = ObservationEncoder.encode_present
    monkeypatch.setattr(ObservationEncoder, "encode_present", staticmethod(lambda e, x, a: encode_all(e, x, None)))
    reference_loss, _, reference = loss_and_gradients()
    assert encoded_rows["ResNetImageEncoder"][-1] == frames
    torch.testing.assert_close(loss, reference_loss, rtol=1e-6, atol=1e-7)
    assert gradients.keys() == reference.keys()
    for name, gradient in reference.items():
        torch.testing.assert_close(gradients[name], gradient, rtol=1e-5, atol=1e-6, msg=name)


BRANCH_INPUTS = {"rgb": (RGB_KEY,), "depth": (DEPTH_KEY,), "pointcloud": (POINTCLOUD_KEY,)}
BRANCH_MODULES = {"rgb": "image_encoder", "depth": "image_encoder", "pointcloud": "point_encoder"}


@pytest.mark.parametrize(("encoder", "fusion"), [("vgdp", "cross_attention"), ("vgdp", "concat"), ("vgdp", "early"),
                                                 ("rgb", "cross_attention"), ("rgbd", "cross_attention"),
                                                 ("pointcloud", "cross_attention")])
def test_every_modality_a_variant_reads_steers_its_action(encoder, fusion):
    """A gradient reaches the parameters of each branch the variant declares, and changing that branch's input
    (alone) changes the action chunk drawn from the same noise: a branch whose feature is cut off fails both."""
    torch.manual_seed(0)
    policy = VGDPPolicy(small_config(encoder=encoder, fusion=fusion, modality_dropout=False, num_inference_steps=2))
    batch = training_batch(policy.config)
    policy.train()
    policy.forward(dict(batch))[0].backward()
    model = policy.model.observation_encoder
    for modality in policy.config.encoder_class.modalities:
        module = getattr(model, BRANCH_MODULES[modality], None) or model.fusion.point_encoder
        gradients = [p.grad for p in module.parameters() if p.grad is not None]
        if modality == "depth":  # the RGB-D ResNet's first convolution: the weights of its depth channel
            gradients = [model.image_encoder.backbone.conv1.weight.grad[:, 3:]]
        assert gradients and any(g.abs().sum() > 0 for g in gradients), f"no gradient reaches {modality}"

    policy.eval()
    window = {k: v for k, v in batch.items() if k not in ("action", "action_is_pad")}
    noise = torch.randn(4, policy.config.horizon, 8, generator=torch.Generator().manual_seed(1))
    reference = policy.predict_action_chunk(dict(window), noise=noise.clone())
    for modality in policy.config.encoder_class.modalities:
        changed = dict(window)
        for key in BRANCH_INPUTS[modality]:
            changed[key] = window[key].roll(1, dims=0)  # another sample's input for this branch only
        moved = (policy.predict_action_chunk(changed, noise=noise.clone()) - reference).abs().max()
        assert moved > 1e-4, f"the {modality} input does not steer the action of encoder={encoder}/{fusion}"
