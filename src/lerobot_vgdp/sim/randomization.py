"""Randomization levels of the paper's Table IV, each with disjoint in-distribution (IID) and
out-of-distribution (OOD) pools.

- Level 0: fixed scene (only the task's object start poses vary).
- Level 1: floor/wall/table textures and tints, object colours, lighting, table shift and rotation.
- Level 2: level 1 + the camera pose drawn from a pool (its field of view stays fixed, so the intrinsics do too).

IID draws come from the ``iid`` pools, OOD draws from the held-out ``ood`` pools: disjoint texture sets,
interleaved hues, an outer ring of camera poses and larger table displacements; at every level (so at level 0
too) the objects start in a ring around their IID ranges (``tasks.Placement.draw``). A variation is applied to the
compiled model's arrays (no recompiling: 1 ms instead of ~0.5 s per episode).
"""

import colorsys
import itertools
from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_vgdp.sim.scene import (
    CAMERA_NAME,
    LIGHT_NAME,
    NOMINAL_CAMERA,
    SURFACES,
    TABLE_BODY,
    TABLE_CENTER,
    CameraPose,
    TextureStyle,
    material_name,
)

# Level-0 texture of each surface (indices into TEXTURES, all in the IID half).
DEFAULT_TEXTURES = {"floor": 0, "wall": 1, "table": 2}


def _hue_rgb(hue: float, saturation: float, value: float) -> tuple[float, float, float]:
    return colorsys.hsv_to_rgb(hue % 1.0, saturation, value)


# 8 IID textures followed by 8 held-out OOD ones (different patterns and hues).
TEXTURES: tuple[TextureStyle, ...] = tuple(
    TextureStyle(builtin, _hue_rgb(hue, 0.35, 0.85), _hue_rgb(hue + 0.08, 0.5, 0.55))
    for builtin, hue in [
        *zip(["flat", "checker", "flat", "gradient", "checker", "flat", "gradient", "checker"], np.arange(8) / 8,
             strict=True),
        *zip(["gradient", "checker", "flat", "checker", "gradient", "flat", "checker", "gradient"],
             np.arange(8) / 8 + 1 / 16, strict=True),
    ]
)
TEXTURE_POOLS = {"iid": tuple(range(8)), "ood": tuple(range(8, 16))}
# 24 hues: even ones IID, odd ones OOD.
HUE_POOLS = {"iid": tuple(np.arange(0, 24, 2) / 24), "ood": tuple(np.arange(1, 24, 2) / 24)}
# Light azimuths (deg) around the table: alternating sectors.
LIGHT_AZIMUTH_POOLS = {"iid": tuple(range(0, 360, 60)), "ood": tuple(range(30, 360, 60))}
# Table displacement (dx m, dy m, yaw deg): IID near the nominal pose, OOD further out.
TABLE_POSE_POOLS = {
    "iid": tuple(itertools.product((-0.02, 0.0, 0.02), (-0.02, 0.0, 0.02), (-3.0, 0.0, 3.0))),
    "ood": tuple(itertools.product((-0.04, 0.04), (-0.04, 0.04), (-6.0, 6.0))),
}
# Camera offsets (azimuth deg, elevation deg, distance m) from the nominal pose: inner ring IID, outer ring OOD.
CAMERA_OFFSET_POOLS = {
    "iid": tuple(itertools.product((-10.0, -5.0, 0.0, 5.0, 10.0), (-5.0, 0.0, 5.0), (-0.05, 0.05))),
    "ood": tuple(itertools.product((-20.0, -15.0, 15.0, 20.0), (-10.0, 10.0), (-0.1, 0.0, 0.1))),
}


@dataclass(frozen=True)
class SceneVariation:
    """Everything drawn for one episode's scene.

    Args:
        textures: Texture index per surface (floor, wall, table).
        tints: RGBA multiplier per surface material.
        object_hues: Hue of every coloured object/fixture, by geom-name prefix (None = keep its default colour).
        light_azimuth_deg: Direction the light comes from, around the table.
        light_intensity: Diffuse intensity of the light.
        table_pose: (dx, dy, yaw_deg) of the table relative to its nominal pose.
        camera: Pose of the ``front`` camera.
    """

    textures: dict[str, int]
    tints: dict[str, tuple[float, float, float, float]]
    object_hues: dict[str, float] | None
    light_azimuth_deg: float
    light_intensity: float
    table_pose: tuple[float, float, float]
    camera: CameraPose


def _choice(rng: np.random.Generator, pool: tuple):
    return pool[rng.integers(len(pool))]


def hue_distance(a: float, b: float) -> float:
    """Distance of two hues on the colour circle (0..0.5)."""
    return abs((a - b + 0.5) % 1.0 - 0.5)


