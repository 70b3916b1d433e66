"""Visual-Geometry Diffusion Policy as a LeRobot policy (`VGDPPolicy`, type "vgdp").

Data flow: LeRobot batch → preprocessor (normalize; depth → point cloud, `processor_vgdp.py`) →
`ObservationEncoder` (ResNet-18, DP3, state MLP, Complementarity-Aware Fusion) → `DiffusionHead` → actions.

Inference keeps Diffusion Policy's queues: the last `n_obs_steps` observations and the `n_action_steps`
actions still to execute from the last chunk. An exponential moving average of the weights (Diffusion Policy's
schedule) is updated in `update()`, which LeRobot's trainer calls after every optimizer step, and is what
`select_action` / `predict_action_chunk` and the saved checkpoint's inference use.
"""

import copy
import logging
import re
from collections import deque
from pathlib import Path

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.policies.utils import populate_queues
from lerobot.utils.constants import ACTION, OBS_STATE
from safetensors import SafetensorError
from torch import Tensor, nn

from lerobot_vgdp.constants import POINTCLOUD_KEY, POINTCLOUD_VALID_KEY
from lerobot_vgdp.geometry.pointcloud import cloud_channels
from lerobot_vgdp.policy.configuration_vgdp import VGDPConfig
from lerobot_vgdp.policy.diffusion_head import DiffusionHead
from lerobot_vgdp.policy.fusion import sample_modality_dropout
from lerobot_vgdp.policy.input_check import check_finite, check_observation_shapes, expected_shapes
from lerobot_vgdp.policy.observation_encoder import ObservationEncoder
from lerobot_vgdp.policy.remote_serving import check_serving_features, is_serving_warmup, serving_spec
from lerobot_vgdp.policy.training_rng import TrainingRandomness

RGB_VALID_KEY = "vgdp.rgb_is_valid"


def model_card_section(config: VGDPConfig) -> str:
    variant = config.encoder_class.describe(config)
    inputs = [f"`{config.rgb_key}` (RGB)"] if config.uses_rgb else []
    if config.uses_depth:
        inputs.append(f"`{config.resolved_depth_key}` (depth of the same camera, {config.depth_unit})")
    return f"""

## Visual-Geometry Diffusion Policy

This checkpoint is {variant}, from the `lerobot_policy_vgdp` plugin (`pip install lerobot_policy_vgdp`, then the
stock `lerobot-eval --policy.path=...` / `lerobot-rollout` load it). A ResNet-18 image feature and a DP3 point-cloud
feature (FPS to {config.num_points} points from the depth map, in the robot base frame) are fused by a
Complementarity-Aware Fusion layer (whole-modality dropout, a shared {config.fusion_dim}-d space, bidirectional
cross-attention with residuals, element-wise dropout) and decoded by a Diffusion Policy UNet
(horizon {config.horizon}, {config.n_obs_steps} observation steps, {config.n_action_steps} actions per chunk,
{config.inference_scheduler} with {config.num_inference_steps or config.num_train_timesteps} steps).

Inputs: {", ".join(inputs)} and `observation.state`. The depth → point-cloud step, with the camera intrinsics and
extrinsics it was trained with, is part of `policy_preprocessor.json`.
"""


class VGDPModel(nn.Module):
    """Observation encoder + diffusion head: the part that is trained and averaged by the EMA."""

    def __init__(self, config: VGDPConfig):
        super().__init__()
        self.observation_encoder: ObservationEncoder = config.encoder_class(config)
        self.head = DiffusionHead(config, global_cond_dim=self.observation_encoder.feature_dim * config.n_obs_steps)


# What the Hub accepts as a model id: `name` or `namespace/name` (anything else can only be a local path).
HUB_REPO_ID = re.compile(r"[\w.-]+(/[\w.-]+)?")


