"""A checkpoint on dataset frames, offline: the observation windows it sees, and its action error on them.

:func:`dataset_windows` loads frames of a LeRobotDataset (evenly spaced, or every episode's first) as the policy
sees them in training (``n_obs_steps`` frames each, through the checkpoint's own preprocessor) with their
demonstrated action chunks.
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
from lerobot.processor import NormalizerProcessorStep, TransitionKey
from lerobot.processor.converters import create_transition
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy


@dataclass
class Checkpoint:
    """A saved policy with the processors it was trained with."""

    policy: VGDPPolicy
    preprocessor: object
    postprocessor: object


def load_checkpoint(path: Path) -> Checkpoint:
    policy = VGDPPolicy.from_pretrained(path).eval()
    preprocessor, postprocessor = make_pre_post_processors(policy.config, pretrained_path=str(path))
    return Checkpoint(policy, preprocessor, postprocessor)


def open_dataset(checkpoint: Checkpoint, dataset_root: Path, repo_id: str) -> LeRobotDataset:
    """The dataset with the checkpoint's observation window and action chunk per item, as in training."""
    meta = LeRobotDatasetMetadata(repo_id, root=dataset_root)
    return LeRobotDataset(repo_id, root=dataset_root,
                          delta_timestamps=resolve_delta_timestamps(checkpoint.policy.config, meta))


def evenly_spaced(dataset: LeRobotDataset, frames: int) -> list[int]:
    if not 0 < frames <= len(dataset):
        raise ValueError(f"frames must be in 1..{len(dataset)} (the frames of {dataset.root}), got {frames}.")
    return torch.linspace(0, len(dataset) - 1, frames).round().long().tolist()


def episode_starts(dataset: LeRobotDataset) -> list[int]:
    """The first frame of every episode: where the policy must read the scene, the state being the same."""
    return [index for index, frame in enumerate(dataset.hf_dataset["frame_index"]) if int(frame) == 0]


@dataclass
class DatasetWindows:
    """Frames of a dataset, ready for a checkpoint.

    Args:
        policy: The checkpoint, in eval mode.
        window: Preprocessed observations, (frames, n_obs_steps, ...) each.
        actions: Demonstrated actions of the executed chunk, (frames, n_action_steps, A), in the dataset's units.
        normalized_actions: The same through the checkpoint's action normalization (the policy's output space).
        valid: (frames, n_action_steps) bool, False where the chunk runs past the end of its episode.
        mean_action: The dataset's mean action (A,).
        postprocessor: The checkpoint's postprocessor (unnormalizes actions).
    """

    policy: VGDPPolicy
    window: dict[str, Tensor]
    actions: Tensor
    normalized_actions: Tensor
    valid: Tensor
    mean_action: Tensor
    postprocessor: object


def dataset_windows(checkpoint: Checkpoint, dataset: LeRobotDataset, indices: list[int]) -> DatasetWindows:
    """The dataset items at ``indices`` through the checkpoint's preprocessor, with their demonstrated chunks."""
    batch = torch.utils.data.default_collate([dataset[i] for i in indices])
    window = checkpoint.preprocessor({key: value for key, value in batch.items() if key.startswith("observation.")})
    config = checkpoint.policy.config
    start, length = config.n_obs_steps - 1, config.n_action_steps
    actions = batch[ACTION][:, start : start + length]
    return DatasetWindows(
        policy=checkpoint.policy, window=window, actions=actions,
        normalized_actions=_normalized(checkpoint, actions),
        valid=~batch["action_is_pad"][:, start : start + length],
        mean_action=torch.as_tensor(dataset.meta.stats[ACTION]["mean"], dtype=torch.float32),
        postprocessor=checkpoint.postprocessor,
    )


def _normalized(checkpoint: Checkpoint, actions: Tensor) -> Tensor:
    """Actions through the normalizer step of the checkpoint's preprocessor (the stats it was trained with)."""
    normalizer = next(step for step in checkpoint.preprocessor.steps if isinstance(step, NormalizerProcessorStep))
    return normalizer(create_transition(action=actions))[TransitionKey.ACTION]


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
