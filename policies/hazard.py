"""Foothold hazard map of a heightfield: how close a foothold is to a hole or a step edge.

The residual policy's foothold term (``RewardConfig.w_foot``) needs a dense signal that says
a planned foothold is about to land in a gap, in a trench or on the rim of a stone, long
before the fall that a sparse reward would wait for. The hazard of a point is

    hazard = clip(1 - d / falloff, 0, 1),

d the planar distance [m] to the nearest hazard vertex: a hole vertex or an edge-band vertex
of the Quad-SDK-style traversability map (planners.traversability, the same hole and edge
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

    def __call__(self, x: np.ndarray, y: np.ndarray) -> FloatArray:
        """Hazard at world points (x, y) (bilinear; 1 outside the grid)."""
        cols = (np.asarray(x, dtype=float) - self.origin[0]) / self.resolution
        rows = (np.asarray(y, dtype=float) - self.origin[1]) / self.resolution
        return ndimage.map_coordinates(
            self.hazard, np.stack([rows, cols]), order=1, mode="constant", cval=1.0
        )


def hazard_map(
    terrain: Heightfield,
    falloff: float = 0.06,
    trav_cfg: TraversabilityConfig | None = None,
) -> HazardMap:
    """Hazard map of ``terrain``: 1 on hole and edge vertices, 0 beyond ``falloff`` [m]."""
    if not falloff > 0.0:
        raise ConfigError(f"hazard falloff must be > 0 m, got {falloff}")
    tmap = traversability_map(terrain, trav_cfg or TraversabilityConfig())
    bad = tmap.hole | tmap.edge
    res = float(terrain.resolution)
    if bad.any():
        dist = ndimage.distance_transform_edt(~bad) * res
        hazard = np.clip(1.0 - dist / falloff, 0.0, 1.0)
    else:
        hazard = np.zeros(bad.shape)
    hazard.setflags(write=False)
    return HazardMap(hazard=hazard, resolution=res, origin=terrain.origin)


__all__ = ["HazardMap", "hazard_map"]
