"""A depth-sensor error model that makes the simulator's perfect metric depth look like an RGB-D camera's.

An active-stereo camera's error model (e.g. an Intel RealSense D4xx), per frame on a depth map in metres: missing
pixels (0) with no return, at depth discontinuities, on dark surfaces and as speckle; noise and quantization
growing with the square of the distance. Each episode scales the noise and the dropouts by a strength drawn from
its split's pool. The model, its physics and its parameters: docs/simulation.md, section "The depth error model".
"""

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from lerobot_vgdp.constants import check_env_arguments

# Rec. 601 luma weights: the RGB intensity the dark-surface rule thresholds.
LUMA_WEIGHTS = np.array([0.299, 0.587, 0.114], dtype=np.float32) / 255.0
# Per-episode noise strength factors: IID around the preset, OOD (weaker and stronger) disjoint from them.
DEPTH_NOISE_STRENGTH_POOLS = {"iid": (0.75, 1.0, 1.25), "ood": (0.5, 1.5, 2.0)}


@dataclass(frozen=True)
class DepthNoise:
    """Parameters of the depth-sensor error model (see the module docstring for what each step does).

    Args:
        sigma_at_1m_m: Std (m) of the depth noise at 1 m; it grows with the squared distance.
        disparity_step_at_1m_m: Depth quantization step (m) at 1 m, from the disparity's sub-pixel resolution;
            it grows with the squared distance. 0 = off.
        depth_unit_m: Output depths are rounded to multiples of this (m). 0 = off.
        max_range_m: Farther pixels (and the far plane) are missing.
        edge_threshold_m: Departure (m) from the plane through a pixel's neighbours that marks a discontinuity.
        edge_width_px: Discontinuity pixels are grown by this many pixels.
        edge_dropout: Probability that a pixel of the grown discontinuity band is missing.
        dark_threshold: RGB luma in [0, 1] below which a surface is dark.
        dark_dropout: Probability that a dark pixel is missing.
        random_dropout: Probability that any pixel is missing.
    """

    sigma_at_1m_m: float = 0.004
    disparity_step_at_1m_m: float = 0.0015
    depth_unit_m: float = 0.001
    max_range_m: float = 4.0
    edge_threshold_m: float = 0.02
    edge_width_px: int = 0
    edge_dropout: float = 0.5
    dark_threshold: float = 0.15
    dark_dropout: float = 0.5
    random_dropout: float = 0.01

    def __post_init__(self):
        for spec in fields(self):
            value = getattr(self, spec.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value) or value < 0:
                raise ValueError(f"DepthNoise {spec.name!r} must be a finite number >= 0, got {value!r}.")
        for name in ("edge_dropout", "dark_dropout", "random_dropout", "dark_threshold"):
            if getattr(self, name) > 1:
                raise ValueError(f"DepthNoise {name!r} must be in [0, 1], got {getattr(self, name)!r}.")
        if not isinstance(self.edge_width_px, int):
            raise ValueError(f"DepthNoise 'edge_width_px' must be an integer, got {self.edge_width_px!r}.")
        if self.max_range_m == 0:
            raise ValueError("DepthNoise 'max_range_m' must be > 0, got 0.")

    def scaled(self, strength: float) -> "DepthNoise":
        """The same sensor with ``strength`` times the noise and the dropout probabilities (capped at 1)."""
        return replace(
            self, sigma_at_1m_m=self.sigma_at_1m_m * strength,
            edge_dropout=min(1.0, self.edge_dropout * strength), dark_dropout=min(1.0, self.dark_dropout * strength),
            random_dropout=min(1.0, self.random_dropout * strength),
        )


# Named sensors of ``--env.depth_noise`` (besides "none"). "realsense": a D435 at 848x480 (f ≈ 430 px, b = 50 mm,
# 0.08 px matching error → 3.7 mm at 1 m; 1/32 px disparity steps → 1.5 mm at 1 m; its occlusion band behind a 4 cm
# step at 1.3 m is f·b·(1/z_near - 1/z_far) ≈ 0.5 px, so only the two pixels of a discontinuity are at risk).
# "heavy": a worse sensor or a harder scene (2.5x the noise, coarser disparity, edges lost over 4 px, more speckle).
DEPTH_NOISE_PRESETS: dict[str, DepthNoise] = {
    "realsense": DepthNoise(),
    "heavy": DepthNoise(sigma_at_1m_m=0.01, disparity_step_at_1m_m=0.004, edge_width_px=1, edge_dropout=0.8,
                        dark_threshold=0.2, dark_dropout=0.8, random_dropout=0.03),
}


def sample_depth_noise(name: str, split: str, rng: np.random.Generator) -> tuple[DepthNoise | None, float]:
    """One episode's sensor: preset ``name`` scaled by a strength drawn from ``split``'s pool; (None, 0) = none."""
    check_env_arguments(depth_noise=name, split=split)
    if name == "none":
        return None, 0.0
    pool = DEPTH_NOISE_STRENGTH_POOLS[split]
    strength = float(pool[rng.integers(len(pool))])
    return DEPTH_NOISE_PRESETS[name].scaled(strength), strength