def _object_hues(split: str, colored: tuple[str, ...], fixed_hues: dict[str, float], margin: float,
                 rng: np.random.Generator) -> dict[str, float]:
    """A hue per item: its fixed one, or one of the split's pool at least ``margin`` from every fixed hue (items
    kept apart from a fixed hue also differ from one another). Without fixed hues, one independent draw per item
    (the draws every task's scenes were made with)."""
    if not fixed_hues:
        return {name: float(_choice(rng, HUE_POOLS[split])) for name in colored}
    allowed = [h for h in HUE_POOLS[split] if all(hue_distance(h, f) >= margin for f in fixed_hues.values())]
    free = [name for name in colored if name not in fixed_hues]
    if len(allowed) < len(free):
        raise ValueError(f"Only {len(allowed)} {split} hues lie {margin} from {fixed_hues}; {len(free)} needed.")
    drawn = rng.choice(allowed, size=len(free), replace=False)
    return {**{name: fixed_hues[name] for name in colored if name in fixed_hues},
            **dict(zip(free, (float(h) for h in drawn), strict=True))}


def sample_variation(level: int, split: str, colored: tuple[str, ...], rng: np.random.Generator,
                     fixed_hues: dict[str, float] | None = None, hue_margin: float = 0.0) -> SceneVariation:
    """Draw one episode's scene; ``colored`` are the object/fixture names whose colour is randomized, except those
    of ``fixed_hues``, which keep that hue (others keep ``hue_margin`` away from it)."""
    if level == 0:
        return SceneVariation(
            textures=dict(DEFAULT_TEXTURES), tints=dict.fromkeys(SURFACES, (1.0, 1.0, 1.0, 1.0)),
            object_hues=None, light_azimuth_deg=30.0, light_intensity=0.6, table_pose=(0.0, 0.0, 0.0),
            camera=NOMINAL_CAMERA,
        )
    textures = rng.choice(TEXTURE_POOLS[split], size=len(SURFACES), replace=False)
    camera = NOMINAL_CAMERA
    if level == 2:
        d_azimuth, d_elevation, d_distance = _choice(rng, CAMERA_OFFSET_POOLS[split])
        camera = CameraPose(
            NOMINAL_CAMERA.target, NOMINAL_CAMERA.distance + d_distance,
            NOMINAL_CAMERA.azimuth_deg + d_azimuth, NOMINAL_CAMERA.elevation_deg + d_elevation,
        )
    return SceneVariation(
        textures=dict(zip(SURFACES, (int(t) for t in textures), strict=True)),
        tints={surface: (*rng.uniform(0.7, 1.0, size=3), 1.0) for surface in SURFACES},
        object_hues=_object_hues(split, colored, fixed_hues or {}, hue_margin, rng),
        light_azimuth_deg=float(_choice(rng, LIGHT_AZIMUTH_POOLS[split])),
        light_intensity=float(rng.uniform(0.4, 0.8)),
        table_pose=tuple(float(v) for v in _choice(rng, TABLE_POSE_POOLS[split])),
        camera=camera,
    )


def _geoms_of(model: mujoco.MjModel, name: str) -> list[int]:
    """Geoms of body ``name`` and of all bodies below it (a box's hinged lid, a button's cap)."""
    bodies = {model.body(name).id}
    for body in range(model.nbody):  # parents come before their children
        if model.body_parentid[body] in bodies:
            bodies.add(body)
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies]


def apply_variation(model: mujoco.MjModel, data: mujoco.MjData, variation: SceneVariation) -> None:
    """Write a variation into the compiled model and recompute the kinematics (camera and table poses)."""
    for surface in SURFACES:
        material = model.material(material_name(surface, variation.textures[surface])).id
        model.geom_matid[model.geom(surface).id] = material
        model.mat_rgba[material] = variation.tints[surface]
    if variation.object_hues is not None:
        for name, hue in variation.object_hues.items():
            model.geom_rgba[_geoms_of(model, name), :3] = _hue_rgb(hue, 0.7, 0.8)
    light = model.light(LIGHT_NAME).id
    azimuth = np.deg2rad(variation.light_azimuth_deg)
    model.light_pos[light] = [TABLE_CENTER[0] + 1.2 * np.cos(azimuth), 1.2 * np.sin(azimuth), 1.6]
    direction = np.array([TABLE_CENTER[0], 0.0, 0.0]) - model.light_pos[light]
    model.light_dir[light] = direction / np.linalg.norm(direction)
    model.light_diffuse[light] = variation.light_intensity
    dx, dy, yaw_deg = variation.table_pose
    table = model.body(TABLE_BODY).id
    model.body_pos[table] = [TABLE_CENTER[0] + dx, TABLE_CENTER[1] + dy, 0.0]
    mujoco.mju_axisAngle2Quat(model.body_quat[table], np.array([0.0, 0.0, 1.0]), np.deg2rad(yaw_deg))
    camera = model.camera(CAMERA_NAME).id
    model.cam_pos[camera], model.cam_quat[camera] = variation.camera.position_and_quaternion()
    mujoco.mj_forward(model, data)
