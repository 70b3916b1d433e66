"""The benchmark's tasks, each a small declarative definition: objects, start-pose ranges, success check,
episode length, language instruction, and the end-effector waypoints of its scripted expert.

Positions in placement ranges are in the table's frame (origin at the centre of the table top, which is
shifted/rotated at level >= 1); everything the success checks and plans see is in the world = robot base frame.
"""

from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from lerobot_vgdp.constants import TASK_NAMES, check_choice
from lerobot_vgdp.sim.franka_model import GRIPPER_MAX_WIDTH, ROBOT_BODY_PREFIX
from lerobot_vgdp.sim.scene import ButtonSpec, ContainerSpec, ObjectSpec

# The end-effector site sits in the middle of the finger pads; the fingertips reach this far below it.
FINGERTIP_BELOW_SITE = 0.05
# Lowest site height that keeps the fingertips 5 mm above the table top.
MIN_GRASP_Z = FINGERTIP_BELOW_SITE + 0.005
OPEN, CLOSED = GRIPPER_MAX_WIDTH, 0.0
ENTRY_SETTLE_STEPS = 2  # control steps at rest above a tight fit before entering it
# OOD start poses: the placement ranges widened by these margins, minus the IID rectangle (a held-out ring).
OOD_POSITION_MARGIN = 0.04
OOD_YAW_MARGIN = 0.2


@dataclass(frozen=True)
class Placement:
    """Where an object or fixture may start, in the table frame.

    Args:
        x: (low, high) range of the x coordinate (m, +x points away from the robot).
        y: (low, high) range of the y coordinate (m).
        yaw: (low, high) range of the rotation about z (rad).
        clearance: Radius (m) kept free of other items' centres.
    """

    x: tuple[float, float]
    y: tuple[float, float]
    yaw: tuple[float, float] = (0.0, 0.0)
    clearance: float = 0.08

    def draw(self, rng: np.random.Generator, split: str) -> tuple[float, float, float]:
        """One start pose (x, y, yaw). IID: uniform in the ranges. OOD: uniform in the ranges widened by
        ``OOD_POSITION_MARGIN`` (and a yaw range by ``OOD_YAW_MARGIN``) but outside the IID x-y rectangle, so no
        OOD position was ever demonstrated (the paper's real-robot OOD grid: positions beyond the trained ones)."""
        if split == "iid":
            return rng.uniform(*self.x), rng.uniform(*self.y), rng.uniform(*self.yaw)
        x_range, y_range = _widened(self.x, OOD_POSITION_MARGIN), _widened(self.y, OOD_POSITION_MARGIN)
        yaw_range = self.yaw if self.yaw[0] == self.yaw[1] else _widened(self.yaw, OOD_YAW_MARGIN)
        while True:
            x, y = rng.uniform(*x_range), rng.uniform(*y_range)
            if not (self.x[0] <= x <= self.x[1] and self.y[0] <= y <= self.y[1]):
                return x, y, rng.uniform(*yaw_range)


def _widened(bounds: tuple[float, float], margin: float) -> tuple[float, float]:
    return bounds[0] - margin, bounds[1] + margin


@dataclass(frozen=True)
class Waypoint:
    """An end-effector goal: site position (world, m), hand yaw (rad), gripper width (m).

    Args:
        position: Target position of the end-effector site.
        yaw: Rotation of the hand about the vertical (0 = fingers open along the world y axis).
        gripper: Target opening width.
        wait_steps: Control steps to stay at the goal after reaching it (lets the fingers close/open).
    """

    position: np.ndarray
    yaw: float
    gripper: float
    wait_steps: int = 0


