"""Quad-SDK's test worlds as fixed terrains: one feature 3 m ahead of the spawn.

Quad-SDK (``quad_simulator/gazebo_scripts/worlds``) tests its stack on worlds with a single
feature ahead of the start: flat, a step of 10, 20 or 25 cm, a gap of 20, 40 or 80 cm, rough
ground of 25 cm (40 cm exists too, not built here) and ``slope_20``. Measured from its meshes
(docs/terrain.md): the steps rise and the gaps open at x = 3 m from the start, slope_20 is a
20 % grade (11.3 deg), not 20 deg, rough_25cm spans 2-23 cm of height with faces up to 37 deg,
and the step, gap and slope meshes end 7 m ahead of the start. The Go2 is a robot Quad-SDK
drives (its go2.yaml), so the worlds are built at their own scale, not rescaled.

Each world is built on the grid of the procedural families (:class:`TerrainConfig`: resolution,
width, the pad at height 0 from ``pad_start``, the field ends at ``x_end``) with their signature
``(difficulty, rng, cfg) -> Heightfield``, so ``make_terrain`` builds them by name. A world is
fixed: it ignores the difficulty and the generator (the trial seed varies only the start pose,
with it the line of the commanded course, and any faults). The spawn is at x = 0 and every
feature starts at :data:`FEATURE_X` = 3 m; ground before it is flat at 0.

Worlds (the step heights asked for were 10/20/30 cm; Quad-SDK ships 10/20/25, so 10, 20, 25
and 30 are all built):

- ``qs_flat``: flat at 0.
- ``qs_step_10`` / ``_20`` / ``_25`` / ``_30``: one rise of 0.10 / 0.20 / 0.25 / 0.30 m that
  stays up to the end of the field. The riser spans the one cell whose vertices straddle
  x = 3 m (on the default grid 2.98 to 3.02 m, so the mid-height of the riser is at x = 3 m).
- ``qs_gap_20`` / ``_40`` / ``_80``: a trench 0.20 / 0.40 / 0.80 m wide and ``cfg.gap_depth``
  (0.3 m) deep across the whole width, then ground at 0 again. Vertices with x in
  [3, 3 + width] are at -gap_depth; with one-cell walls the trench is ``width`` wide at
  mid-depth (on the default grid from x = 3.00 to 3 + width).
- ``qs_slope_20``: a 20 % grade (rise / run = 0.2) up over :data:`SLOPE_RAMP` = 1.5 m
  (x = 3 to 4.5 m, to 0.30 m), a plateau of :data:`SLOPE_PLATEAU` = 1 m at 0.30 m, the same
  grade down to 0 (x = 5.5 to 7 m, where Quad-SDK's mesh ends), then flat at 0.
- ``qs_rough_25``: smoothed noise from the constant seed :data:`ROUGH_SEED` (the same field for
  every trial seed), features :data:`ROUGH_FEATURE` = 0.47 m wide, mapped so that heights over
  x >= 3 m span :data:`ROUGH_SPAN` = 2-23 cm, blended in from 0 over :data:`ROUGH_BLEND` =
  0.5 m after x = 3 m. On the default grid the steepest MuJoCo triangle is 37.5 deg.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.terrain import Heightfield, smoothstep
from sim.terrain_families import TerrainConfig, _from_profile, _grid, _smoothing_matrix

FEATURE_X = 3.0
"""World x of every world's feature (the spawn is at x = 0) in [m]."""
WORLD_GROUP = "quadsdk_worlds"
"""Group name that stands for every world of :data:`WORLDS` (``--terrain quadsdk_worlds``)."""
SLOPE_GRADE = 0.20
"""Rise over run of qs_slope_20's ramps (20 %, 11.3 deg)."""
SLOPE_RAMP = 1.5
"""Horizontal length of each of qs_slope_20's ramps in [m]."""
SLOPE_PLATEAU = 1.0
"""Length of qs_slope_20's plateau in [m]."""
ROUGH_SEED = 25
"""Constant seed of qs_rough_25's noise: the world is fixed, whatever the trial seed."""
ROUGH_FEATURE = 0.47
"""Feature width of qs_rough_25 in [m] (Gaussian std = width / 4), chosen so that its steepest
face is about 37 deg on the default grid."""
ROUGH_SPAN = (0.02, 0.23)
"""(min, max) height of qs_rough_25 over x >= FEATURE_X in [m]."""
ROUGH_BLEND = 0.5
"""Length after FEATURE_X over which qs_rough_25 blends in from 0 in [m]."""

_EPS = 1e-9
"""Tolerance in cells when a feature edge falls on a vertex."""


