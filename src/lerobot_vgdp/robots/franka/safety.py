"""Checks between a requested action and the arm: finite values, joint limits, per-step change, the start
offset, the workspace box and table plane, freshness."""

from dataclasses import dataclass

import numpy as np

from lerobot_vgdp.franka_conventions import GRIPPER_MAX_WIDTH, JOINT_LIMITS, MOTOR_NAMES

from .kinematics import checked_points

# Bisection steps when a target leaves the workspace: the arm stops within 1/2^8 of its step from the boundary.
BOUNDARY_SEARCH_STEPS = 8


class UnsafeActionError(ValueError):
    """An action that must not reach the arm (missing key, NaN/inf, far from the arm at the start)."""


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
    requested: np.ndarray,
    measured: np.ndarray,
    max_joint_step: float,
    limit_margin: float,
    joint_limits: np.ndarray = JOINT_LIMITS,
) -> np.ndarray:
    """Clamps joint targets into ``joint_limits`` (minus a margin) and to ±``max_joint_step`` around the
    measured pose, and the gripper width into [0, max width]."""
    lower, upper = joint_limits[:, 0] + limit_margin, joint_limits[:, 1] - limit_margin
    joints = np.clip(requested[:7], lower, upper)
    joints = np.clip(joints, measured[:7] - max_joint_step, measured[:7] + max_joint_step)
    # The measured pose itself may sit just outside the margin; the limits win over the step bound.
    joints = np.clip(joints, lower, upper)
    return np.append(joints, np.clip(requested[7], 0.0, GRIPPER_MAX_WIDTH))


def check_start_offset(requested: np.ndarray, measured: np.ndarray, max_offset: float) -> None:
    """Refuses a first action whose joint targets are further than ``max_offset`` (rad) from the arm."""
    offsets = np.abs(requested[:7] - measured[:7])
    far = [index for index, offset in enumerate(offsets) if offset > max_offset]
    if far:
        details = ", ".join(
            f"{MOTOR_NAMES[index]}: requested {requested[index]:+.3f}, arm at {measured[index]:+.3f} "
            f"({offsets[index]:.2f} rad apart)" for index in far
        )
        raise UnsafeActionError(
            f"Franka: the first action is too far from the arm ({details}; at most max_start_offset_rad="
            f"{max_offset} rad). Bring GELLO to the arm's pose (or the arm to the start of the replayed "
            "episode / policy) and start again."
        )


@dataclass(frozen=True)
class Workspace:
    """The box the tool centre point stays in and the plane the arm stays above (base frame, m)."""

    box_min: np.ndarray
    box_max: np.ndarray
    table_z: float

    def violation(self, joints: np.ndarray) -> tuple[float, str]:
        """How far (m) the arm at ``joints`` is outside the workspace, and where; ``(0.0, "")`` inside."""
        points = checked_points(joints)
        tcp = points["tcp"]
        worst, where = 0.0, ""
        outside_box = np.maximum(self.box_min - tcp, tcp - self.box_max)
        for axis, axis_name in enumerate("xyz"):
            if outside_box[axis] > worst:
                worst = float(outside_box[axis])
                where = (f"tool centre point {axis_name}={tcp[axis]:.3f} m outside the workspace box "
                         f"[{self.box_min[axis]:.3f}, {self.box_max[axis]:.3f}]")
        for name, point in points.items():
            if self.table_z - point[2] > worst:
                worst = float(self.table_z - point[2])
                where = f"{name} z={point[2]:.3f} m below the table limit {self.table_z:.3f} m"
        return worst, where


def keep_in_workspace(targets: np.ndarray, measured: np.ndarray, workspace: Workspace) -> tuple[np.ndarray, str]:
    """Joint targets the arm may go to without leaving the workspace, and why they were cut ("" if not).

    Inside, a target that leaves the workspace is cut back along its step to the boundary. Outside (the arm
    was moved there by hand, or started there), only a step that reduces the violation is allowed.
    """
    target_violation, where = workspace.violation(targets[:7])
    if target_violation == 0.0:
        return targets, ""
    measured_violation, _ = workspace.violation(measured[:7])
    if measured_violation > 0.0:
        if target_violation < measured_violation:
            return targets, ""
        return np.append(measured[:7], targets[7]), where
    inside, outside = 0.0, 1.0
    step = targets[:7] - measured[:7]
    for _ in range(BOUNDARY_SEARCH_STEPS):
        middle = (inside + outside) / 2
        if workspace.violation(measured[:7] + middle * step)[0] == 0.0:
            inside = middle
        else:
            outside = middle
    return np.append(measured[:7] + inside * step, targets[7]), where
