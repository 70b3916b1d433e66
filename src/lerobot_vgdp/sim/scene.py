"""Scene composition with ``mujoco.MjSpec``: the arena (floor, wall, table, light, front camera) around the
Franka, the texture/material pools the randomization swaps between, and the object builders tasks are made of.

Every rendered geom lives in :data:`RENDER_GEOM_GROUP`. The Franka's collision meshes are in that group and its
fine visual meshes are not: on a CPU rasteriser the visual meshes (136 k triangles) cost 26 RGB-D frames/s at
128², the collision meshes 71 frames/s.
"""

from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_vgdp.sim.camera_pose import camera_quaternion_looking_at
from lerobot_vgdp.sim.franka_model import ROBOT_BODY_PREFIX, franka_spec

RENDER_GEOM_GROUP = 3
TABLE_BODY = "table"
TABLE_TOP_HALF_SIZE = (0.40, 0.55)
TABLE_THICKNESS = 0.75
# The table top is at z=0 (the robot base height); its centre sits in front of the base.
TABLE_CENTER = (0.55, 0.0)
WALL_X = -0.6
FLOOR_Z = -TABLE_THICKNESS
# Point-cloud crop box [[xmin, ymin, zmin], [xmax, ymax, zmax]] (m, robot base frame), written into the depth
# feature's info of generated datasets. As in DP3, which crops the table and ground away, zmin sits 1 cm above the
# table top (z = 0): kept, the table plane took ~90 % of the farthest-point samples (FPS spreads points evenly over
# space) and left the box a few dozen of 512. Every object and fixture stands higher than that (the lowest, the
# peg hole, is 4 cm tall) and stays inside also at the largest OOD table displacement (objects span x 0.25..0.71,
# |y| < 0.43, z < 0.2), as does the hand while it manipulates; the floor, the wall, the robot base (x < 0.11) and
# most of the upper arm are cut.
WORKSPACE_BOUNDS = ((0.15, -0.5, 0.01), (0.85, 0.5, 0.45))
CAMERA_NAME = "front"
LIGHT_NAME = "key_light"
SURFACES = ("floor", "wall", "table")


@dataclass(frozen=True)
class TextureStyle:
    """A MuJoCo builtin texture (checker, gradient or noise) in two colours.

    Args:
        builtin: ``"checker"``, ``"gradient"`` or ``"flat"`` (flat + random dots).
        rgb1: First colour (0..1).
        rgb2: Second colour (0..1).
    """

    builtin: str
    rgb1: tuple[float, float, float]
    rgb2: tuple[float, float, float]


