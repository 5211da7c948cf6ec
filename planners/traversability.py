"""Quad-SDK-style traversability map of a heightfield (REFERENCE §3).

Computed once per terrain on the heightfield's own vertex grid (0.04 m here; Quad-SDK uses
0.05 m) with vectorised ``scipy.ndimage`` filters:

- holes: Quad-SDK's map has no data in holes; here a hole is a vertex more than
  ``hole_depth`` below the highest vertex within ``hole_radius`` (gaps between stones,
  trenches);
- ``z_inp``: the holes inpainted with the mean of the valid heights within
  ``inpaint_radius`` (normalised convolution; nearest valid height where none is in reach);
- ``z_smooth``: the mean of ``z_inp`` within ``smooth_radius``;
- slope: ``acos(n_z)`` of the least-squares plane through ``z_inp`` within ``normal_radius``;
- roughness: ``|z_inp - z_smooth|``;
- ``trav = 0.5 (1 - roughness / 0.1) + 0.5 (1 - slope / 0.5)`` (Quad-SDK: / 0.4, see
  ``slope_scale``), clipped at 0, times the hole
  mask and an edge band (vertices within ``edge_radius`` of a vertex whose 3 x 3
  neighbourhood spans more than ``edge_height``: step edges and the rims of holes), which
  it multiplies by ``edge_factor`` (0), clipped at 1.

Maps are cached by the heightfield's sha256 and the config, so a terrain shared by many
trials in one process is processed once.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from sim.exceptions import ConfigError
from sim.terrain import FloatArray, Heightfield

BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class TraversabilityConfig:
    """Filter radii and scales of the traversability map (Quad-SDK values by default)."""

    inpaint_radius: float = 0.4
    """Radius of the hole inpainting [m]."""
    smooth_radius: float = 0.2
    """Radius of the mean filter giving z_smooth [m]."""
    normal_radius: float = 0.15
    """Radius of the plane fit giving the surface normals [m]."""
    roughness_scale: float = 0.1
    """Roughness at which the roughness half of trav reaches 0 [m]."""
    slope_scale: float = 0.5
    """Slope at which the slope half of trav reaches 0 [rad]. Quad-SDK's filter uses 0.4;
    with the mask at 0.5 that rejects every cell of a clean ramp steeper than 0.4 rad (22.9
    deg), while this low level walks ramps up to about 26 deg (raibert 3/3 at 25.5 deg, 0/3
    at 27 deg, validation seeds 500-502). At 0.4 the planner fell on 3/3 seeds at 24 and
    25.5 deg (slopes 0.8 / 0.85 of a 0-30 deg axis), at 0.5 it walked 3/3 at 21, 24 and 25.5
    deg. 0.5 rad (28.6 deg) is the measured limit of the stack, rounded up."""
    roughness_weight: float = 0.5
    """Weight of the roughness term (the slope term gets 1 - weight)."""
    hole_depth: float = 0.2
    """A vertex this far below the local maximum is a hole [m]. Above the highest stair rise
    of the terrain families (0.18 m) so that stair treads stay valid, below their gap and
    trench depth (0.3 m)."""
    hole_radius: float = 0.25
    """Radius of the local maximum of the hole test [m]; must exceed half the widest hole."""
    edge_height: float = 0.05
    """Height span among a vertex and its 8 neighbours that makes it a step vertex [m]. A
    25 deg ramp spans 0.037 m over two 0.04 m cells, a step is as steep as the grid allows."""
    edge_radius: float = 0.0
    """Width of the edge band beyond the step vertices [m]. 0: the band is the step vertices
    themselves (the last vertex before a vertical step on either side), so a foothold keeps
    one cell (0.04 m) from the top of a wall. One more cell (0.04) made the invalid strip of a
    0.2 m trench 0.36 m wide, wider than the hind legs can straddle within their hip-torque
    limit: 1/10 gaps trials at difficulty 0.5 succeeded instead of 10/10."""
    edge_factor: float = 0.0
    """Traversability multiplier inside the edge band."""

    def __post_init__(self) -> None:
        for name in (
            "inpaint_radius",
            "smooth_radius",
            "normal_radius",
            "roughness_scale",
            "slope_scale",
            "hole_depth",
            "hole_radius",
            "edge_height",
        ):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"TraversabilityConfig.{name} must be > 0")
        if not 0.0 <= self.roughness_weight <= 1.0 or not 0.0 <= self.edge_factor <= 1.0:
            raise ConfigError("TraversabilityConfig weights must lie in [0, 1]")
        if self.edge_radius < 0.0:
            raise ConfigError("TraversabilityConfig.edge_radius must be >= 0")


@dataclass(frozen=True, eq=False)
class TraversabilityMap:
    """Layers of the map on the heightfield's vertex grid, each (ny, nx), read-only."""

    trav: FloatArray
    """Traversability in [0, 1]."""
    z_inp: FloatArray
    """Heights with the holes inpainted [m]."""
    z_smooth: FloatArray
    """Smoothed z_inp [m]."""
    slope: FloatArray
    """Surface slope [rad]."""
    roughness: FloatArray
    """|z_inp - z_smooth| [m]."""
    hole: BoolArray
    """Hole vertices."""
    edge: BoolArray
    """Vertices of the edge band."""
    resolution: float
    """Vertex spacing [m]."""
    origin: tuple[float, float]
    """World (x, y) of vertex [0, 0] [m]."""

    @property
    def shape(self) -> tuple[int, int]:
        ny, nx = self.trav.shape
        return int(ny), int(nx)

    def index(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest vertex (column i along x, row j along y) of world (x, y); not clipped."""
        i = np.rint((np.asarray(x) - self.origin[0]) / self.resolution).astype(np.intp)
        j = np.rint((np.asarray(y) - self.origin[1]) / self.resolution).astype(np.intp)
        return i, j

    def _lookup(self, layer: np.ndarray, x, y, outside: float) -> np.ndarray:
        i, j = self.index(x, y)
        ny, nx = self.shape
        inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
        vals = layer[np.clip(j, 0, ny - 1), np.clip(i, 0, nx - 1)]
        return np.where(inside, vals, outside)

    def traversability(self, x, y) -> np.ndarray:
        """trav at the nearest vertex of world (x, y); 0 outside the grid."""
        return self._lookup(self.trav, x, y, 0.0)

    def inpainted_height(self, x, y) -> np.ndarray:
        """z_inp at the nearest vertex of world (x, y) (edge value outside the grid) [m]."""
        ny, nx = self.shape
        if isinstance(x, float) and isinstance(y, float):  # one point (also np.float64)
            u, v = (x - self.origin[0]) / self.resolution, (y - self.origin[1]) / self.resolution
            if math.isfinite(u) and math.isfinite(v):  # round: rint's half-to-even, as an int
                iu, jv = round(u), round(v)
                return self.z_inp[min(max(jv, 0), ny - 1), min(max(iu, 0), nx - 1)]
        i, j = self.index(x, y)
        return self.z_inp[np.clip(j, 0, ny - 1), np.clip(i, 0, nx - 1)]

    def padded_trav(self, pad: int) -> FloatArray:
        """trav with ``pad`` zero vertices added on every side (for unchecked gathers)."""
        return np.pad(self.trav, pad, mode="constant", constant_values=0.0)


def disk(radius_cells: float) -> BoolArray:
    """Boolean disk footprint of radius ``radius_cells`` (centre included), odd side."""
    r = int(np.floor(radius_cells + 1e-9))
    d = np.arange(-r, r + 1)
    return (d[None, :] ** 2 + d[:, None] ** 2) <= radius_cells**2 + 1e-9


def _mean_filter(z: FloatArray, footprint: BoolArray) -> FloatArray:
    w = footprint.astype(np.float64)
    return ndimage.correlate(z, w / w.sum(), mode="nearest")


def compute_traversability(
    terrain: Heightfield, cfg: TraversabilityConfig = TraversabilityConfig()
) -> TraversabilityMap:
    """Build the map of ``terrain`` (uncached; see :func:`traversability_map`)."""
    z = np.asarray(terrain.heights, dtype=np.float64)
    res = float(terrain.resolution)

    local_max = ndimage.maximum_filter(z, footprint=disk(cfg.hole_radius / res), mode="nearest")
    hole = z < local_max - cfg.hole_depth

    # Inpaint: mean of the valid heights within inpaint_radius, nearest valid beyond.
    valid = (~hole).astype(np.float64)
    w = disk(cfg.inpaint_radius / res).astype(np.float64)
    num = ndimage.correlate(z * valid, w, mode="nearest")
    den = ndimage.correlate(valid, w, mode="nearest")
    z_inp = z.copy()
    reach = hole & (den > 1e-9)
    z_inp[reach] = num[reach] / den[reach]
    far = hole & ~reach
    if far.any() and valid.any():
        _, (jj, ii) = ndimage.distance_transform_edt(hole, return_indices=True)
        z_inp[far] = z[jj[far], ii[far]]

    z_smooth = _mean_filter(z_inp, disk(cfg.smooth_radius / res))

    # Least-squares plane through the disk: slope = sum(dx z) / sum(dx^2) per axis.
    fp = disk(cfg.normal_radius / res)
    r = fp.shape[0] // 2
    d = np.arange(-r, r + 1) * res
    kx = np.where(fp, np.broadcast_to(d[None, :], fp.shape), 0.0)
    ky = np.where(fp, np.broadcast_to(d[:, None], fp.shape), 0.0)
    gx = ndimage.correlate(z_inp, kx / np.sum(kx**2), mode="nearest")
    gy = ndimage.correlate(z_inp, ky / np.sum(ky**2), mode="nearest")
    slope = np.arctan(np.hypot(gx, gy))  # = acos(n_z), n = (-gx, -gy, 1) / |.|

    roughness = np.abs(z_inp - z_smooth)
    wr = cfg.roughness_weight
    trav = wr * (1.0 - roughness / cfg.roughness_scale) + (1.0 - wr) * (
        1.0 - slope / cfg.slope_scale
    )
    trav = np.maximum(trav, 0.0) * (~hole)

    span = ndimage.maximum_filter(z, size=3, mode="nearest") - ndimage.minimum_filter(
        z, size=3, mode="nearest"
    )
    edge = span > cfg.edge_height
    if cfg.edge_radius > 0.0:
        edge = ndimage.binary_dilation(edge, structure=disk(cfg.edge_radius / res))
    trav = np.where(edge, trav * cfg.edge_factor, trav)
    trav = np.minimum(trav, 1.0)

    layers = dict(
        trav=trav, z_inp=z_inp, z_smooth=z_smooth, slope=slope, roughness=roughness, hole=hole,
        edge=edge,
    )  # fmt: skip
    for arr in layers.values():
        arr.setflags(write=False)
    return TraversabilityMap(**layers, resolution=res, origin=terrain.origin)


_CACHE: OrderedDict[tuple[str, TraversabilityConfig], TraversabilityMap] = OrderedDict()
_CACHE_SIZE = 8


def traversability_map(
    terrain: Heightfield, cfg: TraversabilityConfig = TraversabilityConfig()
) -> TraversabilityMap:
    """Map of ``terrain``, cached by (terrain sha256, cfg); at most 8 maps are kept."""
    key = (terrain.sha256(), cfg)
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit
    tmap = compute_traversability(terrain, cfg)
    _CACHE[key] = tmap
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return tmap


__all__ = [
    "TraversabilityConfig",
    "TraversabilityMap",
    "compute_traversability",
    "disk",
    "traversability_map",
]
