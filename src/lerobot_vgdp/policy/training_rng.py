"""Training randomness that a resumed run replays exactly.

A training forward draws the diffusion noise and timesteps, the modality-dropout masks, the element-wise
dropout masks and the random crop. LeRobot 0.6.1 saves and restores the global torch RNG with a checkpoint and
resumes the data order sample-exactly, but after restoring the RNG it builds a new DataLoader iterator, which
draws its workers' base seed from that RNG (torch's `_BaseDataLoaderIter.__init__`): every later draw is shifted,
so step k of a resumed run sees other noise than step k of the uninterrupted one.

`TrainingRandomness` makes those draws independent of the global RNG: each training forward runs under a
forked RNG seeded from (a seed drawn once when the policy is built, the number of training forwards so far,
the process rank). Both numbers are buffers, so they travel in `model.safetensors` and a resumed run continues
the same sequence. The global RNG is left as it was, so nothing else that reads it changes.
"""

from collections.abc import Iterator
from contextlib import contextmanager

import torch
from torch import nn

# Keeps each rank's sequence apart from the others' for any realistic number of forwards.
_RANK_STRIDE = 1_000_003_000_017


def _rank() -> int:
    distributed = torch.distributed.is_available() and torch.distributed.is_initialized()
    return torch.distributed.get_rank() if distributed else 0


class TrainingRandomness(nn.Module):
    """Seed (drawn from the global RNG at construction, which LeRobot seeds with `--seed`) and forward count."""

    def __init__(self):
        super().__init__()
        self.register_buffer("seed", torch.randint(0, 2**62, (), dtype=torch.long))
        self.register_buffer("forwards", torch.zeros((), dtype=torch.long))

    @contextmanager
    def next_forward(self, device: torch.device) -> Iterator[None]:
        """Runs the block under the RNG of the next training forward, then restores the global RNG."""
        draw = (self.seed.item() + self.forwards.item() + _rank() * _RANK_STRIDE) % 2**63
        device = torch.device(device)
        cuda_index = None
        if device.type == "cuda":
            cuda_index = torch.cuda.current_device() if device.index is None else device.index
        with torch.random.fork_rng(devices=[] if cuda_index is None else [cuda_index], device_type="cuda"):
            torch.default_generator.manual_seed(draw)
            if cuda_index is not None:
                torch.cuda.default_generators[cuda_index].manual_seed(draw)
            yield
        self.forwards += 1
