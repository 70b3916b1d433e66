"""Meta-World's task names, instructions, scripted policies and difficulty groups (from LeRobot's own table), and the
fixed settings of the ``vgdp_metaworld`` env, one home each.

Pure lookups (no Meta-World, no MuJoCo), so ``--env.task`` and ``vgdp-generate-demos --task`` are checked before
anything heavy loads. A task is named as LeRobot names it (``box-close-v3``); ``box-close`` and LeRobot's
``metaworld-box-close-v3`` mean the same task.
"""

import functools
import importlib.util

from lerobot_vgdp.lerobot_compat import metaworld_task_table

VERSION_SUFFIX = "-v3"
LEROBOT_PREFIX = "metaworld-"
CAMERA = "corner2"
# DP3's corner2 placement (its metaworld_wrapper.py); LeRobot's --env.type=metaworld puts it at (0.75, 0.075, 0.7).
DP3_CAMERA_POSITION = (0.6, 0.295, 0.8)
# Meta-World's own task horizon (SawyerXYZEnv.max_path_length): it refuses to step further.
MAX_EPISODE_STEPS = 500
FPS = 80  # Meta-World's control rate: 1 / (frame_skip 5 x timestep 2.5 ms), LeRobot's fps for it
INSTALL_HINT = "Meta-World is not installed: pip install 'lerobot_policy_vgdp[metaworld]'"


class MetaworldMissingError(ImportError):
    """The optional ``metaworld`` package is not installed."""


def require_metaworld() -> None:
    """Raises :class:`MetaworldMissingError` (one line naming the extra) unless ``metaworld`` is importable."""
    if importlib.util.find_spec("metaworld") is None:
        raise MetaworldMissingError(INSTALL_HINT)


@functools.cache
def _table() -> dict:
    return metaworld_task_table()


def task_names() -> list[str]:
    """Every Meta-World task, sorted (``assembly-v3`` ... ``window-open-v3``)."""
    return sorted(_table()["TASK_DESCRIPTIONS"])


def canonical_task(name: str, argument: str = "task") -> str:
    """``box-close`` / ``box-close-v3`` / ``metaworld-box-close-v3`` → ``box-close-v3``; any other name is a
    ValueError naming ``argument`` and listing the valid names."""
    task = str(name).removeprefix(LEROBOT_PREFIX)
    if not task.endswith(VERSION_SUFFIX):
        task += VERSION_SUFFIX
    if task not in _table()["TASK_DESCRIPTIONS"]:
        valid = ", ".join(name.removesuffix(VERSION_SUFFIX) for name in task_names())
        raise ValueError(f"'{argument}' must be a Meta-World task, got {name!r}; valid tasks: {valid}.")
    return task


def task_description(task: str) -> str:
    """The task's language instruction (what ``lerobot-eval`` hands a policy as ``task``)."""
    return _table()["TASK_DESCRIPTIONS"][canonical_task(task)]


def expert_policy_name(task: str) -> str:
    """The class name of the task's scripted policy in ``metaworld.policies``."""
    return _table()["TASK_POLICY_MAPPING"][canonical_task(task)]


def difficulty(task: str) -> str:
    """The task's difficulty group: ``easy``, ``medium``, ``hard`` or ``very_hard`` (DP3's Table I split)."""
    task = canonical_task(task)
    return next(group for group, tasks in _table()["DIFFICULTY_TO_TASKS"].items() if task in tasks)