@dataclass(frozen=True)
class TaskDefinition:
    """One benchmark task.

    Args:
        name: Task id used on the command line (``--env.task``).
        language: Instruction given to language-conditioned policies (LeRobot's ``task``).
        objects: Free rigid objects.
        containers: Static fixtures attached to the table (basket, box, peg hole).
        placements: Start-pose range of every object and container, by name.
        max_steps: Episode length in control steps.
        success: ``(model, data) -> bool``.
        plan: ``(model, data) -> waypoints`` of the scripted expert, computed from the start state.
        buttons: Push buttons fixed to the table.
        failure: ``(model, data) -> bool``: the episode has failed for good (it ends, unsuccessful); None: never.
        fixed_hues: Colour hue (0..1) an item keeps at every randomization level (the colour that names it).
        hue_margin: Smallest hue distance of every other randomized item from each fixed hue.
    """

    name: str
    language: str
    objects: tuple[ObjectSpec, ...]
    containers: tuple[ContainerSpec, ...]
    placements: dict[str, Placement]
    max_steps: int
    success: Callable[[mujoco.MjModel, mujoco.MjData], bool]
    plan: Callable[[mujoco.MjModel, mujoco.MjData], list[Waypoint]]
    buttons: tuple[ButtonSpec, ...] = ()
    failure: Callable[[mujoco.MjModel, mujoco.MjData], bool] | None = None
    fixed_hues: dict[str, float] = field(default_factory=dict)
    hue_margin: float = 0.0

    @property
    def colored(self) -> tuple[str, ...]:
        """Every item whose colour the randomization levels vary (objects, containers, buttons)."""
        return tuple(item.name for item in (*self.objects, *self.containers, *self.buttons))