@dataclass(frozen=True)
class CameraPose:
    """A camera looking at ``target`` from a point on a sphere around it (world = robot base frame).

    Args:
        target: Point the optical axis passes through (m).
        distance: Distance from the target (m).
        azimuth_deg: Angle about the world z axis, 0 = camera on the +x side of the target.
        elevation_deg: Angle above the horizontal plane through the target.
    """

    target: tuple[float, float, float]
    distance: float
    azimuth_deg: float
    elevation_deg: float

    def position_and_quaternion(self) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo camera position and orientation (the camera looks along its -z axis, y up)."""
        azimuth, elevation = np.deg2rad(self.azimuth_deg), np.deg2rad(self.elevation_deg)
        offset = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
        position = np.asarray(self.target) + self.distance * offset
        return position, camera_quaternion_looking_at(position, self.target)


# The front camera at level 0 and 1 (level 2 moves it around this pose); its field of view never changes.
NOMINAL_CAMERA = CameraPose(target=(0.4, 0.0, 0.12), distance=1.4, azimuth_deg=25.0, elevation_deg=35.0)
FOVY_DEG = 45.0


def build_arena(textures: tuple[TextureStyle, ...], camera: CameraPose | None = NOMINAL_CAMERA,
                fovy_deg: float = FOVY_DEG) -> mujoco.MjSpec:
    """The Franka on a table in front of a wall, lit by one light, seen by the ``front`` camera (None: no camera;
    the robot's MuJoCo backend adds its own).

    One material per (surface, texture) pair exists so that randomization can retexture a surface by switching
    ``model.geom_matid`` alone (the renderer's GL context already holds every material and texture).
    """
    spec = franka_spec()
    spec.visual.quality.offsamples = 0
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.3, 0.3, 0.3]
    for texture_index, style in enumerate(textures):
        spec.add_texture(
            name=f"texture_{texture_index}",
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            builtin=getattr(mujoco.mjtBuiltin, f"mjBUILTIN_{style.builtin.upper()}"),
            rgb1=style.rgb1,
            rgb2=style.rgb2,
            mark=mujoco.mjtMark.mjMARK_RANDOM if style.builtin == "flat" else mujoco.mjtMark.mjMARK_NONE,
            random=0.15,
            width=64,
            height=64,
        )
        for surface in SURFACES:
            material = spec.add_material(name=material_name(surface, texture_index), texrepeat=[4, 4])
            material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"texture_{texture_index}"
    world = spec.worldbody
    world.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.1], pos=[0, 0, FLOOR_Z],
        material=material_name("floor", 0), group=RENDER_GEOM_GROUP,
    )
    world.add_geom(
        name="wall", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 3, 1.5], pos=[WALL_X, 0, FLOOR_Z + 1.5],
        material=material_name("wall", 0), group=RENDER_GEOM_GROUP,
    )
    table = world.add_body(name=TABLE_BODY, pos=[*TABLE_CENTER, 0.0])
    table.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=[*TABLE_TOP_HALF_SIZE, TABLE_THICKNESS / 2],
        pos=[0, 0, -TABLE_THICKNESS / 2], material=material_name("table", 0), group=RENDER_GEOM_GROUP,
    )
    world.add_light(name=LIGHT_NAME, pos=[0.5, 0.3, 2.0], dir=[0, 0, -1], diffuse=[0.6, 0.6, 0.6], castshadow=False)
    if camera is not None:
        position, quaternion = camera.position_and_quaternion()
        world.add_camera(name=CAMERA_NAME, pos=position, quat=quaternion, fovy=fovy_deg)
    return spec


def material_name(surface: str, texture_index: int) -> str:
    return f"{surface}_material_{texture_index}"


def show_robot_collision_meshes(model: mujoco.MjModel) -> None:
    """Make the Franka's rendered collision geoms opaque (the finger pads ship with alpha 0.4)."""
    for geom_id in range(model.ngeom):
        body_name = model.body(model.geom_bodyid[geom_id]).name
        if body_name.startswith(ROBOT_BODY_PREFIX) and model.geom_group[geom_id] == RENDER_GEOM_GROUP:
            model.geom_rgba[geom_id, 3] = 1.0


_SHAPES = {"box": mujoco.mjtGeom.mjGEOM_BOX, "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
           "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER}


@dataclass(frozen=True)
class ObjectSpec:
    """A rigid object that starts free on the table.

    Args:
        name: Body name (the geom is ``<name>_geom``).
        shape: ``"box"``, ``"sphere"`` or ``"cylinder"``.
        size: MuJoCo geom size (box: half extents; sphere: radius; cylinder: radius, half height).
        rgba: Default colour (level 0).
        mass: Mass in kg (explicit, the model derives inertia only from the robot's collision group).
    """

    name: str
    shape: str
    size: tuple[float, ...]
    rgba: tuple[float, float, float, float]
    mass: float = 0.1

    @property
    def half_height(self) -> float:
        return self.size[0] if self.shape == "sphere" else self.size[-1]


def add_free_object(spec: mujoco.MjSpec, obj: ObjectSpec) -> None:
    body = spec.worldbody.add_body(name=obj.name, pos=[0, 0, obj.half_height])
    body.add_freejoint(name=f"{obj.name}_joint")
    body.add_geom(
        name=f"{obj.name}_geom", type=_SHAPES[obj.shape], size=list(obj.size) + [0] * (3 - len(obj.size)),
        rgba=obj.rgba, group=RENDER_GEOM_GROUP, friction=[2.0, 0.05, 0.01],
        condim=6,  # with rolling friction, so the round objects do not roll away
    )
    full = np.array(obj.size if obj.shape == "box" else (obj.size[0], obj.size[0], obj.half_height))
    body.mass = obj.mass
    body.inertia = obj.mass * (np.roll(full, 1) ** 2 + np.roll(full, 2) ** 2) / 3
    body.explicitinertial = True


@dataclass(frozen=True)
class ContainerSpec:
    """A static open-top box (floor + 4 walls) attached to the table, optionally with a hinged lid.

    Args:
        name: Body name; walls are ``<name>_wall_*``, the lid body ``<name>_lid`` with hinge ``<name>_hinge``.
        inner_half_size: Inner half extents (x, y) of the opening.
        height: Wall height above the table (m).
        wall: Wall thickness (m).
        rgba: Default colour (level 0).
        floor: Whether the container has a floor (a peg hole has none, the peg rests on the table).
        lid_open_angle: Start angle of a hinged lid (rad, hinge along y at the far +x edge); None = no lid.
    """

    name: str
    inner_half_size: tuple[float, float]
    height: float
    wall: float
    rgba: tuple[float, float, float, float]
    floor: bool = True
    lid_open_angle: float | None = None

    @property
    def outer_half_size(self) -> tuple[float, float]:
        return self.inner_half_size[0] + self.wall, self.inner_half_size[1] + self.wall


def add_container(spec: mujoco.MjSpec, container: ContainerSpec) -> None:
    body = spec.body(TABLE_BODY).add_body(name=container.name)
    (ix, iy), (ox, oy), h, t = container.inner_half_size, container.outer_half_size, container.height, container.wall
    slabs = {
        "wall_px": ([t / 2, oy, h / 2], [ix + t / 2, 0, h / 2]),
        "wall_nx": ([t / 2, oy, h / 2], [-ix - t / 2, 0, h / 2]),
        "wall_py": ([ix, t / 2, h / 2], [0, iy + t / 2, h / 2]),
        "wall_ny": ([ix, t / 2, h / 2], [0, -iy - t / 2, h / 2]),
    }
    if container.floor:
        slabs["floor"] = ([ix, iy, t / 4], [0, 0, t / 4])
    for part, (half_size, pos) in slabs.items():
        body.add_geom(name=f"{container.name}_{part}", type=mujoco.mjtGeom.mjGEOM_BOX, size=half_size, pos=pos,
                      rgba=container.rgba, group=RENDER_GEOM_GROUP)
    if container.lid_open_angle is None:
        return
    lid = body.add_body(name=f"{container.name}_lid", pos=[ox, 0, h])
    lid.add_joint(name=f"{container.name}_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0],
                  range=[0, 2.0], damping=0.02,
                  # friction holds the open lid against gravity; a push from the hand overcomes it easily
                  frictionloss=0.05)
    lid.add_geom(name=f"{container.name}_lid_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=[ox, oy, t / 2],
                 pos=[-ox, 0, t / 2], rgba=container.rgba, group=RENDER_GEOM_GROUP)
    lid.mass = 0.05
    lid.inertia = [0.05 * oy**2 / 3, 0.05 * (2 * ox) ** 2 / 3, 0.05 * (2 * ox) ** 2 / 3]
    lid.ipos = [-ox, 0, t / 2]
    lid.explicitinertial = True


@dataclass(frozen=True)
class ButtonSpec:
    """A push button fixed to the table: a round housing and a cap on a sprung vertical slide.

    Every part has the button's colour, so buttons of one spec differ in nothing but colour.

    Args:
        name: Body name of the housing; the cap is ``<name>_cap`` on the slide joint ``<name>_press``.
        radius: Radius of the housing (the cap is 5 mm narrower).
        housing_height: Height of the housing above the table (m).
        cap_height: Height of the cap above the housing at rest (m).
        travel: How far the cap can be pushed down (m).
        stiffness: Spring stiffness of the slide (N/m): the force to hold it pressed by ``travel``.
        rgba: Default colour (level 0).
    """

    name: str
    radius: float
    housing_height: float
    cap_height: float
    travel: float
    stiffness: float
    rgba: tuple[float, float, float, float]

    @property
    def press_joint(self) -> str:
        return f"{self.name}_press"

    @property
    def cap(self) -> str:
        return f"{self.name}_cap"

    @property
    def top_height(self) -> float:
        """Height of the cap's top above the table at rest."""
        return self.housing_height + self.cap_height


def add_button(spec: mujoco.MjSpec, button: ButtonSpec) -> None:
    body = spec.body(TABLE_BODY).add_body(name=button.name)
    body.add_geom(name=f"{button.name}_housing", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[button.radius, button.housing_height / 2, 0], pos=[0, 0, button.housing_height / 2],
                  rgba=button.rgba, group=RENDER_GEOM_GROUP)
    cap = body.add_body(name=button.cap, pos=[0, 0, button.housing_height + button.cap_height / 2])
    cap.add_joint(name=button.press_joint, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1],
                  range=[-button.travel, 0.0], stiffness=button.stiffness, damping=2.0)
    cap.add_geom(name=f"{button.cap}_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                 size=[button.radius - 0.005, button.cap_height / 2, 0], rgba=button.rgba, group=RENDER_GEOM_GROUP)
    cap.mass = 0.01
    cap.inertia = [1e-6, 1e-6, 1e-6]
    cap.explicitinertial = True
    spec.add_exclude(bodyname1=button.name, bodyname2=button.cap)  # the cap slides into its housing
