"""Unit tests of the VGDP model: encoders, fusion and modality dropout, every ablation, EMA, missing modalities."""

import json
import logging

import pytest
import torch
from policy_helpers import IDENTITY, RGB_KEY, mean_training_stats, online_frame, small_config, training_batch

from lerobot_vgdp.constants import POINTCLOUD_KEY, POINTCLOUD_VALID_KEY
from lerobot_vgdp.geometry.camera import MissingCameraParamsError
from lerobot_vgdp.policy.configuration_vgdp import VGDPConfig
from lerobot_vgdp.policy.encoders import DP3PointEncoder, ResNetImageEncoder, StateEncoder
from lerobot_vgdp.policy.fusion import ComplementarityAwareFusion, sample_modality_dropout
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy

# The paper's Table II encoders and Table V ablations, as config switches on one head.
VARIANTS = {
    "vgdp": {},
    "vgdp_without_residual": {"fusion_residual": False},
    "vgdp_without_dropout": {"modality_dropout": False},
    "attention_to_concat": {"fusion": "concat"},
    "attention_to_early_fusion": {"fusion": "early"},
    "dp_rgb_only": {"encoder": "rgb"},
    "rgbd_resnet18": {"encoder": "rgbd"},
    "dp3_pointcloud_only": {"encoder": "pointcloud"},
    "vgdp_xyz_rgb_points": {"use_pointcloud_color": True},
}


def test_encoder_output_shapes():
    images = torch.rand(5, 3, 64, 64)
    resnet = ResNetImageEncoder(3, (64, 64), crop_ratio=0.9, pretrained_weights=None, use_group_norm=True)
    assert resnet(images).shape == (5, 512)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in resnet.modules())
    rgbd = ResNetImageEncoder(4, (64, 64), crop_ratio=1.0, pretrained_weights=None, use_group_norm=True)
    assert rgbd(torch.rand(2, 4, 64, 64)).shape == (2, 512)
    dp3 = DP3PointEncoder(3, (64, 128, 256), 64)
    assert dp3(torch.rand(5, 4096, 3)).shape == (5, 64)
    assert [m.out_features for m in dp3.modules() if isinstance(m, torch.nn.Linear)] == [64, 128, 256, 64]
    assert StateEncoder(8, 64)(torch.rand(5, 8)).shape == (5, 64)


def test_dp3_encoder_is_permutation_invariant():
    dp3 = DP3PointEncoder(3, (16, 32), 8).eval()
    points = torch.rand(2, 100, 3)
    torch.testing.assert_close(dp3(points), dp3(points[:, torch.randperm(100)]))


def test_modality_dropout_rate_per_branch_and_never_both():
    torch.manual_seed(0)
    drop_rgb, drop_geometry = sample_modality_dropout(200_000, 0.2, torch.device("cpu"))
    assert abs(drop_rgb.float().mean().item() - 0.2) < 0.005
    assert abs(drop_geometry.float().mean().item() - 0.2) < 0.005
    assert not (drop_rgb & drop_geometry).any()


def test_policy_applies_modality_dropout_only_in_training():
    torch.manual_seed(0)
    policy = VGDPPolicy(small_config())
    batch = training_batch(policy.config, batch_size=100)
    rates = mean_training_stats(policy, batch)  # 400 draws: the standard error of each rate is 0.02
    assert abs(rates["rgb_dropped"] - 0.2) < 0.08 and abs(rates["geometry_dropped"] - 0.2) < 0.08
    policy.eval()
    assert policy.forward(batch)[1] == {"rgb_dropped": 0.0, "geometry_dropped": 0.0}


def test_dropped_branch_is_replaced_by_its_absent_embedding():
    fusion = ComplementarityAwareFusion(12, 6, 8, attention=True, residual=True, num_heads=2, dropout=0.0)
    rgb, geometry = torch.rand(3, 2, 12), torch.rand(3, 2, 6)
    absent = torch.tensor([True, False, False])
    present = torch.zeros(3, dtype=torch.bool)
    fused = fusion(rgb, geometry, absent, present)
    fused_other_rgb = fusion(torch.rand(3, 2, 12), geometry, absent, present)
    # Sample 0 ignores its RGB input entirely; the others depend on it.
    torch.testing.assert_close(fused[0], fused_other_rgb[0])
    assert not torch.allclose(fused[1], fused_other_rgb[1])