def depth_noise_info(name: str, split: str) -> dict[str, Any]:
    """What a dataset records of the depth noise it was generated with (its depth feature's ``info``)."""
    check_env_arguments(depth_noise=name, split=split)
    if name == "none":
        return {"name": "none"}
    return {"name": name, "split": split, "strength_pool": list(DEPTH_NOISE_STRENGTH_POOLS[split]),
            "parameters": asdict(DEPTH_NOISE_PRESETS[name])}


def discontinuities(depth_m: np.ndarray, valid: np.ndarray, threshold_m: float) -> np.ndarray:
    """Pixels whose depth departs from the plane through their row or column neighbours by > ``threshold_m``.

    An invalid neighbour counts as infinitely far (inverse depth 0), so holes grow as they do on a real sensor.
    """
    inverse = np.zeros(depth_m.shape, dtype=np.float64)
    np.divide(1.0, depth_m, out=inverse, where=valid)
    depth_sq = np.where(valid, np.square(depth_m, dtype=np.float64), 0.0)
    edges = np.zeros(depth_m.shape, dtype=bool)
    # |u_p - (u_a + u_b) / 2| · z² is the depth departure from the neighbours' plane (first order).
    rows = np.abs(inverse[:, 1:-1] - 0.5 * (inverse[:, :-2] + inverse[:, 2:])) * depth_sq[:, 1:-1]
    cols = np.abs(inverse[1:-1, :] - 0.5 * (inverse[:-2, :] + inverse[2:, :])) * depth_sq[1:-1, :]
    edges[:, 1:-1] |= rows > threshold_m
    edges[1:-1, :] |= cols > threshold_m
    return edges & valid


def grow(mask: np.ndarray, width: int) -> np.ndarray:
    """``mask`` dilated by ``width`` pixels (4-neighbourhood steps)."""
    grown = mask.copy()
    for _ in range(width):
        step = grown.copy()
        step[1:, :] |= grown[:-1, :]
        step[:-1, :] |= grown[1:, :]
        step[:, 1:] |= grown[:, :-1]
        step[:, :-1] |= grown[:, 1:]
        grown = step
    return grown


def missing_probability(depth_m: np.ndarray, valid: np.ndarray, noise: DepthNoise,
                        rgb: np.ndarray | None) -> np.ndarray:
    """Per-pixel probability that the sensor returns no depth (independent causes combined)."""
    keep = np.full(depth_m.shape, 1.0 - noise.random_dropout, dtype=np.float32)
    if noise.edge_dropout > 0:
        band = grow(discontinuities(depth_m, valid, noise.edge_threshold_m), noise.edge_width_px)
        keep[band] *= 1.0 - noise.edge_dropout
    if rgb is not None and noise.dark_dropout > 0:
        keep[rgb @ LUMA_WEIGHTS < noise.dark_threshold] *= 1.0 - noise.dark_dropout
    return 1.0 - keep


def apply_depth_noise(depth_m: np.ndarray, noise: DepthNoise, rng: np.random.Generator,
                      rgb: np.ndarray | None = None) -> np.ndarray:
    """A noisy copy of one (H, W) depth map in metres; missing pixels are 0 (see the module docstring).

    Args:
        depth_m: (H, W) z-depth in metres; 0, non-finite or beyond ``noise.max_range_m`` is no return.
        noise: The sensor.
        rng: Source of every random draw (the env's, so an episode is reproducible by its seed).
        rgb: Optional (H, W, 3) uint8 image aligned with the depth, for the dark-surface dropout.
    """
    if depth_m.ndim != 2:
        raise ValueError(f"Depth noise needs an (H, W) depth map, got shape {depth_m.shape}.")
    if rgb is not None and rgb.shape != (*depth_m.shape, 3):
        raise ValueError(f"Depth noise needs an RGB image of shape {(*depth_m.shape, 3)}, got {rgb.shape}.")
    with np.errstate(invalid="ignore"):  # NaN compares False: it is invalid like 0
        valid = np.isfinite(depth_m) & (depth_m > 0) & (depth_m <= noise.max_range_m)
    missing = rng.random(depth_m.shape, dtype=np.float32) < missing_probability(depth_m, valid, noise, rgb)
    clean = np.where(valid, depth_m, 0.0).astype(np.float64)
    noisy = clean + noise.sigma_at_1m_m * np.square(clean) * rng.standard_normal(depth_m.shape)
    valid &= ~missing & (noisy > 0)
    if noise.disparity_step_at_1m_m > 0:
        steps = np.rint(np.divide(1.0, noisy, out=np.zeros_like(noisy), where=valid) / noise.disparity_step_at_1m_m)
        valid &= steps >= 1
        noisy = np.divide(1.0, steps * noise.disparity_step_at_1m_m, out=np.zeros_like(noisy), where=valid)
    if noise.depth_unit_m > 0:
        noisy = np.rint(noisy / noise.depth_unit_m) * noise.depth_unit_m
    return np.where(valid, noisy, 0.0).astype(np.float32)
