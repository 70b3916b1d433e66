"""The decision head (paper §III-C): Diffusion Policy's conditional 1-D UNet with FiLM, DDPM training.

The UNet is LeRobot's own `DiffusionConditionalUnet1d` (the same network `DiffusionPolicy` uses, so speed and
quality comparisons are like for like); the schedulers are diffusers'. Training noises the action chunk with
DDPM and regresses the noise (epsilon prediction, the paper's and Diffusion Policy's default) or the clean chunk
(``prediction_type="sample"``, which LeRobot's DiffusionPolicy also offers) with an L2 loss masked where the chunk
runs past the end of the episode (`action_is_pad`). Inference samples with DDIM (default, few steps) or DDPM.
"""

from typing import Any

import torch
import torch.nn.functional as F  # noqa: N812
from diffusers.schedulers.scheduling_ddim import DDIMScheduler
from diffusers.schedulers.scheduling_ddpm import DDPMScheduler
from lerobot.policies.diffusion.modeling_diffusion import DiffusionConditionalUnet1d
from torch import Tensor, nn


class DiffusionHead(nn.Module):
    """Denoises an action chunk conditioned on a global observation feature.

    Args:
        config: A config with the UNet fields (`down_dims`, `kernel_size`, `n_groups`,
            `diffusion_step_embed_dim`, `use_film_scale_modulation`, `gradient_checkpointing`,
            `action_feature`), the scheduler fields and `horizon` (see `VGDPConfig`).
        global_cond_dim: Width of the flattened condition `c`.
    """

    def __init__(self, config: Any, global_cond_dim: int):
        super().__init__()
        self.horizon = config.horizon
        self.action_dim = config.action_feature.shape[0]
        self.unet = DiffusionConditionalUnet1d(config, global_cond_dim=global_cond_dim)
        self.train_scheduler = DDPMScheduler(
            num_train_timesteps=config.num_train_timesteps,
            beta_start=config.beta_start,
            beta_end=config.beta_end,
            beta_schedule=config.beta_schedule,
            clip_sample=config.clip_sample,
            clip_sample_range=config.clip_sample_range,
            prediction_type=config.prediction_type,
        )
        scheduler_cls = DDIMScheduler if config.inference_scheduler == "DDIM" else DDPMScheduler
        self.inference_scheduler = scheduler_cls.from_config(self.train_scheduler.config)
        self.num_inference_steps = config.num_inference_steps or config.num_train_timesteps

    def loss(self, global_cond: Tensor, actions: Tensor, action_is_pad: Tensor | None) -> Tensor:
        """global_cond (B, D), actions (B, horizon, A), action_is_pad (B, horizon) → scalar L2 loss."""
        noise = torch.randn_like(actions)
        timesteps = torch.randint(
            0, self.train_scheduler.config.num_train_timesteps, (actions.shape[0],), device=actions.device
        )
        noisy = self.train_scheduler.add_noise(actions, noise, timesteps)
        target = noise if self.train_scheduler.config.prediction_type == "epsilon" else actions
        error = F.mse_loss(self.unet(noisy, timesteps, global_cond=global_cond), target, reduction="none")
        if action_is_pad is None:
            return error.mean()
        valid = (~action_is_pad).unsqueeze(-1).to(error.dtype)
        return (error * valid).sum() / (valid.sum() * error.shape[-1]).clamp_min(1)

    @torch.no_grad()
    def sample(self, global_cond: Tensor, noise: Tensor | None = None) -> Tensor:
        """global_cond (B, D) → denoised chunk (B, horizon, A)."""
        sample = noise
        if sample is None:
            shape = (global_cond.shape[0], self.horizon, self.action_dim)
            sample = torch.randn(shape, device=global_cond.device, dtype=global_cond.dtype)
        self.inference_scheduler.set_timesteps(self.num_inference_steps)
        for t in self.inference_scheduler.timesteps:
            timestep = torch.full(sample.shape[:1], t, dtype=torch.long, device=sample.device)
            prediction = self.unet(sample, timestep, global_cond=global_cond)
            sample = self.inference_scheduler.step(prediction, t, sample).prev_sample
        return sample
