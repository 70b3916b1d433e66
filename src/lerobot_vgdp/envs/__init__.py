"""The simulated Franka RGB-D benchmark as a LeRobot env plugin: ``vgdp_franka`` (``lerobot-eval --env.type=...``).

:mod:`lerobot_vgdp.envs.configs` (no MuJoCo) registers the env type, its gym id and its env processor step; the
simulator itself (scenes, tasks, randomization, experts, the gym env) is :mod:`lerobot_vgdp.sim`, imported only
when an env is made.
"""
