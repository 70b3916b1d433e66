"""Live frames from the ``vgdp_franka`` simulator, through the env processor ``lerobot-eval`` uses.

Without a checkpoint the arm jitters around its current joint positions (small random joint targets), so the
scene is seen from a robot that moves but stays in place; with one, the policy drives it (``select_action``).
"""

from collections.abc import Iterator

import numpy as np
import torch
from lerobot.envs.utils import env_to_policy_features, preprocess_observation
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_vgdp.envs.configs import VgdpFrankaEnv
from lerobot_vgdp.policy.offline import Checkpoint
from lerobot_vgdp.viz.sources import (
    Scene,
    VizFrame,
    cloud_step,
    default_preprocessor,
    frame_view,
    reliance_values,
    scene_of,
)

JITTER_RAD = 0.02  # std of the random joint targets around the current joints when no policy acts


def env_frames(env_config: VgdpFrankaEnv, steps: int, checkpoint: Checkpoint | None = None, num_points: int = 4096,
               seed: int = 0) -> tuple[Scene, Iterator[VizFrame]]:
    """The scene and up to ``steps`` frames of one simulated episode (fewer if it ends first)."""
    from lerobot_vgdp.sim.franka_env import FrankaRGBDEnv  # MuJoCo loads only for the live mode
    from lerobot_vgdp.sim.scene import WORKSPACE_BOUNDS

    if steps < 1:
        raise ValueError(f"--steps must be a positive integer, got {steps}.")
    env = FrankaRGBDEnv(**env_config.gym_kwargs)
    observation, _ = env.reset(seed=seed)
    env_preprocessor = env_config.get_env_processors()[0]
    if checkpoint is None:
        depth_unit = "m" if env_config.depth_output_unit == "m" else "mm"
        preprocessor = default_preprocessor(
            env_to_policy_features(env_config), num_points, depth_unit,
            camera_intrinsics=env.camera.intrinsics.to_dict(),
            camera_extrinsics=env.camera.extrinsics(env.data).tolist(),
            workspace_bounds=[list(corner) for corner in WORKSPACE_BOUNDS],
        )
        step = cloud_step(preprocessor, "the env's VGDP preprocessor")
    else:
        preprocessor = checkpoint.preprocessor
        step = cloud_step(preprocessor, "the checkpoint's policy_preprocessor.json")
        checkpoint.policy.reset()

    def frames() -> Iterator[VizFrame]:
        nonlocal observation
        rng = np.random.default_rng(seed)
        try:
            for index in range(steps):
                raw = env_preprocessor(preprocess_observation(observation))
                processed = preprocessor(dict(raw))
                frame = frame_view(raw, processed, step, index, index / env_config.fps)
                if checkpoint is None:
                    state = raw[OBS_STATE][0].numpy()
                    target = state + rng.normal(0.0, JITTER_RAD, state.shape)
                    frame.action = np.clip(target, env.action_space.low, env.action_space.high).astype(np.float32)
                else:
                    act(checkpoint, processed, frame, seed)
                yield frame
                observation, _, terminated, truncated, _ = env.step(frame.action)
                if terminated or truncated:
                    break
        finally:
            env.close()

    return scene_of(step, f"vgdp_franka/{env_config.task}/level{env_config.level}"), frames()


@torch.no_grad()
def act(checkpoint: Checkpoint, processed: dict, frame: VizFrame, seed: int) -> None:
    """The policy's action for this frame, its current chunk and its reliance, written into ``frame``.

    The chunk and the observation window are read from the policy's own queues (what ``select_action`` planned
    from and executes next), so the display is the rollout itself rather than a second, differently sampled plan.
    """
    policy, postprocessor = checkpoint.policy, checkpoint.postprocessor
    torch.manual_seed(seed + frame.index)
    executed = policy.select_action(processed)
    queued = list(policy._queues[ACTION])
    chunk = torch.stack([executed, *queued], dim=1)
    frame.predicted_chunk = postprocessor(chunk)[0].numpy()
    frame.action = frame.predicted_chunk[0]
    window = {k: torch.stack(list(q), dim=1) for k, q in policy._queues.items() if k != ACTION}
    frame.reliance = reliance_values(checkpoint, window, seed)
