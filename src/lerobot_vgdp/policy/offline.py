"""A checkpoint on dataset frames, offline: the observation windows it sees, and its action error on them.

:func:`dataset_windows` loads evenly spaced frames of a LeRobotDataset as the policy sees them in training
(``n_obs_steps`` frames each, through the checkpoint's own preprocessor) with their demonstrated action chunks.
:func:`action_errors` compares the executed chunk the policy predicts with the demonstrated one, next to two
references computed on the same frames: the dataset's mean action, and the untrained network of the same config.
Used by ``vgdp-reliance`` and ``make demo``.
"""

from dataclasses import dataclass
from pathlib import Path

import torch
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_pre_post_processors
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy


@dataclass
class DatasetWindows:
    """Evenly spaced frames of a dataset, ready for a checkpoint.

    Args:
        policy: The checkpoint, in eval mode.
        window: Preprocessed observations, (frames, n_obs_steps, ...) each.
        actions: Demonstrated actions of the executed chunk, (frames, n_action_steps, A), in the dataset's units.
        valid: (frames, n_action_steps) bool, False where the chunk runs past the end of its episode.
        mean_action: The dataset's mean action (A,).
        postprocessor: The checkpoint's postprocessor (unnormalizes actions).
    """

    policy: VGDPPolicy
    window: dict[str, Tensor]
    actions: Tensor
    valid: Tensor
    mean_action: Tensor
    postprocessor: object


def dataset_windows(checkpoint: Path, dataset_root: Path, repo_id: str, frames: int) -> DatasetWindows:
    """Loads ``frames`` evenly spaced frames of the dataset at ``dataset_root`` for the checkpoint."""
    policy = VGDPPolicy.from_pretrained(checkpoint).eval()
    preprocessor, postprocessor = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    meta = LeRobotDatasetMetadata(repo_id, root=dataset_root)
    dataset = LeRobotDataset(repo_id, root=dataset_root, delta_timestamps=resolve_delta_timestamps(policy.config, meta))
    if not 0 < frames <= len(dataset):
        raise ValueError(f"frames must be in 1..{len(dataset)} (the frames of {dataset_root}), got {frames}.")
    indices = torch.linspace(0, len(dataset) - 1, frames).round().long().tolist()
    batch = torch.utils.data.default_collate([dataset[i] for i in indices])
    window = preprocessor({key: value for key, value in batch.items() if key.startswith("observation.")})
    start, length = policy.config.n_obs_steps - 1, policy.config.n_action_steps
    return DatasetWindows(
        policy=policy, window=window,
        actions=batch[ACTION][:, start : start + length],
        valid=~batch["action_is_pad"][:, start : start + length],
        mean_action=torch.as_tensor(meta.stats[ACTION]["mean"], dtype=torch.float32),
        postprocessor=postprocessor,
    )


def _chunk_error(predicted: Tensor, windows: DatasetWindows) -> float:
    """Mean squared error over the valid actions of the executed chunks (dataset units)."""
    squared = (predicted - windows.actions).pow(2).mean(dim=-1)
    return (squared * windows.valid).sum().item() / windows.valid.sum().item()


@torch.no_grad()
def action_errors(windows: DatasetWindows, seed: int = 0) -> dict[str, float]:
    """MSE of the executed chunk: the checkpoint, the same network untrained, and the dataset's mean action."""
    torch.manual_seed(seed)
    untrained = VGDPPolicy(windows.policy.config).eval()
    errors = {}
    for name, policy in (("trained", windows.policy), ("untrained", untrained)):
        torch.manual_seed(seed)
        chunk = policy.predict_action_chunk(dict(windows.window))
        errors[name] = _chunk_error(windows.postprocessor(chunk), windows)
    errors["mean action"] = _chunk_error(windows.mean_action.expand_as(windows.actions), windows)
    return errors
