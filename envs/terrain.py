"""Height maps for the Husky navigation task: flat ground and seeded procedural uneven terrain.

A :class:`HeightMap` is a square grid of heights over a 100 m x 100 m region centred on the
origin. :func:`uneven_height_map` builds one from a seed: smooth rolling hills (2 m of
relief) plus 400 scattered steep-sided rocks, 1.5-2 m tall with flanks of up to 60 degrees
and round to elongated footprints 1.2-7 m long (plus the flanks); the total relief is at
most 4 m, and about a third of the ground is steeper than 30 degrees. The hills alone never
flip the robot - it slides before it tips - the rocks are what careless paths must avoid: a
robot that drives onto one with one side rolls over.

Train and test terrains come from disjoint seed sets, :data:`TRAIN_TERRAIN_SEEDS` and
:data:`TEST_TERRAIN_SEEDS`, so that evaluation runs on terrain no policy was trained on.

Example:
    >>> from cce_envs.terrain import uneven_height_map, is_test_terrain_seed
    >>> height_map = uneven_height_map(3)
    >>> height_map.heights.shape
    (201, 201)
    >>> height_map.extent
    (-50.0, 50.0, -50.0, 50.0)
    >>> 0.0 <= float(height_map.height_at(0.0, 0.0)) <= 4.0
    True
    >>> is_test_terrain_seed(3), is_test_terrain_seed(10_000)
    (False, True)
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

__all__ = [
    "TERRAIN_SAMPLES",
    "TERRAIN_SIZE",
    "TEST_TERRAIN_SEEDS",
    "TRAIN_TERRAIN_SEEDS",
    "HeightMap",
    "flat_height_map",
    "is_test_terrain_seed",
    "uneven_height_map",
]

TERRAIN_SIZE = 100.0
"""Side of the square region, in metres (the paper's 100 m x 100 m)."""

TERRAIN_SAMPLES = 201
"""Height samples per side: 0.5 m spacing, fine enough for rocks of 1.6 m diameter."""

TRAIN_TERRAIN_SEEDS = range(0, 10_000)
"""Seeds of the terrains used for training (``terrain_seed=None`` draws from these)."""

TEST_TERRAIN_SEEDS = range(10_000, 11_000)
"""Seeds of the held-out terrains used for evaluation; disjoint from the training seeds."""

MAX_RELIEF = 4.0
"""Highest minus lowest point of every uneven map, in metres (the paper's "up to ~4 m")."""

_HILL_RELIEF = 2.0  # metres of smooth relief before the rocks are added
_HILL_LENGTH_SCALES = ((10.0, 1.0), (3.5, 0.35))  # (correlation length m, weight) per octave
# Rocks, tuned with benchmarks/flip_rates.py: lower or gentler rocks are climbed or pushed
# aside; these flip a robot that drives onto them with one side.
_ROCK_DENSITY = 0.04  # rocks per square metre: 400 on the map
_ROCK_HEIGHT = (1.5, 2.0)  # metres
_ROCK_WIDTH = (0.6, 1.2)  # metres, half-width of the footprint to the middle of the flank
_ROCK_ELONGATION = (1.0, 3.0)  # length / width of the (elliptic) footprint
_ROCK_FLANK = 0.6  # half-width of the flank, in metres: 1.2 m to rise the full height


def is_test_terrain_seed(seed: int) -> bool:
    """Whether ``seed`` belongs to the held-out evaluation terrains."""
    return seed in TEST_TERRAIN_SEEDS


@dataclass(frozen=True, eq=False)
class HeightMap:
    """Heights on a regular grid; the surface between samples is Bullet's triangulation.

    Attributes:
        heights: float32 array of shape ``(n_y, n_x)``, read-only; ``heights[j, i]`` is the
            height in metres at ``x = x_min + i * spacing``, ``y = y_min + j * spacing``.
        extent: ``(x_min, x_max, y_min, y_max)`` in metres (matplotlib's ``imshow`` order).
        seed: the terrain seed, or ``None`` for flat ground.
    """

    heights: np.ndarray
    extent: tuple[float, float, float, float]
    seed: int | None = None
    _steepest: dict[int, np.ndarray] = field(default_factory=dict, init=False, repr=False)

    @property
    def spacing(self) -> float:
        """Distance between neighbouring samples, in metres."""
        return (self.extent[1] - self.extent[0]) / (self.heights.shape[1] - 1)

    @property
    def is_flat(self) -> bool:
        """True for even terrain (all heights zero)."""
        return self.seed is None

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        """Whether ``(x, y)`` lies inside the region, at least ``margin`` metres from its edge."""
        x_min, x_max, y_min, y_max = self.extent
        return x_min + margin <= x <= x_max - margin and y_min + margin <= y <= y_max - margin

    def height_at(self, x: float | np.ndarray, y: float | np.ndarray) -> np.ndarray:
        """Terrain height at ``(x, y)`` (scalars or arrays; points outside are clamped).

        Matches the physics surface exactly: Bullet splits each grid cell along the diagonal
        from ``(i + 1, j)`` to ``(i, j + 1)`` and interpolates linearly on each triangle.
        """
        u, v, i, j = self._cell(x, y)
        h = self.heights
        h00, h10, h01, h11 = h[j, i], h[j, i + 1], h[j + 1, i], h[j + 1, i + 1]
        lower = u + v <= 1.0
        return np.where(
            lower,
            h00 + (h10 - h00) * u + (h01 - h00) * v,
            h11 + (h01 - h11) * (1.0 - u) + (h10 - h11) * (1.0 - v),
        ).astype(np.float64)

    def normal_at(self, x: float, y: float) -> np.ndarray:
        """Upward unit normal of the surface at ``(x, y)`` (of the triangle under the point)."""
        u, v, i, j = self._cell(x, y)
        h = self.heights
        if u + v <= 1.0:
            dzdx, dzdy = h[j, i + 1] - h[j, i], h[j + 1, i] - h[j, i]
        else:
            dzdx, dzdy = h[j + 1, i + 1] - h[j + 1, i], h[j + 1, i + 1] - h[j, i + 1]
        normal = np.array([-dzdx / self.spacing, -dzdy / self.spacing, 1.0])
        return normal / np.linalg.norm(normal)

    @functools.cached_property
    def slope(self) -> np.ndarray:
        """Steepness of the terrain at each sample, in radians (central differences)."""
        dzdy, dzdx = np.gradient(self.heights.astype(np.float64), self.spacing)
        slope = np.arctan(np.hypot(dzdx, dzdy))
        slope.flags.writeable = False
        return slope

    def steepest_slope_within(self, radius: float) -> np.ndarray:
        """For each sample, the steepest :attr:`slope` within a square of half-side ``radius``.

        Cached per radius: a few ms to compute, then a start or goal is checked in O(1).
        """
        half = max(math.ceil(radius / self.spacing), 0)
        if half not in self._steepest:
            # Separable max filter; padding with 0 is neutral because slopes are >= 0.
            window = 2 * half + 1
            padded = np.pad(self.slope, half, mode="constant", constant_values=0.0)
            rows = sliding_window_view(padded, window, axis=1).max(axis=-1)
            steepest = sliding_window_view(rows, window, axis=0).max(axis=-1)
            steepest.flags.writeable = False
            self._steepest[half] = steepest
        return self._steepest[half]

    def max_slope_near(self, x: float, y: float, radius: float) -> float:
        """Steepest :attr:`slope` within a square of half-side ``radius`` around ``(x, y)``."""
        x_min, _, y_min, _ = self.extent
        n_y, n_x = self.heights.shape
        i = min(max(round((x - x_min) / self.spacing), 0), n_x - 1)
        j = min(max(round((y - y_min) / self.spacing), 0), n_y - 1)
        return float(self.steepest_slope_within(radius)[j, i])

    def _cell(self, x, y):
        x_min, _, y_min, _ = self.extent
        n_y, n_x = self.heights.shape
        gx = np.clip((np.asarray(x, dtype=np.float64) - x_min) / self.spacing, 0.0, n_x - 1.0)
        gy = np.clip((np.asarray(y, dtype=np.float64) - y_min) / self.spacing, 0.0, n_y - 1.0)
        i = np.minimum(gx.astype(np.intp), n_x - 2)
        j = np.minimum(gy.astype(np.intp), n_y - 2)
        return gx - i, gy - j, i, j


def _grid() -> tuple[np.ndarray, tuple[float, float, float, float]]:
    half = TERRAIN_SIZE / 2
    return np.linspace(-half, half, TERRAIN_SAMPLES), (-half, half, -half, half)


@functools.cache
def flat_height_map() -> HeightMap:
    """Even terrain: zero height everywhere."""
    _, extent = _grid()
    heights = np.zeros((TERRAIN_SAMPLES, TERRAIN_SAMPLES), dtype=np.float32)
    heights.flags.writeable = False
    return HeightMap(heights, extent, seed=None)


def _smooth_noise(rng: np.random.Generator, length_scale: float) -> np.ndarray:
    """Zero-mean, unit-std Gaussian random field with correlation length ``length_scale`` m."""
    n = TERRAIN_SAMPLES
    spacing = TERRAIN_SIZE / (n - 1)
    freq = np.fft.fftfreq(n, d=spacing)
    f2 = freq[:, None] ** 2 + freq[None, :] ** 2
    spectrum = np.fft.fft2(rng.standard_normal((n, n))) * np.exp(
        -2.0 * (math.pi * length_scale) ** 2 * f2
    )
    field = np.fft.ifft2(spectrum).real
    return (field - field.mean()) / field.std()


@functools.lru_cache(maxsize=32)
def uneven_height_map(seed: int) -> HeightMap:
    """The uneven terrain of ``seed`` (cached: ~15 ms to build, 160 kB each).

    Raises:
        ValueError: if ``seed`` is not a non-negative integer.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"terrain_seed must be a non-negative int, got {seed!r}")
    rng = np.random.default_rng(int(seed))
    coords, extent = _grid()

    hills = sum(weight * _smooth_noise(rng, length) for length, weight in _HILL_LENGTH_SCALES)
    hills = (hills - hills.min()) * (_HILL_RELIEF / np.ptp(hills))

    n_rocks = round(_ROCK_DENSITY * TERRAIN_SIZE**2)
    centres = rng.uniform(extent[0], extent[1], size=(n_rocks, 2))
    heights = rng.uniform(*_ROCK_HEIGHT, size=n_rocks)
    widths = rng.uniform(*_ROCK_WIDTH, size=n_rocks)
    lengths = widths * rng.uniform(*_ROCK_ELONGATION, size=n_rocks)
    angles = rng.uniform(0.0, math.pi, size=n_rocks)
    spacing = coords[1] - coords[0]
    rocks = np.zeros_like(hills)
    for (cx, cy), height, width, length, angle in zip(
        centres, heights, widths, lengths, angles, strict=True
    ):
        # Only the patch around the rock: a full-grid evaluation per rock would cost 10x more.
        reach = math.ceil((length + _ROCK_FLANK) / spacing) + 1
        i = round((cx - extent[0]) / spacing)
        j = round((cy - extent[2]) / spacing)
        i0, i1 = max(i - reach, 0), min(i + reach + 1, TERRAIN_SAMPLES)
        j0, j1 = max(j - reach, 0), min(j + reach + 1, TERRAIN_SAMPLES)
        dx, dy = coords[None, i0:i1] - cx, coords[j0:j1, None] - cy
        along = dx * math.cos(angle) + dy * math.sin(angle)
        across = -dx * math.sin(angle) + dy * math.cos(angle)
        # Elliptic footprint, measured in metres across the rock: the flank is steepest there.
        r = np.hypot(along * (width / length), across)
        # Flat top, steep flank: a smoothstep from width - flank to width + flank.
        t = np.clip((width + _ROCK_FLANK - r) / (2 * _ROCK_FLANK), 0.0, 1.0)
        profile = height * t * t * (3.0 - 2.0 * t)
        np.maximum(rocks[j0:j1, i0:i1], profile, out=rocks[j0:j1, i0:i1])

    terrain = hills + rocks
    terrain -= terrain.min()
    terrain *= min(1.0, MAX_RELIEF / np.ptp(terrain))
    heights32 = terrain.astype(np.float32)
    heights32.flags.writeable = False
    return HeightMap(heights32, extent, seed=int(seed))