@dataclass(frozen=True)
class WorldFamily:
    """One fixed world: a terrain family whose field depends only on the grid ``cfg``."""

    build: Callable[[TerrainConfig], Heightfield]
    """The world's heightfield on the grid of a config."""
    summary: str
    """One line of geometry (docs and the report)."""

    def __call__(
        self, difficulty: float, rng: np.random.Generator, cfg: TerrainConfig
    ) -> Heightfield:
        """The world on ``cfg``'s grid; ``difficulty`` and ``rng`` are unused (it is fixed)."""
        return self.build(cfg)


def _first_at_or_past(x: float, origin_x: float, cfg: TerrainConfig) -> int:
    """Index of the first vertex at or past world ``x`` [m]."""
    return int(np.ceil((x - origin_x) / cfg.resolution - _EPS))


def _flat(cfg: TerrainConfig) -> Heightfield:
    xs, ys, origin = _grid(cfg)
    return _from_profile(np.zeros(xs.size), ys.size, origin, cfg)


def _step(rise: float) -> Callable[[TerrainConfig], Heightfield]:
    def build(cfg: TerrainConfig) -> Heightfield:
        xs, ys, origin = _grid(cfg)
        profile = np.zeros(xs.size)
        profile[_first_at_or_past(FEATURE_X, origin[0], cfg) :] = rise
        return _from_profile(profile, ys.size, origin, cfg)

    return build


def _gap(width: float) -> Callable[[TerrainConfig], Heightfield]:
    def build(cfg: TerrainConfig) -> Heightfield:
        xs, ys, origin = _grid(cfg)
        i0 = _first_at_or_past(FEATURE_X, origin[0], cfg)
        i1 = int(np.floor((FEATURE_X + width - origin[0]) / cfg.resolution + _EPS))
        profile = np.zeros(xs.size)
        profile[i0 : i1 + 1] = -cfg.gap_depth
        return _from_profile(profile, ys.size, origin, cfg)

    return build


def _slope(cfg: TerrainConfig) -> Heightfield:
    xs, ys, origin = _grid(cfg)
    top = SLOPE_GRADE * SLOPE_RAMP
    x1 = FEATURE_X + SLOPE_RAMP
    x2 = x1 + SLOPE_PLATEAU
    kx = [FEATURE_X, x1, x2, x2 + SLOPE_RAMP]
    kh = [0.0, top, top, 0.0]
    return _from_profile(np.interp(xs, kx, kh), ys.size, origin, cfg)


def _rough(cfg: TerrainConfig) -> Heightfield:
    xs, ys, origin = _grid(cfg)
    rng = np.random.default_rng(ROUGH_SEED)
    sigma = ROUGH_FEATURE / 4.0 / cfg.resolution
    noise = rng.standard_normal((ys.size, xs.size))
    field = _smoothing_matrix(ys.size, sigma) @ noise @ _smoothing_matrix(xs.size, sigma).T
    patch = xs >= FEATURE_X - _EPS
    lo, hi = float(field[:, patch].min()), float(field[:, patch].max())
    low, high = ROUGH_SPAN
    heights = low + (high - low) * (field - lo) / (hi - lo)
    heights *= smoothstep((xs - FEATURE_X) / ROUGH_BLEND)[None, :]
    return Heightfield(heights + 0.0, cfg.resolution, origin)  # + 0.0: no -0.0


def _step_world(cm: int) -> WorldFamily:
    return WorldFamily(_step(cm / 100.0), f"a {cm} cm step up at x = 3 m that stays up")


def _gap_world(cm: int) -> WorldFamily:
    return WorldFamily(
        _gap(cm / 100.0), f"a {cm} cm wide, 0.3 m deep trench from x = 3 m, then ground at 0"
    )


WORLDS: dict[str, WorldFamily] = {
    "qs_flat": WorldFamily(_flat, "flat at 0"),
    "qs_step_10": _step_world(10),
    "qs_step_20": _step_world(20),
    "qs_step_25": _step_world(25),
    "qs_step_30": _step_world(30),
    "qs_gap_20": _gap_world(20),
    "qs_gap_40": _gap_world(40),
    "qs_gap_80": _gap_world(80),
    "qs_slope_20": WorldFamily(
        _slope,
        "20 % grade up from x = 3 m to 0.3 m over 1.5 m, 1 m plateau, the same grade down "
        "to 0 at x = 7 m",
    ),
    "qs_rough_25": WorldFamily(
        _rough, "fixed rough ground from x = 3 m, heights 2-23 cm, faces up to ~37 deg"
    ),
}
"""Quad-SDK's test worlds by name (fixed terrains: one difficulty, the same for every seed)."""


__all__ = [
    "FEATURE_X",
    "ROUGH_BLEND",
    "ROUGH_FEATURE",
    "ROUGH_SEED",
    "ROUGH_SPAN",
    "SLOPE_GRADE",
    "SLOPE_PLATEAU",
    "SLOPE_RAMP",
    "WORLDS",
    "WORLD_GROUP",
    "WorldFamily",
]
