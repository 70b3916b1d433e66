"""Configuration of the Visual-Geometry Diffusion Policy (policy type ``vgdp``)."""

from dataclasses import asdict, dataclass, field

import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
from lerobot.optim.optimizers import AdamConfig, OptimizerConfig
from lerobot.optim.schedulers import DiffuserSchedulerConfig

from lerobot_vgdp.constants import DEPTH_SUFFIX, MAX_DEPTH_M, MIN_DEPTH_M, MODALITY_DROPOUT_P, check_choice
from lerobot_vgdp.geometry.camera import (
    CameraIntrinsics,
    MissingCameraParamsError,
    check_resolution,
    extrinsics_key,
    feature_size,
    read_camera_params,
)
from lerobot_vgdp.lerobot_compat import base_config_saves_dtype

SCHEDULERS = ("DDPM", "DDIM")
PREDICTION_TYPES = ("epsilon", "sample")


@OptimizerConfig.register_subclass("vgdp_adam")
@dataclass
class VGDPAdamConfig(AdamConfig):
    """LeRobot's Adam, by default with torch's fused implementation (``--optimizer.fused``).

    The fused step updates every parameter in one kernel instead of a dozen per tensor (the measured gain:
    docs/using.md, "Training speed"). The update is the same Adam; its float32 rounding order differs, so a
    fixed-seed run drifts from a ``fused=false`` one by rounding (``benchmarks/train_step.py`` prints both curves).
    Checkpoints of either resume with either.
    """

    fused: bool = True

    def build(self, params) -> torch.optim.Optimizer:
        kwargs = asdict(self)
        kwargs.pop("grad_clip_norm")
        return torch.optim.Adam(params, **kwargs)


