"""Foothold hazard map of a heightfield: how close a foothold is to a hole or a step edge.

The residual policy's foothold term (``RewardConfig.w_foot``) needs a dense signal that says
a planned foothold is about to land in a gap, in a trench or on the rim of a stone, long
before the fall that a sparse reward would wait for. The hazard of a point is a signed-distance ramp

    hazard = clip(1 - d_out / falloff, 0, 1)            on safe ground,
    hazard = min(1 + d_in / falloff, max_hazard)        on a hazard vertex,

d_out the planar distance [m] to the nearest hazard vertex, d_in the distance from a hazard
vertex to the nearest safe one. Inside a wide trench the hazard still falls towards the
nearer rim, so a small exploratory shift of the foothold is rewarded everywhere, not only
within ``falloff`` of the rim. Hazard vertices are the hole and edge-band vertices of the
Quad-SDK-style traversability map (planners.traversability, the same hole and edge
tests the quadsdk planner uses; slope and roughness do not count, so a ramp or rough ground
has no hazard). Computed once per terrain with a Euclidean distance transform on the
heightfield's vertex grid, read with bilinear interpolation.

It is a reward-shaping term only: the policy observes heightmap patches, never this map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from planners.traversability import TraversabilityConfig, traversability_map
from sim.exceptions import ConfigError
from sim.terrain import FloatArray, Heightfield


@dataclass(frozen=True, eq=False)
class HazardMap:
    """Hazard in [0, 1] on a heightfield's vertex grid (ny, nx)."""

    hazard: FloatArray
    resolution: float
    origin: tuple[float, float]
    outside: float
    """Hazard outside the grid."""

    def __call__(self, x: np.ndarray, y: np.ndarray) -> FloatArray:
        """Hazard at world points (x, y) (bilinear; the largest value outside the grid)."""
        cols = (np.asarray(x, dtype=float) - self.origin[0]) / self.resolution
        rows = (np.asarray(y, dtype=float) - self.origin[1]) / self.resolution
        return ndimage.map_coordinates(
            self.hazard, np.stack([rows, cols]), order=1, mode="constant", cval=self.outside
        )


def hazard_map(
    terrain: Heightfield,
    falloff: float = 0.06,
    max_hazard: float = 3.0,
    trav_cfg: TraversabilityConfig | None = None,
) -> HazardMap:
    """Hazard map of ``terrain``: >= 1 on hole and edge vertices (growing with the distance
    to safe ground, at most ``max_hazard``), 0 beyond ``falloff`` [m] from them."""
    if not (falloff > 0.0 and max_hazard >= 1.0):
        raise ConfigError(
            f"hazard falloff must be > 0 m and max_hazard >= 1, got {falloff}, {max_hazard}"
        )
    tmap = traversability_map(terrain, trav_cfg or TraversabilityConfig())
    bad = tmap.hole | tmap.edge
    res = float(terrain.resolution)
    if bad.all():
        hazard = np.full(bad.shape, float(max_hazard))
    elif bad.any():
        d_out = ndimage.distance_transform_edt(~bad) * res
        d_in = ndimage.distance_transform_edt(bad) * res
        hazard = np.where(
            bad,
            np.minimum(1.0 + d_in / falloff, max_hazard),
            np.clip(1.0 - d_out / falloff, 0.0, 1.0),
        )
    else:
        hazard = np.zeros(bad.shape)
    hazard.setflags(write=False)
    return HazardMap(
        hazard=hazard, resolution=res, origin=terrain.origin, outside=float(max_hazard)
    )


__all__ = ["HazardMap", "hazard_map"]