class VGDPPolicy(PreTrainedPolicy):
    """VGDP and its baselines/ablations (selected by `VGDPConfig.encoder` / `fusion` / switches)."""

    config_class = VGDPConfig
    name = "vgdp"

    def __init__(self, config: VGDPConfig, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.model = VGDPModel(config)
        self.ema_model = copy.deepcopy(self.model).requires_grad_(False) if config.use_ema else None
        if config.compile_model:
            for model in (self.model, self.ema_model):
                if model is not None:
                    model.head.unet.compile(mode=config.compile_mode)
        self.register_buffer("ema_updates", torch.zeros((), dtype=torch.long))
        self.training_randomness = TrainingRandomness()
        self._reported_missing: set[str] = set()
        self._input_shapes = expected_shapes(config.input_features)
        self.reset()

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path: str | Path, *args, **kwargs) -> "VGDPPolicy":
        """LeRobot's loader; a local path that does not exist is named as such (LeRobot would pass it to the Hub,
        which answers that it is no valid repo id)."""
        reference = str(pretrained_name_or_path)
        if not Path(reference).expanduser().exists() and not HUB_REPO_ID.fullmatch(reference):
            raise FileNotFoundError(
                f"No such checkpoint folder: `{reference}` (expected a folder holding config.json and "
                "model.safetensors, e.g. outputs/train/<run>/checkpoints/last/pretrained_model, or a Hub repo id "
                "`user/name`)."
            )
        return super().from_pretrained(pretrained_name_or_path, *args, **kwargs)

    @classmethod
    def _load_as_safetensor(cls, model, model_file: str, map_location: str, strict: bool):
        """LeRobot's loader, with an error that names the file when it is truncated or not a safetensors file."""
        try:
            return super()._load_as_safetensor(model, model_file, map_location, strict)
        except SafetensorError as error:
            raise ValueError(
                f"The checkpoint weights `{model_file}` are incomplete or corrupt ({error}); copy or download "
                "the checkpoint again."
            ) from error

    # ------------------------------------------------------------------ training
    def get_optim_params(self):
        return self.model.parameters()

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """Training loss on a dataset batch of (B, n_obs_steps, ...) observations and (B, horizon, A) actions.

        In training mode every random draw (noise, timesteps, dropout, crop) comes from `TrainingRandomness`,
        so a run resumed from a checkpoint replays the uninterrupted one.
        """
        if not self.training:
            return self._loss(batch)
        with self.training_randomness.next_forward(batch[OBS_STATE].device):
            return self._loss(batch)

    def _loss(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        self._check_training_batch(batch)
        batch = self.with_validity(batch)
        rgb_absent, geometry_absent = self.absent_branches(batch)
        dropped_rgb, dropped_geometry = self._sample_dropout(rgb_absent.shape[0], rgb_absent.device)
        dropped_state = self._sample_state_dropout(rgb_absent.shape[0], rgb_absent.device)
        cond = self.model.observation_encoder(batch, rgb_absent | dropped_rgb, geometry_absent | dropped_geometry,
                                              dropped_state)
        loss = self.model.head.loss(cond, batch[ACTION], batch.get("action_is_pad"))
        stats = {"rgb_dropped": dropped_rgb.float().mean().item(),
                 "geometry_dropped": dropped_geometry.float().mean().item()}
        if dropped_state is not None:
            stats["state_dropped"] = dropped_state.float().mean().item()
        return loss, stats

    def _sample_dropout(self, batch_size: int, device: torch.device) -> tuple[Tensor, Tensor]:
        """(drop_rgb, drop_geometry) per sample: modality dropout of the branches the variant lets it remove."""
        droppable = self.model.observation_encoder.droppable
        nothing = torch.zeros(batch_size, dtype=torch.bool, device=device)
        if not (droppable and self.config.modality_dropout and self.training):
            return nothing, nothing
        drop_rgb, drop_geometry = sample_modality_dropout(batch_size, self.config.modality_dropout_p, device)
        return (drop_rgb if "rgb" in droppable else nothing), (drop_geometry if "geometry" in droppable else nothing)

    def _sample_state_dropout(self, batch_size: int, device: torch.device) -> Tensor | None:
        """(B,) bool per sample, True with `state_dropout_p` in training; None where the state is never dropped
        (drawn after the modality dropout, so runs without it keep their random stream)."""
        if not (self.config.state_dropout_p > 0 and self.training):
            return None
        return torch.rand(batch_size, device=device) < self.config.state_dropout_p

    @torch.no_grad()
    def update(self) -> None:
        """EMA step: decay = min(max_decay, 1 - (1 + k) ** -power) for the k-th update (Diffusion Policy)."""
        if self.ema_model is None:
            return
        decay = min(self.config.ema_max_decay, 1.0 - (1.0 + self.ema_updates.item()) ** -self.config.ema_power)
        ema_params, params = list(self.ema_model.parameters()), list(self.model.parameters())
        if len(ema_params) != len(params):
            raise RuntimeError(f"EMA model has {len(ema_params)} parameters, the model {len(params)}.")
        torch._foreach_lerp_(ema_params, [p.detach() for p in params], 1.0 - decay)  # one kernel, same lerp
        # Buffers (BatchNorm statistics when pretrained weights keep BatchNorm) are state, not weights: copied.
        ema_buffers, buffers = list(self.ema_model.buffers()), list(self.model.buffers())
        if ema_buffers:
            torch._foreach_copy_(ema_buffers, buffers)
        self.ema_updates += 1

    def _check_training_batch(self, batch: dict[str, Tensor]) -> None:
        needed = [OBS_STATE, ACTION]
        if self.config.uses_rgb:
            needed.append(self.config.rgb_key)
        if self.config.uses_pointcloud:
            needed.append(POINTCLOUD_KEY)
        missing = [k for k in needed if k not in batch]
        if missing:
            raise KeyError(
                f"VGDP training batch lacks {missing} (has {sorted(batch)}). The point cloud is made by the "
                "policy preprocessor from the depth key: run batches through it first."
            )
        check_observation_shapes(batch, self._input_shapes)
        state = batch[OBS_STATE]
        if state.ndim != 3 or state.shape[1] != self.config.n_obs_steps:
            raise ValueError(
                f"`{OBS_STATE}` must be (B, n_obs_steps={self.config.n_obs_steps}, D); got {tuple(state.shape)}."
            )
        check_finite(batch, needed)

    def generate_model_card(self, *args, **kwargs):
        """LeRobot's card, with a section saying what this VGDP checkpoint is and what its inputs must be."""
        card = super().generate_model_card(*args, **kwargs)
        card.text = card.text + model_card_section(self.config)
        return card

    # ------------------------------------------------------------------ inference
    def reset(self):
        """Clears the observation and action queues; call on every env reset."""
        modalities = self.config.encoder_class.modalities
        keys = [OBS_STATE]
        if "rgb" in modalities:
            keys += [self.config.rgb_key, RGB_VALID_KEY]
        if "depth" in modalities:
            keys.append(self.config.resolved_depth_key)
        if "pointcloud" in modalities:
            keys += [POINTCLOUD_KEY, POINTCLOUD_VALID_KEY]
        self._queues = {key: deque(maxlen=self.config.n_obs_steps) for key in keys}
        self._queues[ACTION] = deque(maxlen=self.config.n_action_steps)

    def _check_observation(self, batch: dict[str, Tensor]) -> None:
        """The checkpoint's per-frame shapes, and every tensor the policy reads (its queues: state, images, the
        RGB-D baseline's depth in metres, the cloud) finite (``input_check``)."""
        check_observation_shapes(batch, self._input_shapes)
        check_finite(batch, [key for key in self._queues if key != ACTION])

    @property
    def inference_model(self) -> VGDPModel:
        return self.ema_model if self.ema_model is not None else self.model

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """One action (B, A) from one observation, re-planning a chunk every `n_action_steps` calls."""
        batch = {k: v for k, v in batch.items() if k != ACTION}  # offline evaluation batches carry actions
        self._check_observation(batch)
        batch = self._with_missing_modalities_filled(batch)
        self._queues = populate_queues(self._queues, batch)
        if len(self._queues[ACTION]) == 0:
            window = {k: torch.stack(list(q), dim=1) for k, q in self._queues.items() if k != ACTION}
            self._queues[ACTION].extend(self._predict_chunk(window, noise).transpose(0, 1))
        return self._queues[ACTION].popleft()

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """The next `n_action_steps` actions (B, n_action_steps, A) from a batch of observation windows."""
        self._check_observation(batch)
        warmup = is_serving_warmup(batch)
        if batch[OBS_STATE].ndim == 2:
            return self._predict_chunk_from_frame(batch, noise, warmup)
        return self._predict_chunk(self.with_validity(batch), noise, warmup)

    def _predict_chunk_from_frame(self, batch: dict[str, Tensor], noise: Tensor | None, warmup: bool) -> Tensor:
        """A single frame (B, ...) repeated over the observation window, as the queues do on the first step."""
        batch = self._with_missing_modalities_filled(dict(batch))
        window = {k: v.unsqueeze(1).expand(-1, self.config.n_obs_steps, *v.shape[1:]) for k, v in batch.items()
                  if k in self._queues and k != ACTION}
        return self._predict_chunk(window, noise, warmup)

    def _predict_chunk(self, window: dict[str, Tensor], noise: Tensor | None, warmup: bool = False) -> Tensor:
        if warmup:  # LeRobot's serving warm-up (remote_serving.py): zeros through every network, actions discarded
            rgb_absent = geometry_absent = torch.zeros(window[OBS_STATE].shape[0], dtype=torch.bool,
                                                       device=window[OBS_STATE].device)
        else:
            rgb_absent, geometry_absent = self.absent_branches(window)
        model = self.inference_model
        cond = model.observation_encoder(window, rgb_absent, geometry_absent)
        chunk = model.head.sample(cond, noise)
        start = self.config.n_obs_steps - 1
        return chunk[:, start : start + self.config.n_action_steps]

    # ------------------------------------------------------------------ LeRobot 0.7's remote inference server
    def chunk_inference_spec(self):
        """``n_action_steps`` actions per chunk from the current frame, repeated over the observation window
        (``policy/remote_serving.py`` says why LeRobot's default, which refuses ``n_obs_steps > 1``, is replaced)."""
        return serving_spec(self.config)

    def validate_chunk_input_features(self, features: tuple) -> None:
        """The deployment's features must be the checkpoint's, its depth map in packed form (``remote_serving``)."""
        check_serving_features(self.config, features)

    # ------------------------------------------------------------------ modality availability
    def with_validity(self, window: dict[str, Tensor]) -> dict[str, Tensor]:
        """A copy of a (B, T, ...) window with the per-frame RGB validity the branch decisions read."""
        window = dict(window)
        if self.config.uses_rgb:
            window[RGB_VALID_KEY] = self._rgb_validity(window)
        return window

    def _rgb_validity(self, batch: dict[str, Tensor]) -> Tensor:
        """Per frame: the image is finite and varies within some channel. A dropped camera delivers a blank frame;
        after the per-channel normalization (ImageNet mean and std) it is constant within each channel but not
        across them, so the test is per channel."""
        images = batch[self.config.rgb_key].flatten(start_dim=-2)  # (..., C, H·W)
        return torch.isfinite(images).all(dim=(-2, -1)) & (images.std(dim=-1) > 0).any(dim=-1)

    def _with_missing_modalities_filled(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """Online frames: placeholders for a missing RGB image / point cloud, marked invalid."""
        batch_size = batch[OBS_STATE].shape[0]
        device = batch[OBS_STATE].device
        if self.config.uses_rgb:
            if self.config.rgb_key not in batch:
                self._report_missing(self.config.rgb_key)
                shape = self.config.input_features[self.config.rgb_key].shape
                batch[self.config.rgb_key] = torch.zeros(batch_size, *shape, device=device)
            batch[RGB_VALID_KEY] = self._rgb_validity(batch)
        if self.config.uses_pointcloud and POINTCLOUD_KEY not in batch:
            self._report_missing(POINTCLOUD_KEY)
            channels = cloud_channels(self.config.use_pointcloud_color)
            batch[POINTCLOUD_KEY] = torch.zeros(batch_size, self.config.num_points, channels, device=device)
            batch[POINTCLOUD_VALID_KEY] = torch.zeros(batch_size, dtype=torch.bool, device=device)
        return batch

    def absent_branches(self, window: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """(rgb_absent, geometry_absent), (B,) bool: a branch is absent when any frame of its window is invalid."""
        batch_size = window[OBS_STATE].shape[0]
        device = window[OBS_STATE].device
        rgb_absent = torch.zeros(batch_size, dtype=torch.bool, device=device)
        geometry_absent = torch.zeros_like(rgb_absent)
        if RGB_VALID_KEY in window:
            rgb_absent = ~window[RGB_VALID_KEY].reshape(batch_size, -1).all(dim=1)
        if POINTCLOUD_VALID_KEY in window:
            geometry_absent = ~window[POINTCLOUD_VALID_KEY].reshape(batch_size, -1).all(dim=1)
        self._check_usable(rgb_absent, geometry_absent)
        return rgb_absent, geometry_absent

    def _check_usable(self, rgb_absent: Tensor, geometry_absent: Tensor) -> None:
        """The variant raises where it cannot act; a branch it acts without is logged once."""
        for branch in self.model.observation_encoder.check_usable(rgb_absent, geometry_absent):
            self._report_missing(self.config.rgb_key if branch == "rgb" else POINTCLOUD_KEY)

    def _report_missing(self, key: str) -> None:
        if key not in self._reported_missing and not self.training:
            self._reported_missing.add(key)
            logging.warning(
                "VGDP: `%s` is missing or invalid; acting on the other modality through the branch-dropout "
                "path it was trained with (reported once).",
                key,
            )
