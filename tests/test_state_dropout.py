"""State dropout (`state_dropout_p`): the robot-state feature replaced by a learned absent one in training."""

import pytest
import torch
from policy_helpers import mean_training_stats, small_config, training_batch

from lerobot_vgdp.policy.configuration_vgdp import VGDPConfig
from lerobot_vgdp.policy.encoders import StateEncoder
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy
from lerobot_vgdp.policy.reliance import measure_reliance, removal_method
from lerobot_vgdp.study.report import paper_row


def test_a_dropped_state_is_replaced_by_the_absent_feature():
    torch.manual_seed(0)
    encoder = StateEncoder(8, 16, droppable=True)
    dropped = torch.tensor([True, False, False])
    first, second = encoder(torch.rand(3, 2, 8), dropped), encoder(torch.rand(3, 2, 8), dropped)
    torch.testing.assert_close(first[0], encoder.absent.expand(2, 16))  # sample 0 ignores its state
    torch.testing.assert_close(first[0], second[0])
    assert not torch.allclose(first[1], second[1])
    assert not hasattr(StateEncoder(8, 16), "absent")  # checkpoints without state dropout keep their keys


def test_policy_drops_the_state_at_its_rate_only_in_training():
    torch.manual_seed(0)
    policy = VGDPPolicy(small_config(state_dropout_p=0.5))
    batch = training_batch(policy.config, batch_size=100)
    rates = mean_training_stats(policy, batch)  # 400 draws; the modality dropout keeps its own rate
    assert abs(rates["state_dropped"] - 0.5) < 0.1 and abs(rates["rgb_dropped"] - 0.2) < 0.08
    policy.eval()
    assert "state_dropped" not in policy.forward(batch)[1]
    keys = policy.state_dict()
    assert any(key.endswith("state_encoder.absent") for key in keys)
    assert not any(key.endswith("state_encoder.absent") for key in VGDPPolicy(small_config()).state_dict())


def test_the_dropped_state_cannot_reach_the_condition():
    torch.manual_seed(0)
    policy = VGDPPolicy(small_config(state_dropout_p=0.5)).eval()
    encoder = policy.model.observation_encoder
    batch = training_batch(policy.config, batch_size=3)
    other = {**batch, "observation.state": torch.rand_like(batch["observation.state"])}
    absent = torch.zeros(3, dtype=torch.bool)
    dropped = torch.tensor([True, False, False])
    window, other_window = policy.with_validity(batch), policy.with_validity(other)
    cond, other_cond = (encoder(w, absent, absent, dropped) for w in (window, other_window))
    torch.testing.assert_close(cond[0], other_cond[0])
    assert not torch.allclose(cond[1], other_cond[1])


def test_reliance_removes_a_dropout_trained_state_by_its_absent_feature():
    torch.manual_seed(0)
    policy = VGDPPolicy(small_config(state_dropout_p=0.2, use_ema=False, num_inference_steps=3)).eval()
    assert removal_method(policy, "state") == "absent_token"
    window = {k: v for k, v in training_batch(policy.config, batch_size=6, seed=1).items()
              if k.startswith("observation.")}
    assert measure_reliance(policy, window).state > 1e-3
    assert removal_method(VGDPPolicy(small_config()), "state") == "mean_feature"


def test_state_dropout_is_checked_and_is_not_a_paper_row():
    with pytest.raises(ValueError, match="state_dropout_p"):
        VGDPConfig(state_dropout_p=1.0)
    assert paper_row({"policy": {"type": "vgdp", "state_dropout_p": 0.2}}) is None
    assert paper_row({"policy": {"type": "vgdp", "state_dropout_p": 0.0}}) == "VGDP"