@PreTrainedConfig.register_subclass("vgdp")
@dataclass
class VGDPConfig(PreTrainedConfig):
    """Configuration for VGDP and, through `encoder` / `fusion` switches, the paper's baselines and ablations.

    Defaults follow the paper (ResNet-18 at the dataset's image size, DP3 encoder on 4096 FPS points,
    Complementarity-Aware Fusion with p=0.2, a 256-d shared space) and Diffusion Policy (horizon 16,
    2 observation steps, 8 executed actions, DDPM training with 100 steps and epsilon prediction, EMA).
    CPU-sized variants ship as training configs (`vgdp-configs list`: smaller UNet, fewer points, smaller images).

    Words: "pointcloud" is the data (the cloud computed from depth, its key, its colour channels, and the
    `encoder="pointcloud"` baseline that reads only it); "geometry" is the branch that encodes it (its feature,
    modality dropout, reliance, logged `geometry_dropped`). `pointcloud_feature_dim`, the geometry branch's width,
    keeps its first name: every saved checkpoint's config.json holds it and LeRobot's loader refuses unknown keys.

    Args:
        n_obs_steps: Observation frames fed to the policy (current and past ones).
        horizon: Length of the denoised action chunk, counted from the first observation frame.
        n_action_steps: Actions executed from each chunk before replanning.
        encoder: Observation encoder. "vgdp": RGB + point cloud through the fusion layer; "rgb": Diffusion
            Policy's RGB-only ResNet-18; "rgbd": a 4-channel (RGB + depth) ResNet-18; "pointcloud": DP3's
            point-cloud-only encoder.
        fusion: How "vgdp" fuses its two branches. "cross_attention" (the paper), "concat" (late concatenation
            of the projected features) or "early" (the RGB feature is tiled onto every point before the
            point encoder, so both modalities share one stream).
        modality_dropout: Whether whole-branch dropout is applied in training.
        modality_dropout_p: Probability per sample of dropping the RGB branch, and separately (exclusive) of
            dropping the geometry branch. Never both.
        state_dropout_p: Probability per training sample, independent of the modality dropout, of replacing the
            robot-state feature by a learned absent one. 0 (the paper, which never drops the state): the state
            is always seen. Above 0 the policy must act from the camera alone on those samples (the
            cpu_state_dropout study preset uses it).
        fusion_residual: Residual connections around the cross-attention.
        fusion_dim: Width of the shared space the branches are projected into.
        fusion_num_heads: Attention heads of the cross-attention layer.
        fusion_dropout: Element-wise dropout on the fused feature.
        fusion_output_norm: A LayerNorm on the fused feature before the state joins it. Off (the paper, which
            has none): the fused feature enters the head at its own scale, about ten times the state's (the
            study report's "condition scale" table). On is a deviation from the paper, for the controlled runs
            of the cpu_colour_controls study preset.
        image_key: RGB camera key. None: the dataset's only non-depth camera.
        depth_key: Depth key of the same camera. None: `<image_key>_depth`, or the dataset's depth map.
        crop_ratio: Random crop (train) / centre crop (eval) of the RGB(-D) image, as a fraction of its size.
        pretrained_backbone_weights: torchvision weights name for ResNet-18 (e.g. "ResNet18_Weights.IMAGENET1K_V1").
            None trains from scratch (nothing can be downloaded offline). Pretrained weights keep BatchNorm.
        use_group_norm: Replace BatchNorm by GroupNorm in the ResNet (Diffusion Policy's choice); ignored with
            pretrained weights.
        num_points: Points kept by farthest point sampling.
        use_pointcloud_color: Give the point encoder xyz+rgb instead of xyz.
        pointnet_dims: Per-point MLP widths of the DP3 encoder.
        pointcloud_feature_dim: Output width of the DP3 encoder (the geometry feature).
        state_feature_dim: Output width of the robot-state MLP.
        camera_intrinsics: Pinhole intrinsics {fx, fy, cx, cy, width, height}; copied from the dataset.
        camera_extrinsics: 4x4 camera-to-robot-base transform (OpenCV camera axes); copied from the dataset.
        workspace_bounds: [[xmin, ymin, zmin], [xmax, ymax, zmax]] crop box in the robot base frame (metres);
            None keeps every valid point (or takes `workspace_bounds` from the dataset's depth feature info).
        depth_unit: Unit of float depth reaching the policy ("mm" as LeRobotDataset returns it by default, or
            "m" with `--dataset.depth_output_unit=m`), saved in the checkpoint's depth → metres step. Integer depth
            (cameras, the ``vgdp_franka`` env) is always millimetres.
        allow_depth_resize: Accept depth of another resolution than the camera intrinsics (same aspect ratio
            only), rescaling the intrinsics as for a resize. Off: such depth is an error, in training (against
            the dataset's stored resolution) and at inference (against each frame).
        min_depth_m: Nearer depth is invalid.
        max_depth_m: Farther depth is invalid; also scales depth for the "rgbd" encoder.
        down_dims: UNet widths, as in Diffusion Policy.
        kernel_size: UNet convolution kernel size.
        n_groups: UNet GroupNorm groups.
        diffusion_step_embed_dim: Width of the diffusion-step embedding.
        use_film_scale_modulation: FiLM with scale and bias (True) or bias only.
        gradient_checkpointing: Checkpoint the UNet's residual blocks to save memory.
        compile_model: ``torch.compile`` the diffusion UNet (of the trained and the EMA model) in place, so
            checkpoint keys do not change, as LeRobot's diffusion policy compiles its UNet. The ResNet and point
            encoders stay eager: compiled, each made the cpu preset's training step slower on a 2-core CPU
            (``benchmarks/results/cpu_compute.txt``), while the compiled UNet made VGDP's ``lerobot-train`` step
            1.09× faster there (``benchmarks/results/train_step_cpu_compile.txt``).
        compile_mode: ``torch.compile`` mode ("reduce-overhead" suits the small repeated denoising calls).
        num_train_timesteps: DDPM training steps.
        prediction_type: What the UNet regresses: "epsilon" (the noise; the paper and Diffusion Policy) or
            "sample" (the clean action chunk).
        beta_schedule, beta_start, beta_end: DDPM noise schedule.
        clip_sample, clip_sample_range: Clip the denoised sample at each step.
        inference_scheduler: "DDIM" or "DDPM" sampling at inference (DDPM training either way).
        num_inference_steps: Denoising steps at inference; None uses `num_train_timesteps`.
        use_ema: Keep an exponential moving average of the weights for inference and saving.
        ema_power, ema_max_decay: EMA warm-up schedule decay = 1 - (1 + step) ** -power, capped (Diffusion Policy).
        optimizer_lr, optimizer_betas, optimizer_eps, optimizer_weight_decay: Adam preset.
        scheduler_name, scheduler_warmup_steps: diffusers LR schedule preset.
    """

    n_obs_steps: int = 2
    horizon: int = 16
    n_action_steps: int = 8

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.MEAN_STD,
            "STATE": NormalizationMode.MIN_MAX,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )

    encoder: str = "vgdp"
    fusion: str = "cross_attention"
    modality_dropout: bool = True
    modality_dropout_p: float = MODALITY_DROPOUT_P
    state_dropout_p: float = 0.0
    fusion_residual: bool = True
    fusion_dim: int = 256
    fusion_num_heads: int = 4
    fusion_dropout: float = 0.1
    fusion_output_norm: bool = False

    image_key: str | None = None
    depth_key: str | None = None
    crop_ratio: float = 0.9
    pretrained_backbone_weights: str | None = None
    use_group_norm: bool = True

    num_points: int = 4096
    use_pointcloud_color: bool = False
    pointnet_dims: tuple[int, ...] = (64, 128, 256)
    pointcloud_feature_dim: int = 64
    state_feature_dim: int = 64

    camera_intrinsics: dict[str, float] | None = None
    camera_extrinsics: list[list[float]] | None = None
    workspace_bounds: list[list[float]] | None = None
    depth_unit: str = "mm"
    allow_depth_resize: bool = False
    min_depth_m: float = MIN_DEPTH_M
    max_depth_m: float = MAX_DEPTH_M

    down_dims: tuple[int, ...] = (256, 512, 1024)
    kernel_size: int = 5
    n_groups: int = 8
    diffusion_step_embed_dim: int = 128
    use_film_scale_modulation: bool = True
    gradient_checkpointing: bool = False
    compile_model: bool = False
    compile_mode: str = "reduce-overhead"

    num_train_timesteps: int = 100
    prediction_type: str = "epsilon"
    beta_schedule: str = "squaredcos_cap_v2"
    beta_start: float = 0.0001
    beta_end: float = 0.02
    clip_sample: bool = True
    clip_sample_range: float = 1.0
    inference_scheduler: str = "DDIM"
    num_inference_steps: int | None = 10

    use_ema: bool = True
    ema_power: float = 0.75
    ema_max_decay: float = 0.9999

    optimizer_lr: float = 1e-4
    optimizer_betas: tuple[float, float] = (0.95, 0.999)
    optimizer_eps: float = 1e-8
    optimizer_weight_decay: float = 1e-6
    scheduler_name: str = "cosine"
    scheduler_warmup_steps: int = 500
    if not base_config_saves_dtype():
        dtype: str | None = None  # always None here: the weights are stored in float32

    def __post_init__(self):
        super().__post_init__()
        _ = self.encoder_class  # raises naming the registered encoders and fusions
        check_choice("inference_scheduler", self.inference_scheduler, SCHEDULERS)
        check_choice("prediction_type", self.prediction_type, PREDICTION_TYPES)
        check_choice("depth_unit", self.depth_unit, ("mm", "m"))
        if not 0.0 <= self.modality_dropout_p <= 0.5:
            raise ValueError(
                f"`modality_dropout_p` must be in [0, 0.5] (each branch is dropped with p, never both); "
                f"got {self.modality_dropout_p}."
            )
        if not 0.0 <= self.state_dropout_p < 1.0:
            raise ValueError(f"`state_dropout_p` must be in [0, 1) (1 would never show the state); got "
                             f"{self.state_dropout_p}.")
        if not 0.0 < self.crop_ratio <= 1.0:
            raise ValueError(f"`crop_ratio` must be in (0, 1]; got {self.crop_ratio}.")
        if self.n_action_steps > self.horizon - self.n_obs_steps + 1:
            raise ValueError(
                f"`n_action_steps` ({self.n_action_steps}) must be <= horizon - n_obs_steps + 1 "
                f"({self.horizon - self.n_obs_steps + 1})."
            )
        # LeRobot's UNet halves the sequence between its levels, not after the last (LeRobot's own DiffusionConfig
        # asks for a multiple of 2**len(down_dims), which refuses DP3's horizon 4 on three levels for no reason).
        if self.horizon % 2 ** (len(self.down_dims) - 1) != 0:
            raise ValueError(
                f"`horizon` ({self.horizon}) must be a multiple of 2**(len(down_dims) - 1) = "
                f"{2 ** (len(self.down_dims) - 1)} (the UNet halves the sequence between its levels)."
            )
        if self.fusion_dim % self.fusion_num_heads != 0:
            raise ValueError(f"`fusion_dim` ({self.fusion_dim}) must be divisible by `fusion_num_heads`.")
        if self.fusion_output_norm and (self.encoder != "vgdp" or self.fusion == "early"):
            raise ValueError(
                "`fusion_output_norm` normalizes the fused RGB + geometry feature of encoder='vgdp' with "
                f"fusion='cross_attention' or 'concat'; got encoder={self.encoder!r}, fusion={self.fusion!r}."
            )

    # ------------------------------------------------------------------ modalities
    @property
    def encoder_class(self) -> type:
        """The observation-encoder class of ``encoder`` / ``fusion`` (``policy/paper_encoders.py``); imported on
        first use, since it holds the network code, which the study tools (reading configs only) must not load."""
        from lerobot_vgdp.policy.observation_encoder import encoder_class

        return encoder_class(self.encoder, self.fusion)

    @property
    def uses_rgb(self) -> bool:
        return "rgb" in self.encoder_class.modalities

    @property
    def uses_pointcloud(self) -> bool:
        return "pointcloud" in self.encoder_class.modalities

    @property
    def uses_depth(self) -> bool:
        """The raw depth image (RGB-D) or the cloud made from it."""
        return bool({"depth", "pointcloud"} & self.encoder_class.modalities)

    @property
    def rgb_key(self) -> str:
        """The RGB camera key, resolved from the input features when `image_key` is unset."""
        if self.image_key is not None:
            return self.image_key
        cameras = [k for k, ft in self.image_features.items() if not _looks_like_depth(k, ft)]
        if len(cameras) != 1:
            raise ValueError(
                f"Cannot choose the RGB camera among {cameras or 'no cameras'} (input features: "
                f"{sorted(self.input_features)}); set `--policy.image_key=observation.images.<cam>`."
            )
        return cameras[0]

    @property
    def resolved_depth_key(self) -> str:
        """The depth key of the RGB camera, resolved from the input features when `depth_key` is unset."""
        if self.depth_key is not None:
            return self.depth_key
        if self.image_key is not None or self.uses_rgb:
            return self.rgb_key + DEPTH_SUFFIX
        depths = [k for k, ft in self.image_features.items() if _looks_like_depth(k, ft)]
        if len(depths) != 1:
            raise ValueError(f"Cannot choose the depth map among {depths}; set `--policy.depth_key`.")
        return depths[0]

    @property
    def non_normalized_keys(self) -> set[str]:
        """Inputs the normalizer must leave alone: raw depth and camera poses are geometry, not statistics."""
        depth_keys = {k for k, ft in self.image_features.items() if _looks_like_depth(k, ft)}
        return depth_keys | {extrinsics_key(k) for k in depth_keys}

    # ------------------------------------------------------------------ LeRobot hooks
    def set_dataset_feature_metadata(self, features: dict[str, dict]) -> None:
        """Copies the camera parameters (and an optional crop box) from the dataset into this config.

        Called by LeRobot's `make_policy` with the dataset's `meta/info.json` features, so that the checkpoint
        carries them to `lerobot-eval` and the robot rollout. Values already set on the command line win.
        """
        if not self.uses_depth:
            return
        depth_key = self.depth_key or _dataset_depth_key(features, self.image_key)
        self.depth_key = depth_key
        if self.camera_intrinsics is None or self.camera_extrinsics is None:
            intrinsics, extrinsics = read_camera_params(features, depth_key)
            self.camera_intrinsics = self.camera_intrinsics or intrinsics.to_dict()
            self.camera_extrinsics = self.camera_extrinsics or extrinsics.tolist()
        if depth_key in features:
            width, height = feature_size(features[depth_key])
            check_resolution(CameraIntrinsics.from_dict(self.camera_intrinsics), width, height, depth_key,
                             self.allow_depth_resize)
            if self.uses_pointcloud and self.num_points > width * height:
                # The cloud would be padded by cycling through the same points (farthest_point_indices): the same
                # input at many times the cost.
                raise ValueError(
                    f"`num_points` ({self.num_points}) is more than the {width * height} pixels ({width}x{height}) "
                    f"of the depth map {depth_key!r} its cloud is sampled from; pass "
                    f"--policy.num_points={width * height} or fewer."
                )
        if self.workspace_bounds is None:
            self.workspace_bounds = features[depth_key].get("info", {}).get("workspace_bounds")

    def validate_features(self) -> None:
        if self.robot_state_feature is None:
            raise ValueError("VGDP needs `observation.state` among the input features.")
        if self.action_feature is None:
            raise ValueError("VGDP needs an `action` output feature.")
        required = []
        if self.uses_rgb:
            required.append(self.rgb_key)
        if self.uses_depth:
            required.append(self.resolved_depth_key)
        missing = [k for k in required if k not in self.input_features]
        if missing:
            raise ValueError(
                f"encoder={self.encoder!r} needs the input feature(s) {missing}, but the inputs are "
                f"{sorted(self.input_features)}. Depth must be the same camera's `<cam>_depth` map."
            )
        if self.uses_depth and (self.camera_intrinsics is None or self.camera_extrinsics is None):
            raise MissingCameraParamsError(
                f"encoder={self.encoder!r} needs the camera parameters of {self.resolved_depth_key!r}: add them "
                "to the dataset with `vgdp-set-camera` (see README) or pass --policy.camera_intrinsics / "
                "--policy.camera_extrinsics."
            )

    @property
    def observation_delta_indices(self) -> list[int]:
        return list(range(1 - self.n_obs_steps, 1))

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(1 - self.n_obs_steps, 1 - self.n_obs_steps + self.horizon))

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> VGDPAdamConfig:
        return VGDPAdamConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            eps=self.optimizer_eps,
            weight_decay=self.optimizer_weight_decay,
        )

    def get_scheduler_preset(self) -> DiffuserSchedulerConfig:
        return DiffuserSchedulerConfig(name=self.scheduler_name, num_warmup_steps=self.scheduler_warmup_steps)


