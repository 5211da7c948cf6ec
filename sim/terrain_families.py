"""Terrain families and their registry.

Each family is a function ``(difficulty, rng, cfg) -> Heightfield``. The robot spawns at world
(0, 0) facing +x on a flat pad at height 0 over x in [cfg.pad_start, cfg.pad_end] (whole
width); the course runs from ``cfg.pad_end`` for ``cfg.length`` metres along +x. Difficulty
d in [0, 1] interpolates linearly between each ``(easy, hard)`` pair of :class:`TerrainConfig`.

Steps, stone edges and trench walls are as vertical as a heightfield allows: the height
changes between two adjacent vertices (one cell, ``cfg.resolution``, of slope).

Quad-SDK's fixed test worlds (:mod:`sim.quadsdk_worlds`) share this grid and signature;
:func:`make_terrain` builds them by name too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from numbers import Integral, Real

import numpy as np
from numpy.typing import NDArray

from sim.exceptions import ConfigError
from sim.terrain import FloatArray, Heightfield, smoothstep

Range = tuple[float, float]


@dataclass(frozen=True)
class TerrainConfig:
    """Geometry shared by all families, and each family's (easy, hard) parameters."""

    resolution: float = 0.04
    """Vertex spacing in [m]."""
    width: float = 4.0
    """Extent along y in [m], centred on y = 0."""
    pad_start: float = -1.5
    """x of the -x edge of the field (start of the flat spawn pad) in [m]."""
    pad_end: float = 1.0
    """x where the flat pad at height 0 ends and the course begins in [m]."""
    length: float = 11.5
    """Course length beyond ``pad_end`` in [m]; the field ends at pad_end + length."""
    blend: float = 0.2
    """Width of the smooth blend from the pad into rough ground in [m]."""
    gap_depth: float = 0.3
    """Depth below 0 of the gaps between stones and of the trenches in [m]."""
    rough_amplitude: Range = (0.0, 0.10)
    """Max |height| of rough ground in [m], (easy, hard)."""
    rough_scale: Range = (0.1, 0.3)
    """Range from which rough feature widths are drawn in [m] (not difficulty-scaled)."""
    rough_layers: int = 2
    """Number of smoothed-noise layers summed for rough ground, each with its own width."""
    rough_block_height: Range = (0.0, 0.18)
    """Rough ground's steps: the noise sits on square blocks whose heights are drawn from
    U(-h/2, h/2), so two neighbouring blocks differ by up to h [m], (easy, hard)."""
    rough_block_size: float = 0.3
    """Side of rough ground's blocks in [m] (not difficulty-scaled)."""
    rough_hole_fraction: Range = (0.0, 0.08)
    """Fraction of rough ground's blocks that are holes, (easy, hard): a missing block, a pit
    one block wide where a blind foothold drops in and a terrain-aware one steps around."""
    rough_hole_depth: float = 0.3
    """Depth of rough ground's holes below the lowest point of the rest of the field [m]."""
    slope_deg: Range = (0.0, 36.0)
    """Ramp angle in [deg], (easy, hard)."""
    slope_ramp: float = 2.5
    """Horizontal length of each ramp in [m]."""
    slope_plateau: float = 1.5
    """Length of the plateau between the up and the down ramp in [m]."""
    slope_flat: float = 1.5
    """Length of the flat at 0 after the down ramp in [m]."""
    stair_height: Range = (0.02, 0.18)
    """Step rise in [m], (easy, hard)."""
    stair_tread: Range = (0.35, 0.25)
    """Step run in [m], (easy, hard)."""
    stair_steps: int = 4
    """Risers per flight (the flight up, then as many down)."""
    stair_landing: float = 1.0
    """Length of the top landing and of the flat after each flight down in [m]."""
    feature_offset: float = 0.35
    """Slopes and stairs start at ``pad_end`` + U(0, feature_offset) [m], drawn from the
    seed: where the footholds meet the edges changes from seed to seed (without it, every
    seed of these families is the same trial)."""
    stone_size: Range = (0.5, 0.2)
    """Side of the square stones in [m], (easy, hard)."""
    stone_gap: Range = (0.0, 0.25)
    """Gap between neighbouring stones in [m], (easy, hard)."""
    stone_jitter: float = 0.02
    """Max random offset of stone positions (capped at gap / 4) and heights in [m]."""
    trench_width: Range = (0.05, 0.45)
    """Width of each trench along x in [m], (easy, hard)."""
    trench_spacing: Range = (1.0, 1.5)
    """Range from which the solid ground between trenches is drawn in [m]."""
    mixed_segment: float = 2.5
    """Length of each segment of the mixed family in [m]."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            if not all(math.isfinite(float(v)) for v in values):
                raise ConfigError(f"TerrainConfig.{f.name} must be finite, got {value}")
        positive = (
            "resolution",
            "width",
            "length",
            "blend",
            "gap_depth",
            "slope_ramp",
            "rough_block_size",
            "rough_hole_depth",
            "mixed_segment",
        )
        if self.feature_offset < 0.0:
            raise ConfigError(
                f"TerrainConfig.feature_offset must be >= 0, got {self.feature_offset}"
            )
        for name in positive:
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"TerrainConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("stone_gap", "rough_block_height"):
            if min(getattr(self, name)) < 0.0:
                raise ConfigError(f"TerrainConfig.{name} must be >= 0, got {getattr(self, name)}")
        holes = self.rough_hole_fraction
        if not all(0.0 <= v < 1.0 for v in holes):
            raise ConfigError(f"TerrainConfig.rough_hole_fraction must lie in [0, 1), got {holes}")
        if not self.pad_start < 0.0 < self.pad_end:
            raise ConfigError("TerrainConfig needs pad_start < 0 < pad_end (spawn at x = 0)")
        if self.rough_layers < 1 or self.stair_steps < 1:
            raise ConfigError("TerrainConfig.rough_layers and stair_steps must be >= 1")
        for name in ("stair_tread", "stone_size", "trench_width", "rough_scale"):
            if min(getattr(self, name)) <= 0.0:
                raise ConfigError(f"TerrainConfig.{name} must be > 0, got {getattr(self, name)}")

    @property
    def x_end(self) -> float:
        """x of the +x edge of the field in [m]."""
        return self.pad_end + self.length


DEFAULT_CONFIG = TerrainConfig()
"""The default terrain geometry."""

TerrainFamily = Callable[[float, np.random.Generator, TerrainConfig], Heightfield]


def _lerp(pair: Range, d: float) -> float:
    return pair[0] + (pair[1] - pair[0]) * d


def _grid(cfg: TerrainConfig) -> tuple[FloatArray, FloatArray, tuple[float, float]]:
    """Vertex x (nx,) and y (ny,) in [m], and the origin, for the field of ``cfg``."""
    nx = round((cfg.x_end - cfg.pad_start) / cfg.resolution) + 1
    ny = round(cfg.width / cfg.resolution) + 1
    origin = (cfg.pad_start, -0.5 * (ny - 1) * cfg.resolution)
    xs = origin[0] + cfg.resolution * np.arange(nx, dtype=np.float64)
    ys = origin[1] + cfg.resolution * np.arange(ny, dtype=np.float64)
    return xs, ys, origin


def _from_profile(
    profile: FloatArray, ny: int, origin: tuple[float, float], cfg: TerrainConfig
) -> Heightfield:
    """Heightfield constant along y with heights ``profile`` (nx,) along x."""
    return Heightfield(np.tile(profile, (ny, 1)), cfg.resolution, origin)


def flat(difficulty: float, rng: np.random.Generator, cfg: TerrainConfig) -> Heightfield:
    """Flat ground at 0 (difficulty and rng are unused)."""
    xs, ys, origin = _grid(cfg)
    return Heightfield(np.zeros((ys.size, xs.size)), cfg.resolution, origin)


def _smoothing_matrix(n: int, sigma_cells: float) -> FloatArray:
    """(n, n) row-normalised Gaussian smoothing matrix of std ``sigma_cells`` vertices."""
    k = np.arange(n, dtype=np.float64)
    w = np.exp(-0.5 * ((k[:, None] - k[None, :]) / sigma_cells) ** 2)
    return w / w.sum(axis=1, keepdims=True)


def rough(difficulty: float, rng: np.random.Generator, cfg: TerrainConfig) -> Heightfield:
    """Smoothed random ground with steps and holes in it: noise of max |h| = rough_amplitude,
    features rough_scale wide, on blocks up to rough_block_height apart, a rough_hole_fraction
    of them missing.

    The noise is a sum of ``rough_layers`` Gaussian-smoothed white-noise layers, each with a
    feature width L drawn from ``rough_scale`` (std L / 4, so +-2 std spans L), blended in over
    ``blend`` after the pad and rescaled so that max |h| equals the amplitude. The blocks are a
    lattice of squares of side ``rough_block_size`` from ``pad_end`` on, the lattice shifted by
    U(0, side) along x and y, each block raised by U(-h/2, h/2): vertical steps of up to h
    between two vertices, where a blind foothold slips or stubs a toe. Each block is a hole
    with probability ``rough_hole_fraction``: its vertices drop to ``rough_hole_depth`` below
    the lowest vertex of the rest of the field.
    """
    xs, ys, origin = _grid(cfg)
    amp = _lerp(cfg.rough_amplitude, difficulty)
    field = np.zeros((ys.size, xs.size))
    for _ in range(cfg.rough_layers):
        sigma = rng.uniform(*cfg.rough_scale) / 4.0 / cfg.resolution
        noise = rng.standard_normal((ys.size, xs.size))
        layer = _smoothing_matrix(ys.size, sigma) @ noise @ _smoothing_matrix(xs.size, sigma).T
        field += layer / max(float(np.std(layer)), 1e-12)
    field *= smoothstep((xs - cfg.pad_end) / cfg.blend)[None, :]
    peak = float(np.max(np.abs(field)))
    scale = amp / peak if peak > 0.0 else 0.0
    height = _lerp(cfg.rough_block_height, difficulty)
    tops, holes = _blocks(xs, ys, height, _lerp(cfg.rough_hole_fraction, difficulty), rng, cfg)
    field = field * scale + tops
    if np.any(holes):
        field[holes] = float(np.min(field[~holes])) - cfg.rough_hole_depth
    return Heightfield(field + 0.0, cfg.resolution, origin)  # + 0.0: no -0.0


def _blocks(
    xs: FloatArray,
    ys: FloatArray,
    height: float,
    hole_fraction: float,
    rng: np.random.Generator,
    cfg: TerrainConfig,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """(ny, nx) heights of a lattice of square blocks beyond pad_end, each U(-h/2, h/2), and
    the (ny, nx) mask of the vertices on blocks that are holes, each with probability
    hole_fraction (none on the pad)."""
    side = cfg.rough_block_size
    shift = rng.uniform(0.0, side, 2)
    ix = np.floor((xs - cfg.pad_end + shift[0]) / side).astype(np.intp)
    iy = np.floor((ys - ys[0] + shift[1]) / side).astype(np.intp)
    shape = (int(iy[-1]) + 1, int(ix[-1]) + 1)
    tops = rng.uniform(-0.5 * height, 0.5 * height, shape)
    pick = iy[:, None], np.maximum(ix, 0)[None, :]
    out = tops[pick]
    on_pad = xs <= cfg.pad_end
    out[:, on_pad] = 0.0
    holes = (rng.random(shape) < hole_fraction)[pick]
    holes[:, on_pad] = False
    return out, holes


def _start_offset(rng: np.random.Generator, cfg: TerrainConfig) -> float:
    """Seeded distance from ``pad_end`` to the first feature of a periodic course [m]."""
    return float(rng.uniform(0.0, cfg.feature_offset)) if cfg.feature_offset > 0.0 else 0.0


def slopes(difficulty: float, rng: np.random.Generator, cfg: TerrainConfig) -> Heightfield:
    """Ramps of slope_deg: up over slope_ramp, plateau, down, flat at 0, repeated; the first
    ramp starts at pad_end + U(0, feature_offset)."""
    xs, ys, origin = _grid(cfg)
    rise = cfg.slope_ramp * math.tan(math.radians(_lerp(cfg.slope_deg, difficulty)))
    x = cfg.pad_end + _start_offset(rng, cfg)
    kx, kh = [xs[0], x], [0.0, 0.0]
    while x < cfg.x_end:
        for dx, h in (
            (cfg.slope_ramp, rise),
            (cfg.slope_plateau, rise),
            (cfg.slope_ramp, 0.0),
            (cfg.slope_flat, 0.0),
        ):
            x += dx
            kx.append(x)
            kh.append(h)
    return _from_profile(np.interp(xs, kx, kh), ys.size, origin, cfg)


def stairs(difficulty: float, rng: np.random.Generator, cfg: TerrainConfig) -> Heightfield:
    """A flight of stair_steps up, a landing, a flight down, a flat; repeated.

    The first riser is at pad_end + U(0, feature_offset); each riser is a vertical step
    between two vertices.
    """
    xs, ys, origin = _grid(cfg)
    rise = _lerp(cfg.stair_height, difficulty)
    tread = _lerp(cfg.stair_tread, difficulty)
    risers: list[float] = []
    deltas: list[float] = []
    x = cfg.pad_end + _start_offset(rng, cfg)
    while x < cfg.x_end:
        for sign in (1.0, -1.0):
            for k in range(cfg.stair_steps):
                risers.append(x + k * tread)
                deltas.append(sign * rise)
            x += (cfg.stair_steps - 1) * tread + cfg.stair_landing
    # index of the first vertex at or past each riser (robust to float noise at the edge)
    first = np.ceil((np.asarray(risers) - origin[0]) / cfg.resolution - 1e-9).astype(np.intp)
    profile = (np.arange(xs.size)[:, None] >= first[None, :]).astype(np.float64) @ np.asarray(
        deltas
    )
    return _from_profile(profile, ys.size, origin, cfg)


def _stone_ids(coords: FloatArray, left: FloatArray, size: float) -> NDArray[np.intp]:
    """Stone index per vertex along one axis (-1 in gaps), with >= 1 gap vertex between stones.

    ``left`` are the sorted lower edges of the stones; a stone covers [left, left + size).
    """
    k = np.searchsorted(left, coords, side="right") - 1
    kc = np.clip(k, 0, left.size - 1)
    ids = np.where((k >= 0) & (coords < left[kc] + size), k, -1)
    touching = (ids[:-1] >= 0) & (ids[1:] >= 0) & (ids[:-1] != ids[1:])
    ids[1:][touching] = -1
    return ids


def stones(difficulty: float, rng: np.random.Generator, cfg: TerrainConfig) -> Heightfield:
    """Square stepping stones on a lattice over the whole width, gaps gap_depth deep.

    Stone columns (along x) and rows (along y) are offset by up to min(stone_jitter, gap / 4),
    and each stone's top by up to stone_jitter. A stone is centred on y = 0 before jitter;
    the first column starts one gap after the pad. At least one gap vertex always separates
    two stones, and the pad, whatever the jitter; a gap narrower than half the resolution (the
    easy end, gap 0) is not a pit but ground at 0 between the stones' jittered tops.
    """
    xs, ys, origin = _grid(cfg)
    size = _lerp(cfg.stone_size, difficulty)
    gap = _lerp(cfg.stone_gap, difficulty)
    pitch = size + gap
    jit = min(cfg.stone_jitter, 0.25 * gap)
    n_cols = max(1, math.ceil((cfg.x_end - cfg.pad_end - gap) / pitch))
    n_half = math.ceil((0.5 * cfg.width + 0.5 * size) / pitch)
    left_x = cfg.pad_end + gap + pitch * np.arange(n_cols) + rng.uniform(-jit, jit, n_cols)
    left_y = pitch * np.arange(-n_half, n_half + 1) - 0.5 * size
    left_y = left_y + rng.uniform(-jit, jit, left_y.size)
    tops = rng.uniform(-cfg.stone_jitter, cfg.stone_jitter, (left_y.size, n_cols))
    # column 0 is the pad, stone columns are 1..n_cols, -1 a gap
    col = _stone_ids(xs, left_x, size)
    pad = xs <= cfg.pad_end
    col = np.where(pad, 0, np.where(col >= 0, col + 1, -1))
    col[1:][(col[:-1] == 0) & (col[1:] > 0)] = -1  # one gap vertex right after the pad
    row = _stone_ids(ys, left_y, size)
    on_stone = (row[:, None] >= 0) & (col[None, :] > 0)
    heights = np.where(
        on_stone, tops[np.maximum(row, 0)[:, None], np.maximum(col - 1, 0)[None, :]], 0.0
    )
    # a gap narrower than half a vertex spacing is below what the grid resolves: no pit
    depth = cfg.gap_depth if gap >= 0.5 * cfg.resolution else 0.0
    heights = np.where(on_stone | pad[None, :], heights, -depth)
    return Heightfield(heights, cfg.resolution, origin)


def gaps(difficulty: float, rng: np.random.Generator, cfg: TerrainConfig) -> Heightfield:
    """Trenches across the path (along y), trench_width wide, gap_depth deep.

    Solid ground between trenches (and before the first) is drawn from ``trench_spacing``.
    A trench is round(width / resolution) vertices (at least one) at -gap_depth, so its width
    read from the array is within half a cell of ``trench_width``.
    """
    xs, ys, origin = _grid(cfg)
    width = _lerp(cfg.trench_width, difficulty)
    count = max(1, round(width / cfg.resolution))
    profile = np.zeros(xs.size)
    x = cfg.pad_end
    while True:
        x += rng.uniform(*cfg.trench_spacing)
        i0 = math.ceil((x - origin[0]) / cfg.resolution - 1e-9)
        if i0 + count >= xs.size:
            break
        profile[i0 : i0 + count] = -cfg.gap_depth
        x = float(xs[i0 + count - 1]) + cfg.resolution
    return _from_profile(profile, ys.size, origin, cfg)


MIXED_FROM: tuple[str, ...] = ("rough", "slopes", "stairs", "stones", "gaps")
"""The families the mixed family draws its segments from."""
_LEVEL_CARRIED = ("slopes", "stairs")
"""Families whose height at a segment's end is the level the next segment starts from (the
others end at their base level, 0: rough ground blends in from 0 and its blocks are its own
steps, stones and trenches are cut into the ground at 0)."""


@dataclass(frozen=True)
class Segment:
    """One segment of a mixed course."""

    family: str
    x0: float
    """Start along x [m] (the segment's builder has its pad end here)."""
    x1: float
    """End along x [m]."""
    level: float
    """Height the segment starts from [m] (added to its family's heights)."""


def mixed_segments(
    difficulty: float, rng: np.random.Generator, cfg: TerrainConfig
) -> tuple[list[Segment], FloatArray]:
    """The segments of a mixed course and its heights (ny, nx): see :func:`mixed`."""
    xs, ys, origin = _grid(cfg)
    heights = np.zeros((ys.size, xs.size))
    segments: list[Segment] = []
    x0, level = cfg.pad_end, 0.0
    while x0 < cfg.x_end - 1e-9:
        name = MIXED_FROM[int(rng.integers(len(MIXED_FROM)))]
        x1 = min(x0 + cfg.mixed_segment, cfg.x_end)
        seg_cfg = replace(cfg, pad_end=x0, length=cfg.x_end - x0)  # the same vertex grid
        part = TERRAINS[name](difficulty, rng, seg_cfg).heights
        cols = (xs >= x0 - 1e-9) & (xs < x1 - 1e-9) if x1 < cfg.x_end else xs >= x0 - 1e-9
        heights[:, cols] = part[:, cols] + level
        segments.append(Segment(name, x0, x1, level))
        if name in _LEVEL_CARRIED:
            level += float(part[ys.size // 2, np.flatnonzero(cols)[-1]])
        x0 = x1
    return segments, heights


def mixed(difficulty: float, rng: np.random.Generator, cfg: TerrainConfig) -> Heightfield:
    """A course of ``mixed_segment``-long segments, each a family of :data:`MIXED_FROM` drawn
    from the seed, at the same difficulty (real courses mix them).

    Segment k is its family's heightfield built with its pad ending at the segment's start
    (so its features start there), cut to the segment and raised to the level where the
    previous slope or stair segment ended: the course is continuous at a segment boundary
    except for what a rough, stone or trench segment has of its own steps.
    """
    _, heights = mixed_segments(difficulty, rng, cfg)
    origin = _grid(cfg)[2]
    return Heightfield(heights, cfg.resolution, origin)


TERRAINS: dict[str, TerrainFamily] = {
    "flat": flat,
    "rough": rough,
    "slopes": slopes,
    "stairs": stairs,
    "stones": stones,
    "gaps": gaps,
    "mixed": mixed,
}
"""Terrain families by name (the procedural ones; the fixed worlds of Quad-SDK are in
:data:`sim.quadsdk_worlds.WORLDS`, see :func:`terrain_family`)."""


def terrain_family(name: str) -> TerrainFamily:
    """The builder of terrain ``name``: a family of :data:`TERRAINS` or a fixed world of
    :data:`sim.quadsdk_worlds.WORLDS`.

    Raises:
        ConfigError: unknown name (the message lists the valid ones).
    """
    from sim.quadsdk_worlds import WORLDS  # deferred: the worlds build on this module's grid

    family = TERRAINS.get(name) or WORLDS.get(name)
    if family is None:
        valid = ", ".join([*TERRAINS, *WORLDS])
        raise ConfigError(f"unknown terrain {name!r}; valid names: {valid}")
    return family


def make_rng(seed_or_rng: int | np.random.Generator) -> np.random.Generator:
    """A Generator as given, or ``np.random.default_rng(seed)`` for an integer seed >= 0."""
    if isinstance(seed_or_rng, np.random.Generator):
        return seed_or_rng
    if isinstance(seed_or_rng, bool) or not isinstance(seed_or_rng, Integral):
        raise ConfigError(f"seed must be an int >= 0 or a numpy Generator, got {seed_or_rng!r}")
    if seed_or_rng < 0:
        raise ConfigError(f"seed must be >= 0, got {seed_or_rng}")
    return np.random.default_rng(int(seed_or_rng))


def make_terrain(
    name: str,
    difficulty: float,
    seed_or_rng: int | np.random.Generator,
    cfg: TerrainConfig = DEFAULT_CONFIG,
) -> Heightfield:
    """Build terrain family or world ``name`` (:func:`terrain_family`) at ``difficulty`` in
    [0, 1] (a fixed world ignores the difficulty and the seed).

    Raises:
        ConfigError: unknown name (the message lists the valid ones), difficulty outside
            [0, 1], or a negative / non-integer seed.
    """
    family = terrain_family(name)
    if (
        isinstance(difficulty, bool)
        or not isinstance(difficulty, Real)
        or not 0.0 <= float(difficulty) <= 1.0
    ):
        raise ConfigError(f"difficulty must be a number in [0, 1], got {difficulty!r}")
    return family(float(difficulty), make_rng(seed_or_rng), cfg)
