"""Load a VGDP checkpoint and drive the simulated Franka with it, step by step, the way `lerobot-eval` does.

    python examples/act_with_checkpoint.py --checkpoint outputs/demo/train/checkpoints/last/pretrained_model

The env's observation goes through LeRobot's `preprocess_observation`, the env's own processor (which moves the
metric depth to `observation.images.front_depth` in mm), then the policy's saved preprocessor (depth → point cloud,
normalization), `select_action` and the saved postprocessor (unnormalization).
"""

import argparse
from pathlib import Path

import gymnasium as gym
import torch
from lerobot.envs.utils import preprocess_observation
from lerobot.policies.factory import make_pre_post_processors

from lerobot_vgdp.envs.configs import VgdpFrankaEnv
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--task", default="close_box")
    parser.add_argument("--level", type=int, default=0)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    policy = VGDPPolicy.from_pretrained(args.checkpoint)
    preprocessor, postprocessor = make_pre_post_processors(policy.config, pretrained_path=str(args.checkpoint))
    env_config = VgdpFrankaEnv(task=args.task, level=args.level, image_size=args.image_size)
    env_preprocessor, _ = env_config.get_env_processors()
    env = gym.make(env_config.gym_id, **env_config.gym_kwargs)

    observation, _ = env.reset(seed=args.seed)
    policy.reset()
    for step in range(env.spec.max_episode_steps or 200):  # noqa: B007  (printed after the loop)
        batch = env_preprocessor(preprocess_observation(add_batch_dim(observation)))
        with torch.no_grad():
            action = postprocessor(policy.select_action(preprocessor(batch)))
        observation, _, terminated, truncated, info = env.step(action[0].numpy())
        if terminated or truncated:
            break
    print(f"{args.task}: {'success' if info.get('is_success') else 'no success'} after {step + 1} steps")
    env.close()


def add_batch_dim(observation: dict) -> dict:
    """A single env's observation as a batch of one (the nested "pixels" dict too), as vector envs return it."""
    return {k: add_batch_dim(v) if isinstance(v, dict) else v[None] for k, v in observation.items()}


if __name__ == "__main__":
    main()
