"""The Franka's joint/gripper conventions, shared by the simulated env, the MuJoCo and real robot backends and GELLO.

Pure numpy on purpose: the robot and teleoperator configs need these numbers at ``import lerobot_policy_vgdp``
(which every LeRobot CLI does), and importing :mod:`lerobot_vgdp.sim.franka_model` would load MuJoCo there.

- state ``observation.state`` (8): 7 joint positions (rad) + gripper opening width (m, 0 closed … 0.08 open);
- action (8): 7 absolute joint-position targets (rad) + gripper target width (m).
"""

import numpy as np

# Feature names of the 8-vector state and action (same on the real robot).
MOTOR_NAMES: tuple[str, ...] = tuple(f"joint_{i}.pos" for i in range(1, 8)) + ("gripper.pos",)

# Joint ranges (rad), rows = joints 1..7, columns = (low, high): Franka's published limits.
JOINT_LIMITS = np.array(
    [
        [-2.8973, 2.8973],
        [-1.7628, 1.7628],
        [-2.8973, 2.8973],
        [-3.0718, -0.4],
        [-2.8973, 2.8973],
        [-0.0175, 3.7525],
        [-2.8973, 2.8973],
    ]
)
# Franka's usual "ready" pose: hand 0.49 m above the base, 0.31 m in front of it, pointing down, fingers along y.
HOME_QPOS = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
# Each finger slides 0..0.04 m, the opening width is the sum of both.
GRIPPER_MAX_WIDTH = 0.08