def test_fusion_has_no_dropout_in_eval():
    policy = VGDPPolicy(small_config(fusion_dropout=0.5)).eval()
    batch = training_batch(policy.config)
    encoder = policy.model.observation_encoder
    no = torch.zeros(4, dtype=torch.bool)
    torch.testing.assert_close(encoder(batch, no, no), encoder(batch, no, no))


@pytest.mark.parametrize("variant", VARIANTS)
def test_every_variant_builds_trains_and_acts(variant):
    torch.manual_seed(0)
    policy = VGDPPolicy(small_config(**VARIANTS[variant]))
    batch = training_batch(policy.config)
    if policy.config.use_pointcloud_color:
        batch[POINTCLOUD_KEY] = torch.rand(4, 2, 64, 6)
    policy.train()
    loss, _ = policy.forward(batch)
    loss.backward()
    assert torch.isfinite(loss)
    encoder_grads = [p.grad for p in policy.model.observation_encoder.parameters() if p.grad is not None]
    assert encoder_grads and any(g.abs().sum() > 0 for g in encoder_grads)
    policy.update()
    policy.eval()
    policy.reset()
    action = policy.select_action(online_frame(batch))
    assert action.shape == (4, 8) and torch.isfinite(action).all()


def test_action_queue_replans_every_n_action_steps():
    policy = VGDPPolicy(small_config()).eval()
    frame = online_frame(training_batch(policy.config))
    calls = []
    original = policy._predict_chunk
    policy._predict_chunk = lambda window, noise: calls.append(window) or original(window, noise)
    for _ in range(2 * policy.config.n_action_steps + 1):
        policy.select_action(frame)
    assert len(calls) == 3
    assert calls[0]["observation.state"].shape[1] == policy.config.n_obs_steps


def test_ema_first_update_copies_then_averages():
    policy = VGDPPolicy(small_config())
    param = next(policy.model.parameters())
    ema_param = next(policy.ema_model.parameters())
    with torch.no_grad():
        param.add_(1.0)
    policy.update()  # decay 0 at the first update: a copy
    torch.testing.assert_close(ema_param, param)
    with torch.no_grad():
        param.add_(1.0)
    before = ema_param.clone()
    policy.update()
    assert (ema_param - before).abs().sum() > 0 and not torch.allclose(ema_param, param)
    assert policy.inference_model is policy.ema_model


def test_ema_copies_batchnorm_statistics():
    policy = VGDPPolicy(small_config(use_group_norm=False)).train()  # BatchNorm kept, as with pretrained weights
    policy.forward(training_batch(policy.config))
    policy.update()
    pairs = zip(policy.ema_model.named_buffers(), policy.model.buffers(), strict=True)
    running_means = [(e, m) for (name, e), m in pairs if name.endswith("running_mean")]
    assert running_means and all(torch.equal(e, m) and m.abs().sum() > 0 for e, m in running_means)


def test_dp3s_horizon_of_four_trains_and_acts_on_a_three_level_unet():
    # LeRobot's UNet halves the sequence between levels only: 4 -> 2 -> 1 on three levels (DP3: 4 predicted, 3 run)
    policy = VGDPPolicy(small_config(down_dims=(16, 32, 64), horizon=4, n_action_steps=3))
    assert torch.isfinite(policy.forward(training_batch(policy.config))[0])
    action = policy.eval().select_action(online_frame(training_batch(policy.config)))
    assert action.shape == (4, 8) and len(policy._queues["action"]) == 2