def _looks_like_depth(key: str, feature: PolicyFeature) -> bool:
    """The data contract names a camera's depth map `<cam>_depth` (policy features carry no is_depth_map)."""
    return feature.type is FeatureType.VISUAL and key.endswith(DEPTH_SUFFIX)


def _dataset_depth_key(features: dict[str, dict], image_key: str | None) -> str:
    """The dataset's depth map of the RGB camera (LeRobot marks depth with `info.is_depth_map`)."""
    depth_keys = [k for k, ft in features.items() if (ft.get("info") or {}).get("is_depth_map")]
    if image_key is not None and image_key + DEPTH_SUFFIX in depth_keys:
        return image_key + DEPTH_SUFFIX
    if len(depth_keys) == 1:
        return depth_keys[0]
    visual = sorted(k for k, ft in features.items() if ft.get("dtype") in ("video", "image"))
    cameras = [k for k in visual if k not in depth_keys]
    expected = f"`{(image_key or (cameras[0] if len(cameras) == 1 else 'observation.images.<cam>')) + DEPTH_SUFFIX}`"
    found = f"the depth maps {depth_keys}" if depth_keys else "no depth map"
    raise ValueError(
        f"VGDP looked for the depth map {expected} (the RGB camera's key + '{DEPTH_SUFFIX}', a feature with "
        f"info.is_depth_map: true in meta/info.json) and found {found}; the dataset's visual features are {visual}. "
        "Choose the depth key with --policy.depth_key=<key> (and the RGB camera with --policy.image_key=<key>), "
        "or record depth of the same camera."
    )