def body_yaw(data: mujoco.MjData, name: str) -> float:
    w, x, y, z = data.body(name).xquat
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def held_by_robot(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> bool:
    """Whether body ``name`` touches the robot: placing tasks only succeed once the object is let go."""
    body = model.body(name).id
    for contact in data.contact[: data.ncon]:
        bodies = model.geom_bodyid[[contact.geom1, contact.geom2]]
        if body in bodies and any(model.body(b).name.startswith(ROBOT_BODY_PREFIX) for b in bodies):
            return True
    return False


def symmetric_yaw(yaw: float, period: float) -> float:
    """The equivalent yaw in [-period/2, period/2) of an object that looks the same every ``period`` rad."""
    return float((yaw + period / 2) % period - period / 2)


def pick_and_place(grasp: np.ndarray, grasp_yaw: float, release: np.ndarray, release_yaw: float,
                   carry_height: float, entry_height: float | None = None) -> list[Waypoint]:
    """Hover, descend, close, lift to ``carry_height``, move over ``release``, descend, open, retreat upwards.

    With ``entry_height`` the descent stops that far above ``release`` until the arm is at rest, so a tight fit
    is entered slowly and straight (a long fast descent drifts sideways by up to a centimetre).
    """
    above = np.array([0, 0, carry_height])
    grasp_hover = np.append(grasp[:2], carry_height)
    release_hover = np.append(release[:2], carry_height)
    entry = [] if entry_height is None else [
        Waypoint(release + np.array([0, 0, entry_height]), release_yaw, CLOSED, wait_steps=ENTRY_SETTLE_STEPS)
    ]
    return [
        Waypoint(grasp_hover, grasp_yaw, OPEN),
        Waypoint(grasp, grasp_yaw, OPEN, wait_steps=1),
        Waypoint(grasp, grasp_yaw, CLOSED, wait_steps=4),
        Waypoint(grasp_hover, grasp_yaw, CLOSED),
        Waypoint(release_hover, release_yaw, CLOSED),
        *entry,
        Waypoint(release, release_yaw, CLOSED, wait_steps=1),
        Waypoint(release, release_yaw, OPEN, wait_steps=3),
        Waypoint(release + above * 0.5, release_yaw, OPEN, wait_steps=2),
    ]


def grasp_point(data: mujoco.MjData, obj: ObjectSpec, below_top: float | None = None) -> np.ndarray:
    """Site position that grasps ``obj`` at its centre height (or ``below_top`` under its top), fingertips clear."""
    centre = data.body(obj.name).xpos.copy()
    if below_top is not None:
        centre[2] = centre[2] + obj.half_height - below_top
    centre[2] = max(centre[2], MIN_GRASP_Z)
    return centre


# ------------------------------------------------------------------ stack_cube
SMALL_CUBE = ObjectSpec("small_cube", "box", (0.02, 0.02, 0.02), (0.85, 0.15, 0.15, 1), mass=0.05)
LARGE_CUBE = ObjectSpec("large_cube", "box", (0.026, 0.026, 0.026), (0.15, 0.7, 0.2, 1), mass=0.2)


def _stack_success(model, data) -> bool:
    offset = data.body(SMALL_CUBE.name).xpos - data.body(LARGE_CUBE.name).xpos
    resting_height = SMALL_CUBE.half_height + LARGE_CUBE.half_height
    stacked = np.linalg.norm(offset[:2]) < 0.02 and abs(offset[2] - resting_height) < 0.01
    return bool(stacked and not held_by_robot(model, data, SMALL_CUBE.name))


def _stack_plan(model, data) -> list[Waypoint]:
    grasp = grasp_point(data, SMALL_CUBE)
    site_above_centre = grasp[2] - data.body(SMALL_CUBE.name).xpos[2]
    large = data.body(LARGE_CUBE.name).xpos
    # release with the small cube's bottom 5 mm above the large cube's top
    release_z = large[2] + LARGE_CUBE.half_height + SMALL_CUBE.half_height + 0.005 + site_above_centre
    return pick_and_place(
        grasp, symmetric_yaw(body_yaw(data, SMALL_CUBE.name), np.pi / 2),
        np.append(large[:2], release_z), symmetric_yaw(body_yaw(data, LARGE_CUBE.name), np.pi / 2),
        carry_height=0.2,
    )


# ------------------------------------------------------------------ pick_place_<target>
PICKABLE = {
    "butter": ObjectSpec("butter", "box", (0.045, 0.02, 0.016), (0.95, 0.85, 0.35, 1), mass=0.1),
    "tomato": ObjectSpec("tomato", "sphere", (0.024,), (0.85, 0.1, 0.05, 1), mass=0.08),
    "soup": ObjectSpec("soup", "cylinder", (0.026, 0.04), (0.75, 0.2, 0.15, 1), mass=0.15),
}
# Boxes look the same after half a turn; the fingers must close across the butter's short side.
_GRASP_YAW_PERIOD = {"butter": np.pi, "tomato": None, "soup": None}
BASKET = ContainerSpec("basket", (0.08, 0.10), height=0.05, wall=0.01, rgba=(0.55, 0.4, 0.25, 1))


def _inside_basket(data, name: str) -> bool:
    relative = data.body(name).xpos - data.body(BASKET.name).xpos
    yaw = body_yaw(data, BASKET.name)
    local_x = np.cos(yaw) * relative[0] + np.sin(yaw) * relative[1]
    local_y = -np.sin(yaw) * relative[0] + np.cos(yaw) * relative[1]
    ix, iy = BASKET.inner_half_size
    return bool(abs(local_x) < ix and abs(local_y) < iy and relative[2] < BASKET.height)


def _pick_place_task(target: str) -> TaskDefinition:
    obj = PICKABLE[target]
    period = _GRASP_YAW_PERIOD[target]

    def plan(model, data) -> list[Waypoint]:
        yaw = symmetric_yaw(body_yaw(data, obj.name), period) if period else 0.0
        basket = data.body(BASKET.name).xpos
        release = np.array([basket[0], basket[1], BASKET.height + MIN_GRASP_Z + 0.03])
        return pick_and_place(grasp_point(data, obj), yaw, release, yaw, carry_height=0.22)

    placements = {name: Placement(x=(-0.22, 0.02), y=(-0.05, 0.25), yaw=(-0.6, 0.6)) for name in PICKABLE}
    placements[BASKET.name] = Placement(x=(-0.15, 0.0), y=(-0.25, -0.18), yaw=(-0.2, 0.2), clearance=0.2)
    return TaskDefinition(
        name=f"pick_place_{target}",
        language=f"pick up the {target} and put it in the basket",
        objects=tuple(PICKABLE.values()),
        containers=(BASKET,),
        placements=placements,
        max_steps=90,
        success=lambda model, data: _inside_basket(data, obj.name) and not held_by_robot(model, data, obj.name),
        plan=plan,
    )


# ------------------------------------------------------------------ insert_peg
PEG = ObjectSpec("peg", "cylinder", (0.012, 0.05), (0.2, 0.4, 0.85, 1), mass=0.05)
# 4 mm per side around the 24 mm peg: 8 mm diametral clearance.
PEG_HOLE = ContainerSpec("peg_hole", (0.016, 0.016), height=0.04, wall=0.025, rgba=(0.5, 0.5, 0.55, 1), floor=False)
PEG_GRASP_BELOW_TOP = 0.025


def _peg_success(model, data) -> bool:
    offset = data.body(PEG.name).xpos - data.body(PEG_HOLE.name).xpos
    peg_bottom = data.body(PEG.name).xpos[2] - PEG.half_height
    inserted = np.linalg.norm(offset[:2]) < 0.008 and peg_bottom < PEG_HOLE.height - 0.025
    return bool(inserted and not held_by_robot(model, data, PEG.name))


def _peg_plan(model, data) -> list[Waypoint]:
    grasp = grasp_point(data, PEG, below_top=PEG_GRASP_BELOW_TOP)
    site_above_peg_bottom = grasp[2] - (data.body(PEG.name).xpos[2] - PEG.half_height)
    hole = data.body(PEG_HOLE.name).xpos
    release = np.array([hole[0], hole[1], 0.005 + site_above_peg_bottom])
    return pick_and_place(grasp, 0.0, release, 0.0, carry_height=site_above_peg_bottom + PEG_HOLE.height + 0.05,
                          entry_height=PEG_HOLE.height)


# ------------------------------------------------------------------ close_box
BOX = ContainerSpec("box", (0.06, 0.08), height=0.07, wall=0.01, rgba=(0.6, 0.45, 0.3, 1), lid_open_angle=1.0)
BOX_HINGE = f"{BOX.name}_hinge"
LID_PUSH_RADIUS = 0.1


def _box_success(model, data) -> bool:
    return bool(data.joint(BOX_HINGE).qpos[0] < 0.1)


def _box_plan(model, data) -> list[Waypoint]:
    """Touch the open lid's outer face near its free edge with closed fingers and sweep it shut along its arc."""
    yaw = body_yaw(data, BOX.name)
    heading = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    hinge = data.body(BOX.name).xpos + BOX.outer_half_size[0] * heading + np.array([0, 0, BOX.height])

    def on_lid(angle: float, standoff: float) -> np.ndarray:
        along = -np.cos(angle) * heading + np.array([0, 0, np.sin(angle)])
        normal = np.sin(angle) * heading + np.array([0, 0, np.cos(angle)])
        # the fingertips, not the site, touch the lid
        return hinge + LID_PUSH_RADIUS * along + standoff * normal + np.array([0, 0, FINGERTIP_BELOW_SITE])

    start = data.joint(BOX_HINGE).qpos[0]
    sweep = [Waypoint(on_lid(angle, 0.005), yaw, CLOSED) for angle in np.linspace(start, -0.05, 6)]
    return [
        Waypoint(on_lid(start, 0.05) + np.array([0, 0, 0.08]), yaw, CLOSED),
        Waypoint(on_lid(start, 0.03), yaw, CLOSED),
        *sweep,
        Waypoint(on_lid(0.0, 0.06), yaw, CLOSED, wait_steps=2),
    ]


# ------------------------------------------------------------------ press_red_button
# Three buttons of one shape, size and start-pose range: only the colour tells the target (always the first,
# red) from the distractors, so a policy that sees the geometry alone can do no better than one in three.
BUTTON_SHAPE = {"radius": 0.04, "housing_height": 0.025, "cap_height": 0.02, "travel": 0.012, "stiffness": 400.0}
BUTTONS = (
    ButtonSpec("button_target", rgba=(0.85, 0.1, 0.08, 1), **BUTTON_SHAPE),
    ButtonSpec("button_other_a", rgba=(0.1, 0.6, 0.2, 1), **BUTTON_SHAPE),
    ButtonSpec("button_other_b", rgba=(0.15, 0.3, 0.85, 1), **BUTTON_SHAPE),
)
TARGET_HUE = 0.0  # red, at every level
PRESSED_DEPTH = 0.008  # cap travel (m) that counts as a press
BUTTON_PLACEMENT = Placement(x=(-0.15, 0.1), y=(-0.22, 0.22), clearance=0.15)


def button_pressed(data: mujoco.MjData, button: ButtonSpec) -> bool:
    return bool(data.joint(button.press_joint).qpos[0] < -PRESSED_DEPTH)


def _press_plan(model, data) -> list[Waypoint]:
    """Above the red cap, straight down with closed fingers until the cap rests on its stop, hold, back up."""
    target = BUTTONS[0]
    cap_top = data.body(target.cap).xpos + np.array([0, 0, target.cap_height / 2 + FINGERTIP_BELOW_SITE])
    return [
        Waypoint(cap_top + np.array([0, 0, 0.1]), 0.0, CLOSED),
        Waypoint(cap_top + np.array([0, 0, 0.02]), 0.0, CLOSED),
        Waypoint(cap_top - np.array([0, 0, target.travel + 0.004]), 0.0, CLOSED, wait_steps=3),
        Waypoint(cap_top + np.array([0, 0, 0.08]), 0.0, CLOSED),
    ]


TASKS: dict[str, TaskDefinition] = {
    task.name: task
    for task in (
        TaskDefinition(
            name="close_box", language="close the lid of the box", objects=(), containers=(BOX,),
            placements={BOX.name: Placement(x=(-0.12, 0.0), y=(-0.15, 0.15), yaw=(-0.25, 0.25))},
            max_steps=60, success=_box_success, plan=_box_plan,
        ),
        TaskDefinition(
            name="stack_cube", language="stack the red cube on the green cube",
            objects=(SMALL_CUBE, LARGE_CUBE), containers=(),
            placements={
                SMALL_CUBE.name: Placement(x=(-0.2, 0.05), y=(-0.2, 0.2), yaw=(-0.7, 0.7)),
                LARGE_CUBE.name: Placement(x=(-0.2, 0.05), y=(-0.2, 0.2), yaw=(-0.7, 0.7), clearance=0.1),
            },
            max_steps=80, success=_stack_success, plan=_stack_plan,
        ),
        TaskDefinition(
            name="insert_peg", language="insert the peg into the hole", objects=(PEG,), containers=(PEG_HOLE,),
            placements={
                PEG.name: Placement(x=(-0.2, 0.0), y=(-0.2, 0.2)),
                PEG_HOLE.name: Placement(x=(-0.15, 0.05), y=(-0.2, 0.2), yaw=(-0.4, 0.4), clearance=0.14),
            },
            max_steps=100, success=_peg_success, plan=_peg_plan,
        ),
        *(_pick_place_task(target) for target in PICKABLE),
        TaskDefinition(
            name="press_red_button", language="press the red button", objects=(), containers=(), buttons=BUTTONS,
            placements={button.name: BUTTON_PLACEMENT for button in BUTTONS}, max_steps=50,
            success=lambda model, data: button_pressed(data, BUTTONS[0]),
            failure=lambda model, data: any(button_pressed(data, button) for button in BUTTONS[1:]),
            plan=_press_plan, fixed_hues={BUTTONS[0].name: TARGET_HUE}, hue_margin=0.15,
        ),
    )
}


if tuple(TASKS) != TASK_NAMES:  # the command-line tools check task names against the MuJoCo-free list
    raise RuntimeError(f"sim/tasks.py defines {tuple(TASKS)}, lerobot_vgdp.constants.TASK_NAMES lists {TASK_NAMES}.")


def get_task(name: str) -> TaskDefinition:
    check_choice("task", name, TASK_NAMES)
    return TASKS[name]