def test_select_action_without_point_cloud_uses_the_dropout_path_and_logs_once(caplog):
    policy = VGDPPolicy(small_config()).eval()
    frame = online_frame(training_batch(policy.config))
    frame[POINTCLOUD_VALID_KEY] = torch.zeros(4, dtype=torch.bool)
    noise = torch.randn(4, policy.config.horizon, 8)
    with caplog.at_level(logging.WARNING):
        first = policy.select_action(dict(frame), noise=noise)
        policy.reset()
        frame[POINTCLOUD_KEY] = torch.rand_like(frame[POINTCLOUD_KEY])  # content of an invalid cloud is ignored
        second = policy.select_action(dict(frame), noise=noise)
    torch.testing.assert_close(first, second)
    assert sum("missing or invalid" in r.message for r in caplog.records) == 1


def test_select_action_without_rgb_camera():
    policy = VGDPPolicy(small_config()).eval()
    frame = online_frame(training_batch(policy.config))
    del frame[RGB_KEY]
    assert policy.select_action(frame).shape == (4, 8)


def test_both_modalities_missing_is_an_error():
    policy = VGDPPolicy(small_config()).eval()
    frame = online_frame(training_batch(policy.config))
    del frame[RGB_KEY]
    frame[POINTCLOUD_VALID_KEY] = torch.zeros(4, dtype=torch.bool)
    with pytest.raises(ValueError, match="Both the RGB image"):
        policy.select_action(frame)


def test_single_modality_baseline_refuses_missing_input():
    policy = VGDPPolicy(small_config(encoder="pointcloud")).eval()
    frame = online_frame(training_batch(policy.config))
    frame[POINTCLOUD_VALID_KEY] = torch.zeros(4, dtype=torch.bool)
    with pytest.raises(ValueError, match="encoder='pointcloud' needs points"):
        policy.select_action(frame)


def test_training_batch_errors_name_the_key():
    policy = VGDPPolicy(small_config())
    batch = training_batch(policy.config)
    del batch[POINTCLOUD_KEY]
    with pytest.raises(KeyError, match="observation.pointcloud"):
        policy.forward(batch)
    batch = training_batch(policy.config)
    batch["observation.state"][0, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="observation.state"):
        policy.forward(batch)
    batch = training_batch(policy.config)
    batch["observation.state"] = batch["observation.state"][:, :1]
    with pytest.raises(ValueError, match="n_obs_steps=2"):
        policy.forward(batch)


def test_config_errors():
    with pytest.raises(ValueError, match="encoder"):
        VGDPConfig(encoder="vit")
    with pytest.raises(ValueError, match="modality_dropout_p"):
        VGDPConfig(modality_dropout_p=0.7)
    with pytest.raises(ValueError, match=r"`horizon` \(10\) must be a multiple of 2\*\*\(len\(down_dims\) - 1\) = 4"):
        VGDPConfig(horizon=10)
    assert VGDPConfig(horizon=4, n_action_steps=3).horizon == 4  # DP3's horizon on the three-level UNet
    config = small_config()
    del config.input_features["observation.images.front_depth"]
    with pytest.raises(ValueError, match="front_depth"):
        VGDPPolicy(config)
    with pytest.raises(MissingCameraParamsError, match="vgdp-set-camera"):
        VGDPPolicy(small_config(camera_intrinsics=None))


def test_rgb_only_baseline_needs_no_depth_or_camera():
    config = small_config(encoder="rgb", camera_intrinsics=None, camera_extrinsics=None)
    del config.input_features["observation.images.front_depth"]
    policy = VGDPPolicy(config)
    batch = training_batch(config)
    del batch["observation.images.front_depth"], batch[POINTCLOUD_KEY]
    assert torch.isfinite(policy.forward(batch)[0])


