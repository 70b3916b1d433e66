"""Visual-Geometry Diffusion Policy (VGDP) for LeRobot.

Importing this package is light (no torch, LeRobot or MuJoCo), so the ``vgdp-*`` tools answer ``--help`` at once.
:func:`register` makes everything LeRobot's stock commands look up by name known to LeRobot:

- the policy config ``vgdp`` (``lerobot-train --policy.type=vgdp``),
- the processor steps ``vgdp_unpack_depth``, ``vgdp_depth_to_metres``, ``vgdp_depth_to_pointcloud`` and
  ``vgdp_check_input_shapes`` (rebuilt from ``policy_preprocessor.json``),
- the simulated Franka RGB-D env ``vgdp_franka`` (``lerobot-eval --env.type=vgdp_franka``) and Meta-World with
  depth, ``vgdp_metaworld`` (its ``metaworld`` package is an optional extra),
- the Franka robot and the GELLO teleoperator (``lerobot-record/-replay/-teleoperate/-rollout``),

makes LeRobot's parser print the plugin configs' own messages for bad values (``lerobot_vgdp.config_errors``),
and puts the fast dataset reader (``lerobot_vgdp.datasets``: decoded-frame cache, in-memory columns) behind
LeRobot's; it returns the same samples, and ``VGDP_FAST_READER=0`` turns it off.

LeRobot imports the distribution's module ``lerobot_policy_vgdp`` by itself (its name starts with
``lerobot_policy_``), which calls :func:`register`; from Python, ``import lerobot_policy_vgdp`` does the same.
Heavy or hardware-only dependencies (MuJoCo rendering, pyrealsense2, franky) load only in the modules that need them.
"""

_registered = False


def register() -> None:
    """Registers the policy, its processor steps, the env, the robot and the teleoperator with LeRobot (once)."""
    global _registered
    if _registered:
        return
    from lerobot_vgdp import datasets  # noqa: F401  (installs the fast reader)
    from lerobot_vgdp.cameras import configs as _camera_configs  # noqa: F401  (mujoco_rgbd, realsense_rgbd)
    from lerobot_vgdp.config_errors import install_config_error_messages
    from lerobot_vgdp.envs import configs as _env_configs  # noqa: F401  (vgdp_franka + its env processor step)
    from lerobot_vgdp.envs import metaworld as _metaworld_env  # noqa: F401  (vgdp_metaworld)
    from lerobot_vgdp.geometry import depth as _depth_step  # noqa: F401  (vgdp_depth_to_metres)
    from lerobot_vgdp.geometry import packed_depth as _packed_depth  # noqa: F401  (vgdp_unpack_depth)
    from lerobot_vgdp.geometry import processor_step as _processor_step  # noqa: F401  (vgdp_depth_to_pointcloud)
    from lerobot_vgdp.lerobot_compat import install_model_card_section
    from lerobot_vgdp.policy import configuration_vgdp as _policy_config  # noqa: F401  (vgdp, vgdp_adam)
    from lerobot_vgdp.policy import input_check as _input_check  # noqa: F401  (vgdp_check_input_shapes)
    from lerobot_vgdp.robots.franka import config_franka as _robot_config  # noqa: F401  (franka)
    from lerobot_vgdp.teleoperators.gello import config_gello as _teleop_config  # noqa: F401  (gello)

    install_model_card_section(_model_card_section)
    install_config_error_messages()  # a bad --policy.* value prints the config's own message, not draccus's
    _registered = True


def _model_card_section(config) -> str:
    from lerobot_vgdp.policy.modeling_vgdp import model_card_section  # the network code loads only for a card

    return model_card_section(config)


def __getattr__(name: str):
    if name == "VGDPConfig":
        register()
        from lerobot_vgdp.policy.configuration_vgdp import VGDPConfig

        return VGDPConfig
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["VGDPConfig", "register"]
