"""LeRobot env plugin ``vgdp_metaworld``: Meta-World with metric depth of one camera, for ``lerobot-eval``.

``lerobot-eval --policy.path=... --env.type=vgdp_metaworld --env.task=box-close``

LeRobot's own ``--env.type=metaworld`` gives RGB only; this one adds the camera's depth (moved to the data
contract's ``observation.images.corner2_depth`` by the same env step as ``vgdp_franka``'s) and keeps LeRobot's
Meta-World state, action and task conventions (``lerobot_vgdp.sim.metaworld_env``). Light to import, like
``lerobot_vgdp.envs.configs``: Meta-World and MuJoCo load when an env is made; a missing ``metaworld`` package is
reported when the config is built, in one line naming the extra to install.
"""

from dataclasses import dataclass, field

import gymnasium as gym
from lerobot.configs import PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import OBS_IMAGES

from lerobot_vgdp.envs.configs import depth_env_processors, rgbd_env_features
from lerobot_vgdp.envs.metaworld_tasks import (
    CAMERA,
    DP3_CAMERA_POSITION,
    FPS,
    MAX_EPISODE_STEPS,
    canonical_task,
    require_metaworld,
)

# The namespace is the module that registers the id when imported (LeRobot 0.7's env workers import it by name).
GYM_ID = "lerobot_policy_vgdp/MetaworldRGBD-v0"
RGB_KEY = f"{OBS_IMAGES}.{CAMERA}"
DEPTH_KEY = f"{RGB_KEY}_depth"

if GYM_ID not in gym.registry:
    gym.register(id=GYM_ID, entry_point="lerobot_vgdp.sim.metaworld_env:MetaworldRGBDEnv")


@EnvConfig.register_subclass("vgdp_metaworld")
@dataclass
class VgdpMetaworldEnv(EnvConfig):
    """One Meta-World task (``*-v3``) seen by an RGB-D ``corner2`` camera; success is Meta-World's own.

    Args:
        task: Meta-World task, as LeRobot names it (``box-close-v3``); ``box-close`` works too.
        image_size: Square RGB and depth image side (pixels).
        camera_position: World position of the ``corner2`` camera; default DP3's placement (LeRobot's
            ``--env.type=metaworld`` uses (0.75, 0.075, 0.7)).
        fps: Meta-World's control rate (Hz), fixed by its simulation; also the dataset fps of its demonstrations.
        episode_length: Steps per episode, at most Meta-World's 500.
        depth_output_unit: Unit of ``observation.images.corner2_depth`` given to the policy (as the training
            dataset's): ``"mm"`` (integer, as an RGB-D camera) or ``"m"``.
        video_size: Square side of the frames ``lerobot-eval`` records as videos; None = the observation itself.
    """

    task: str | None = "box-close-v3"
    image_size: int = 128
    camera_position: tuple[float, float, float] = DP3_CAMERA_POSITION
    fps: int = FPS
    episode_length: int = MAX_EPISODE_STEPS
    depth_output_unit: str = "mm"
    video_size: int | None = 256
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        require_metaworld()
        self.task = canonical_task(self.task, "--env.task")
        if self.fps != FPS:
            raise ValueError(f"'--env.fps' of Meta-World is fixed by its simulation at {FPS}, got {self.fps}.")
        if not 1 <= self.episode_length <= MAX_EPISODE_STEPS:
            raise ValueError(f"'--env.episode_length' must be in [1, {MAX_EPISODE_STEPS}], got {self.episode_length}.")
        self.features, self.features_map = rgbd_env_features(CAMERA, self.image_size, action_dim=4)

    @property
    def package_name(self) -> str:
        return "lerobot_vgdp.envs.metaworld"

    @property
    def gym_id(self) -> str:
        return GYM_ID

    @property
    def gym_kwargs(self) -> dict:
        return {
            "task": self.task,
            "image_size": self.image_size,
            "camera_position": tuple(self.camera_position),
            "episode_length": self.episode_length,
            "video_size": self.video_size,
        }

    def get_env_processors(self):
        return depth_env_processors(CAMERA, self.depth_output_unit)