def test_set_dataset_feature_metadata_copies_camera_params_and_explains_missing_ones():
    intrinsics = {"fx": 1.0, "fy": 1.0, "cx": 0.5, "cy": 0.5, "width": 2, "height": 2}
    features = {
        "observation.images.front": {"dtype": "video", "shape": [2, 2, 3]},
        "observation.images.front_depth": {"dtype": "video", "shape": [2, 2, 1], "info": {
            "is_depth_map": True, "camera_intrinsics": intrinsics,
            "camera_extrinsics": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.5], [0, 0, 0, 1]],
            "workspace_bounds": [[-1, -1, -1], [1, 1, 1]]}},
    }
    config = VGDPConfig(num_points=4)  # at most the 2x2 depth map's pixels
    config.set_dataset_feature_metadata(features)
    assert config.depth_key == "observation.images.front_depth"
    assert config.camera_intrinsics == intrinsics
    assert config.camera_extrinsics[2][3] == 0.5
    assert config.workspace_bounds == [[-1, -1, -1], [1, 1, 1]]
    del features["observation.images.front_depth"]["info"]["camera_extrinsics"]
    with pytest.raises(MissingCameraParamsError, match="vgdp-set-camera"):
        VGDPConfig().set_dataset_feature_metadata(features)


def dataset_features(depth_shape: list[int], intrinsics: dict) -> dict:
    return {
        "observation.images.front": {"dtype": "video", "shape": [*depth_shape[:2], 3]},
        "observation.images.front_depth": {"dtype": "video", "shape": depth_shape, "info": {
            "is_depth_map": True, "camera_intrinsics": intrinsics, "camera_extrinsics": IDENTITY}},
    }


def test_training_rejects_intrinsics_of_another_resolution_naming_both_sizes():
    vga = {"fx": 600.0, "fy": 600.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}
    with pytest.raises(ValueError, match=r"front_depth` is 64x64 \(W x H\) but its camera intrinsics are for "
                                         r"640x480: their aspect ratios differ(?s:.*)vgdp-set-camera"):
        VGDPConfig().set_dataset_feature_metadata(dataset_features([64, 64, 1], vga))
    with pytest.raises(ValueError, match="is 320x240 .* for 640x480: pass --policy.allow_depth_resize=true"):
        VGDPConfig().set_dataset_feature_metadata(dataset_features([240, 320, 1], vga))
    config = VGDPConfig(allow_depth_resize=True)
    config.set_dataset_feature_metadata(dataset_features([240, 320, 1], vga))
    assert config.camera_intrinsics == vga  # stored as given; the step rescales them per frame


def test_missing_depth_names_the_key_looked_for_the_visual_features_and_the_flag():
    features = {"observation.images.front": {"dtype": "video", "shape": [64, 64, 3]},
                "observation.images.wrist": {"dtype": "image", "shape": [64, 64, 3]},
                "observation.state": {"dtype": "float32", "shape": [8]}}
    with pytest.raises(ValueError) as error:
        VGDPConfig(image_key="observation.images.front").set_dataset_feature_metadata(features)
    message = str(error.value)
    assert "looked for the depth map `observation.images.front_depth`" in message
    assert "['observation.images.front', 'observation.images.wrist']" in message
    assert "--policy.depth_key=<key>" in message and "found no depth map" in message


def test_sample_prediction_regresses_the_clean_chunk():
    head = VGDPPolicy(small_config(encoder="pointcloud", prediction_type="sample")).model.head
    head.unet.forward = lambda noisy, timesteps, global_cond: torch.zeros_like(noisy)  # error = actions ** 2
    actions = torch.randn(2, 16, 8)
    assert torch.isclose(head.loss(torch.zeros(2, 1), actions, None), (actions**2).mean())
    assert head.sample(torch.zeros(3, 1)).shape == (3, 16, 8)
    with pytest.raises(ValueError, match="prediction_type"):
        small_config(prediction_type="v_prediction")


def test_diffusion_loss_is_the_mean_over_unpadded_actions():
    head = VGDPPolicy(small_config(encoder="pointcloud")).model.head
    head.unet.forward = lambda noisy, timesteps, global_cond: torch.zeros_like(noisy)  # error = noise ** 2
    actions = torch.randn(2, 16, 8)
    is_pad = torch.zeros(2, 16, dtype=torch.bool)
    is_pad[0, 10:] = True
    torch.manual_seed(3)
    loss = head.loss(torch.zeros(2, 1), actions, is_pad)
    torch.manual_seed(3)
    noise = torch.randn_like(actions)
    assert torch.isclose(loss, (noise**2)[~is_pad].mean())
    assert not torch.isclose(loss, (noise**2).mean())


