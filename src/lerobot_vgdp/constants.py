"""Feature keys and constants shared across the plugin, one home each (LeRobot's ``utils/constants.py`` pattern).

Pure Python on purpose: the command-line tools check their arguments against these names before they import torch,
LeRobot or MuJoCo, and the simulator's task registry (``sim/tasks.py``) is checked against ``TASK_NAMES``.
"""

# Keys the policy's preprocessor writes from the depth map and the policy reads.
POINTCLOUD_KEY = "observation.pointcloud"
POINTCLOUD_VALID_KEY = "observation.pointcloud_is_valid"
# A camera's depth map is ``<camera key>_depth`` (the data contract).
DEPTH_SUFFIX = "_depth"

# The simulated benchmark's one RGB-D camera and the dataset / policy keys of its streams.
CAMERA = "front"
RGB_KEY = f"observation.images.{CAMERA}"
DEPTH_KEY = f"{RGB_KEY}{DEPTH_SUFFIX}"

# Depth outside this range (metres) is invalid, wherever depth becomes points.
MIN_DEPTH_M = 0.05
MAX_DEPTH_M = 3.0

# The paper's whole-modality dropout rate (§III-B): the policy's default, and what the study calls its VGDP row.
MODALITY_DROPOUT_P = 0.2

# The benchmark's tasks (``sim/tasks.py`` defines each), randomization levels (L0 fixed, L1 appearance and table
# pose, L2 also the camera) and scene splits.
TASK_NAMES = ("close_box", "stack_cube", "insert_peg", "pick_place_butter", "pick_place_tomato", "pick_place_soup",
              "press_red_button")
LEVELS = (0, 1, 2)
SPLITS = ("iid", "ood")
# Depth-sensor error models of ``--env.depth_noise`` (``sim/depth_noise.py``); "none" = perfect depth.
DEPTH_NOISE_NAMES = ("none", "realsense", "heavy")
# Failed camera streams of ``--env.camera_fault``: the RGB frames arrive black, or the depth frames hold no valid pixel.
CAMERA_FAULTS = ("none", "rgb", "depth")


def check_choice(name: str, value, choices: tuple) -> None:
    """Raises a ValueError naming ``name``, the allowed values and the received one."""
    if value not in choices:
        raise ValueError(f"'{name}' must be one of {list(choices)}, got {value!r}.")


def check_choices(name: str, values: list | tuple, choices: tuple) -> None:
    """Raises a ValueError naming ``name``, the allowed values and the received list, unless ``values`` is a
    non-empty list of distinct allowed values."""
    if not values or any(v not in choices for v in values) or len(set(values)) != len(values):
        raise ValueError(f"{name} must list distinct values of {list(choices)}, got {list(values)!r}.")


def check_env_arguments(prefix: str = "", **arguments) -> None:
    """Checks any of ``task``, ``level``, ``split``, ``depth_noise``, ``camera_fault`` (one place for the simulated
    env's config and the env itself); ``prefix`` is how the caller spells them (``"--env."`` on the command line)."""
    choices = {"task": TASK_NAMES, "level": LEVELS, "split": SPLITS, "depth_noise": DEPTH_NOISE_NAMES,
               "camera_fault": CAMERA_FAULTS}
    for name, value in arguments.items():
        check_choice(f"{prefix}{name}", value, choices[name])
