"""The colour task's follow-up presets (issue 19): the controlled runs, the fused-feature LayerNorm, the L2 budget."""

import pytest
import torch
from policy_helpers import small_config, training_batch

from lerobot_vgdp.policy.configuration_vgdp import VGDPConfig
from lerobot_vgdp.policy.fusion import ComplementarityAwareFusion
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy
from lerobot_vgdp.study.preset import load_preset
from lerobot_vgdp.study.report import paper_row


@pytest.mark.parametrize("attention", [True, False])
def test_the_fused_feature_norm_puts_every_token_at_unit_scale_whatever_its_inputs_scale(attention):
    torch.manual_seed(0)
    fusion = ComplementarityAwareFusion(12, 6, 8, attention=attention, residual=True, num_heads=2, dropout=0.0,
                                        output_norm=True)
    present = torch.zeros(3, dtype=torch.bool)
    rgb, geometry = torch.rand(3, 2, 12), torch.rand(3, 2, 6)
    for scale in (1.0, 40.0):
        fused = fusion(scale * rgb, scale * geometry, present, present)
        torch.testing.assert_close(fused.mean(-1), torch.zeros(3, 2), atol=1e-5, rtol=0)
        torch.testing.assert_close(fused.var(-1, unbiased=False), torch.ones(3, 2), atol=1e-3, rtol=0)
    plain = ComplementarityAwareFusion(12, 6, 8, attention=attention, residual=True, num_heads=2, dropout=0.0)
    assert plain(40.0 * rgb, 40.0 * geometry, present, present).var(-1).min() > 2.0


def test_the_norm_is_trained_with_the_policy_and_checkpoints_without_it_keep_their_keys():
    torch.manual_seed(0)
    policy = VGDPPolicy(small_config(fusion_output_norm=True))
    policy.train()
    loss, _ = policy.forward(training_batch(policy.config))
    loss.backward()
    norm = policy.model.observation_encoder.fusion.output_norm
    assert norm.weight.grad is not None and norm.weight.grad.abs().sum() > 0
    assert "LayerNorm on the fused feature" in policy.config.encoder_class.describe(policy.config)
    plain_keys = set(VGDPPolicy(small_config()).state_dict())
    assert not any("output_norm" in key for key in plain_keys)
    assert set(policy.state_dict()) - plain_keys == {
        f"{model}.observation_encoder.fusion.output_norm.{name}"
        for model in ("model", "ema_model") for name in ("weight", "bias")}


@pytest.mark.parametrize("switches", [{"encoder": "rgb"}, {"encoder": "pointcloud"}, {"fusion": "early"}])
def test_the_norm_is_refused_where_there_is_no_fused_feature_to_normalize(switches):
    with pytest.raises(ValueError, match=f"fusion_output_norm.*{list(switches.values())[0]}"):
        VGDPConfig(fusion_output_norm=True, **switches)


def test_the_controls_are_not_rows_of_the_paper():
    assert paper_row({"policy": {"type": "vgdp", "fusion_output_norm": True}}) is None
    assert paper_row({"policy": {"type": "vgdp", "modality_dropout_p": 0.1}}) is None
    assert paper_row({"policy": {"type": "vgdp", "modality_dropout_p": 0.2}}) == "VGDP"
    no_dropout = {"type": "vgdp", "modality_dropout": False, "modality_dropout_p": 0.1}  # p unused: no dropout
    assert paper_row({"policy": no_dropout}) == "w/o Dropout"
    assert paper_row({"policy": {"type": "vgdp", "fusion": "concat", "modality_dropout_p": 0.1}}) is None


def test_the_colour_controls_change_one_thing_each_from_the_robustness_presets_vgdp():
    robustness, controls = load_preset("cpu_robustness"), load_preset("cpu_colour_controls")
    assert (controls.demos, controls.eval, controls.reliance) == (robustness.demos, robustness.eval,
                                                                 robustness.reliance)
    assert (controls.train.steps, controls.train.seed, controls.train.args) == (
        robustness.train.steps, robustness.train.seed, robustness.train.args)
    assert {(run.task, run.level, run.depth_noise, run.seed) for run in controls.runs()} == {
        ("press_red_button", 0, "none", 1000)}
    vgdp = robustness.policies["vgdp"]
    assert set(controls.policies) == {"vgdp_half_dropout", "vgdp_fused_norm"}
    for name, change in (("vgdp_half_dropout", "--policy.modality_dropout_p=0.1"),
                         ("vgdp_fused_norm", "--policy.fusion_output_norm=true")):
        spec = controls.policies[name]
        assert spec.config == vgdp.config and spec.args == (*vgdp.args, change)


def test_the_colour_task_at_l2_gets_twice_the_budget_for_all_four_policies_alike():
    robustness, longer = load_preset("cpu_robustness"), load_preset("cpu_colour_l2")
    assert (longer.demos, longer.eval, longer.reliance) == (robustness.demos, robustness.eval, robustness.reliance)
    assert longer.train.steps == 2 * robustness.train.steps
    assert (longer.train.seed, longer.train.args) == (robustness.train.seed, robustness.train.args)
    assert longer.policies == robustness.policies
    assert {(run.policy, run.task, run.level, run.depth_noise, run.seed) for run in longer.runs()} == {
        (policy, "press_red_button", 2, "none", 1000) for policy in robustness.policies}


def test_the_longer_colour_control_changes_only_the_steps_of_the_robustness_presets_vgdp():
    robustness, longer = load_preset("cpu_robustness"), load_preset("cpu_colour_longer")
    assert (longer.demos, longer.eval, longer.reliance) == (robustness.demos, robustness.eval, robustness.reliance)
    assert (longer.train.steps, longer.train.seed, longer.train.args) == (
        robustness.train.steps, robustness.train.seed, robustness.train.args)
    assert longer.policies["vgdp_3000_steps"] == robustness.policies["vgdp"]
    assert [(run.policy, run.task, run.level, run.depth_noise, run.seed, longer.steps_of(run))
            for run in longer.runs()] == [("vgdp_3000_steps", "press_red_button", 0, "none", 1000, 3000)]
    assert set(longer.baseline.policies) <= set(robustness.policies)