def test_observations_of_another_shape_are_rejected_naming_key_expected_and_received(tmp_path):
    from lerobot.processor import PolicyProcessorPipeline

    from lerobot_vgdp.policy.input_check import InputShapeError
    from lerobot_vgdp.policy.processor_vgdp import make_vgdp_pre_post_processors

    policy = VGDPPolicy(small_config()).eval()
    frame = online_frame(training_batch(policy.config, batch_size=1))
    wrong_state = {**frame, "observation.state": frame["observation.state"][:, :7]}
    with pytest.raises(InputShapeError, match=r"`observation.state`: this checkpoint was trained on shape \(8,\) "
                                              r"per frame .* received \(7,\)"):
        policy.select_action(wrong_state)
    bigger = {**frame, RGB_KEY: torch.rand(1, 3, 48, 48)}
    with pytest.raises(InputShapeError, match=r"`observation.images.front`: .* shape \(3, 32, 32\) .* \(3, 48, 48\)"):
        policy.predict_action_chunk(bigger)
    batch = training_batch(policy.config)
    batch[RGB_KEY] = torch.rand(4, 2, 3, 48, 48)
    with pytest.raises(InputShapeError, match="observation.images.front"):
        policy.train().forward(batch)

    # Through the saved preprocessor, before the normalizer would fail on the state width.
    preprocessor, _ = make_vgdp_pre_post_processors(policy.config)
    preprocessor.save_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    loaded = PolicyProcessorPipeline.from_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    assert "vgdp_check_input_shapes" in (tmp_path / "policy_preprocessor.json").read_text()
    raw = {RGB_KEY: torch.rand(3, 32, 32), "observation.images.front_depth": torch.full((1, 32, 32), 800.0),
           "observation.state": torch.zeros(7)}
    with pytest.raises(InputShapeError, match=r"`observation.state`.* received \(7,\)"):
        loaded(raw)


def test_every_tensor_the_policy_reads_must_be_finite_naming_the_key_and_raw_depth_may_mark_invalid_pixels(tmp_path):
    from lerobot.processor import PolicyProcessorPipeline

    from lerobot_vgdp.policy.input_check import NonFiniteInputError
    from lerobot_vgdp.policy.processor_vgdp import make_vgdp_pre_post_processors

    # Straight to the policy (a caller skipping the preprocessor): the state, the image and the cloud of VGDP, and
    # the depth (metres, invalid pixels already 0) the RGB-D baseline reads.
    policies = {"vgdp": VGDPPolicy(small_config()).eval(), "rgbd": VGDPPolicy(small_config(encoder="rgbd")).eval()}
    cases = [("vgdp", "observation.state", float("nan")), ("vgdp", "observation.state", float("inf")),
             ("vgdp", RGB_KEY, float("nan")), ("vgdp", POINTCLOUD_KEY, float("nan")),
             ("rgbd", "observation.images.front_depth", float("nan"))]
    for name, key, value in cases:
        policy = policies[name]
        bad = {k: v.clone() for k, v in online_frame(training_batch(policy.config, batch_size=1)).items()}
        bad[key].view(-1)[3] = value
        policy.reset()
        with pytest.raises(NonFiniteInputError, match=rf"`{key}` holds NaN or inf \(first at index \[\[0, "):
            policy.select_action(bad)
        with pytest.raises(NonFiniteInputError, match=rf"`{key}`"):
            policy.predict_action_chunk(bad)

    # Through the saved preprocessor: raw NaN depth marks invalid pixels, a NaN state or camera pose is refused.
    preprocessor, _ = make_vgdp_pre_post_processors(policies["vgdp"].config)
    preprocessor.save_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    loaded = PolicyProcessorPipeline.from_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    depth = torch.full((1, 32, 32), 800.0)
    depth[0, :4] = float("nan")  # invalid depth pixels: dropped by the cloud step, not refused
    raw = {RGB_KEY: torch.rand(3, 32, 32), "observation.images.front_depth": depth, "observation.state": torch.zeros(8)}
    assert torch.isfinite(loaded(dict(raw))["observation.pointcloud"]).all()
    with pytest.raises(NonFiniteInputError, match="`observation.state`"):
        loaded({**raw, "observation.state": torch.tensor([0.0] * 7 + [float("nan")])})
    pose = torch.tensor(IDENTITY).flatten()
    pose[3] = float("nan")
    with pytest.raises(NonFiniteInputError, match="`observation.front_extrinsics`"):
        loaded({**raw, "observation.front_extrinsics": pose})


