"""Checks between a requested action and the arm: finite values, joint limits, per-step change, freshness."""

import numpy as np

from lerobot_vgdp.franka_conventions import GRIPPER_MAX_WIDTH, JOINT_LIMITS, MOTOR_NAMES


class UnsafeActionError(ValueError):
    """An action that must not reach the arm (missing key, NaN/inf)."""


class StaleObservationError(RuntimeError):
    """The observation the action was computed from is too old to act on."""


def action_to_vector(action: dict) -> np.ndarray:
    """The 8 targets of ``action`` in :data:`MOTOR_NAMES` order; rejects missing and non-finite values."""
    missing = [name for name in MOTOR_NAMES if name not in action]
    if missing:
        raise UnsafeActionError(f"Franka action lacks {missing}; expected the keys {list(MOTOR_NAMES)}.")
    vector = np.array([float(action[name]) for name in MOTOR_NAMES], dtype=np.float64)
    bad = [name for name, value in zip(MOTOR_NAMES, vector, strict=True) if not np.isfinite(value)]
    if bad:
        raise UnsafeActionError(
            f"Franka action has non-finite values for {bad} ({[action[name] for name in bad]}); refusing to move."
        )
    return vector


def limit_targets(
    requested: np.ndarray, measured: np.ndarray, max_joint_step: float, limit_margin: float
) -> np.ndarray:
    """Clamps joint targets into the joint limits (minus a margin) and to ±``max_joint_step`` around the
    measured pose, and the gripper width into [0, max width]."""
    lower, upper = JOINT_LIMITS[:, 0] + limit_margin, JOINT_LIMITS[:, 1] - limit_margin
    joints = np.clip(requested[:7], lower, upper)
    joints = np.clip(joints, measured[:7] - max_joint_step, measured[:7] + max_joint_step)
    # The measured pose itself may sit just outside the margin; the limits win over the step bound.
    joints = np.clip(joints, lower, upper)
    return np.append(joints, np.clip(requested[7], 0.0, GRIPPER_MAX_WIDTH))