def test_training_forwards_draw_from_the_saved_randomness_not_the_global_rng(tmp_path):
    torch.manual_seed(0)
    policy = VGDPPolicy(small_config()).train()
    batch = training_batch(policy.config)
    first = policy.forward(batch)[0]
    policy.save_pretrained(tmp_path)
    second = policy.forward(batch)[0]
    assert not torch.isclose(first, second)  # each forward draws new noise, dropout and crops

    torch.manual_seed(123)
    global_state = torch.get_rng_state()
    resumed = VGDPPolicy.from_pretrained(tmp_path).train()
    torch.set_rng_state(global_state)
    torch.testing.assert_close(resumed.forward(batch)[0], second)
    assert torch.equal(torch.get_rng_state(), global_state)  # the global RNG is left as it was


def test_a_config_saved_by_lerobot_07_with_its_dtype_field_loads(tmp_path):
    small_config()._save_pretrained(tmp_path)
    saved = json.loads((tmp_path / "config.json").read_text())
    (tmp_path / "config.json").write_text(json.dumps({**saved, "dtype": None}))  # as LeRobot 0.7 writes it
    assert VGDPConfig.from_pretrained(tmp_path).num_points == small_config().num_points


def test_truncated_weights_file_is_named_in_the_error(tmp_path):
    VGDPPolicy(small_config()).save_pretrained(tmp_path)
    weights = tmp_path / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])
    with pytest.raises(ValueError, match=rf"`{weights}` are incomplete or corrupt"):
        VGDPPolicy.from_pretrained(tmp_path)


def test_mixed_precision_trains_and_acts_on_cpu():
    """`--policy.use_amp=true` on a CPU: LeRobot autocasts to bfloat16 (its trainer and lerobot-eval)."""
    torch.manual_seed(0)
    policy = VGDPPolicy(small_config()).train()
    batch = training_batch(policy.config)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        loss, _ = policy.forward(batch)
    loss.backward()
    assert torch.isfinite(loss) and policy.model.head.unet.final_conv[1].weight.grad is not None
    policy.update()
    policy.eval()
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        action = policy.select_action(online_frame(batch))
    assert action.shape == (4, 8) and torch.isfinite(action).all()


@pytest.mark.slow  # inductor compiles C++ on a CPU: minutes
def test_compiled_policy_keeps_checkpoint_keys_and_matches_the_eager_one(tmp_path):
    torch.manual_seed(0)
    eager = VGDPPolicy(small_config()).eval()
    eager.save_pretrained(tmp_path)
    compiled = VGDPPolicy.from_pretrained(tmp_path, config=small_config(compile_model=True, compile_mode="default"))
    assert compiled.state_dict().keys() == eager.state_dict().keys()
    assert compiled.inference_model.head.unet._compiled_call_impl is not None
    assert eager.inference_model.head.unet._compiled_call_impl is None
    frame = online_frame(training_batch(eager.config, batch_size=1))
    noise = torch.randn(1, eager.config.horizon, 8)
    torch.testing.assert_close(compiled.predict_action_chunk(dict(frame), noise),
                               eager.predict_action_chunk(dict(frame), noise), atol=1e-4, rtol=1e-4)
