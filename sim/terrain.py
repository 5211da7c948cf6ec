"""Heightfield terrain: the one surface that MuJoCo collides with and planners query.

A :class:`Heightfield` holds vertex heights on a regular grid. Its query methods
(:meth:`Heightfield.height`, :meth:`Heightfield.patch`, :meth:`Heightfield.normal`) return
exactly the piecewise-planar surface MuJoCo builds from an ``mjHField``: every grid cell is
split into two triangles along the diagonal from its (x min, y min) vertex to its
(x max, y max) vertex, and heights are interpolated linearly on the triangle (not
bilinearly). :meth:`Heightfield.add_to_spec` adds the field to an ``MjSpec`` so that the two
agree to float32 precision (checked with ``mj_ray`` in ``tests/sim/test_terrain.py``).

Terrain families (flat, rough, slopes, stairs, stones, gaps) live in
:mod:`sim.terrain_families`.
"""

from __future__ import annotations

import functools
import hashlib
import math
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import overload

import mujoco
import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from sim import native as sim_native
from sim.exceptions import ConfigError

FloatArray = NDArray[np.float64]

_FLAT_EPS = 1e-6
"""size[2] given to MuJoCo for a field whose heights are all equal, in [m] (must be > 0)."""


def _validate_heights(heights: ArrayLike, resolution: float) -> FloatArray:
    """Return ``heights`` as a C-contiguous float64 copy or raise :class:`ConfigError`."""
    arr = np.array(heights, dtype=np.float64, copy=True, order="C")
    if arr.ndim != 2 or arr.shape[0] < 2 or arr.shape[1] < 2:
        raise ConfigError(f"heights must be a 2-D array of at least 2x2, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError("heights must be finite (no NaN or inf)")
    if not (math.isfinite(resolution) and resolution > 0.0):
        raise ConfigError(f"resolution must be a finite number > 0 [m], got {resolution}")
    return arr


@functools.lru_cache(maxsize=16)
def _offsets(half_size: float, n: int) -> FloatArray:
    """np.linspace(-half_size, half_size, n) (0 for n = 1), made once per size: a patch's
    grid offsets along its axes."""
    s = np.linspace(-half_size, half_size, n) if n > 1 else np.zeros(1)
    s.setflags(write=False)
    return s


@dataclass(frozen=True, eq=False)
class Heightfield:
    """Terrain heights on a regular grid of vertices.

    Compare two fields with :meth:`sha256`; ``==`` is identity.
    """

    heights: FloatArray
    """Vertex heights in [m], shape (ny, nx): rows along y, columns along x. Read-only."""
    resolution: float
    """Vertex spacing in [m], the same along x and y."""
    origin: tuple[float, float]
    """World (x, y) in [m] of vertex ``heights[0, 0]`` (the x min, y min corner)."""

    def __post_init__(self) -> None:
        arr = _validate_heights(self.heights, float(self.resolution))
        arr.setflags(write=False)
        ox, oy = (float(v) for v in self.origin)
        if not (math.isfinite(ox) and math.isfinite(oy)):
            raise ConfigError(f"origin must be finite, got {self.origin}")
        object.__setattr__(self, "heights", arr)
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "origin", (ox, oy))

    # ------------------------------------------------------------------ geometry
    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx): number of vertices along y and x."""
        ny, nx = self.heights.shape
        return int(ny), int(nx)

    @property
    def size_x(self) -> float:
        """Extent along x in [m] (first to last vertex)."""
        return (self.shape[1] - 1) * self.resolution

    @property
    def size_y(self) -> float:
        """Extent along y in [m] (first to last vertex)."""
        return (self.shape[0] - 1) * self.resolution

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) in [m]."""
        ox, oy = self.origin
        return ox, ox + self.size_x, oy, oy + self.size_y

    def xs(self) -> FloatArray:
        """World x of every vertex column in [m], shape (nx,)."""
        return self.origin[0] + self.resolution * np.arange(self.shape[1], dtype=np.float64)

    def ys(self) -> FloatArray:
        """World y of every vertex row in [m], shape (ny,)."""
        return self.origin[1] + self.resolution * np.arange(self.shape[0], dtype=np.float64)

    def sha256(self) -> str:
        """Hex SHA-256 of the heights (little-endian float64), shape, resolution and origin."""
        h = hashlib.sha256()
        h.update(struct.pack("<2q", *self.shape))
        h.update(np.ascontiguousarray(self.heights, dtype="<f8").tobytes())
        h.update(struct.pack("<3d", self.resolution, *self.origin))
        return h.hexdigest()

    # ------------------------------------------------------------------ queries
    def _cells(
        self, x: ArrayLike, y: ArrayLike
    ) -> tuple[
        NDArray[np.intp], NDArray[np.intp], FloatArray, FloatArray, NDArray[np.bool_], FloatArray
    ]:
        """Cell indices (i along x, j along y), fractions, lower-triangle mask, outside mask.

        The last item is 2 x shape: 1.0 where x (row 0) or y (row 1) lies inside the grid, 0.0
        where it was clamped to the edge.
        """
        ny, nx = self.shape
        u = (np.asarray(x, dtype=np.float64) - self.origin[0]) / self.resolution
        v = (np.asarray(y, dtype=np.float64) - self.origin[1]) / self.resolution
        u, v = np.broadcast_arrays(u, v)
        uc = np.clip(u, 0.0, nx - 1.0)
        vc = np.clip(v, 0.0, ny - 1.0)
        i = np.minimum(uc.astype(np.intp), nx - 2)
        j = np.minimum(vc.astype(np.intp), ny - 2)
        fu = uc - i
        fv = vc - j
        inside = np.stack([(u == uc).astype(np.float64), (v == vc).astype(np.float64)])
        return i, j, fu, fv, fu >= fv, inside

    @overload
    def height(self, x: float, y: float) -> float: ...
    @overload
    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray: ...  # type: ignore[overload-overlap]
    def height(self, x: ArrayLike, y: ArrayLike) -> float | FloatArray:
        """Terrain height in [m] at world (x, y) in [m], on MuJoCo's triangles.

        Scalars in give a float out; arrays broadcast and give an array. Outside the grid the
        query point is clamped to the nearest edge.
        """
        if isinstance(x, float) and isinstance(y, float):  # also numpy float64 scalars
            return self.height_at(x, y)
        if (
            type(x) is np.ndarray
            and type(y) is np.ndarray
            and x.ndim >= 1
            and x.shape == y.shape
            and x.dtype == np.float64
            and y.dtype == np.float64
        ):  # the planners' footholds, the policy's patches: one compiled call, the same
            # arithmetic per point
            out = _height_points(
                self.heights, self.origin[0], self.origin[1], self.resolution, x.ravel(),
                y.ravel(),
            )  # fmt: skip
            return out if x.ndim == 1 else out.reshape(x.shape)
        if np.ndim(x) == 0 and np.ndim(y) == 0:
            return self.height_at(float(x), float(y))  # type: ignore[arg-type]
        ny, nx = self.shape
        res = self.resolution
        uc = np.clip((np.asarray(x, dtype=np.float64) - self.origin[0]) / res, 0.0, nx - 1.0)
        vc = np.clip((np.asarray(y, dtype=np.float64) - self.origin[1]) / res, 0.0, ny - 1.0)
        uc, vc = np.broadcast_arrays(uc, vc)
        i = np.minimum(uc.astype(np.intp), nx - 2)
        j = np.minimum(vc.astype(np.intp), ny - 2)
        fu = uc - i
        fv = vc - j
        lower = fu >= fv
        H = self.heights
        h00 = H[j, i]
        h11 = H[j + 1, i + 1]
        h01 = H[j, i + 1]  # x + 1
        h10 = H[j + 1, i]  # y + 1
        # lower triangle (00, 01, 11) where fu >= fv, upper triangle (00, 10, 11) otherwise
        return np.where(
            lower,
            h00 + (h01 - h00) * fu + (h11 - h01) * fv,
            h00 + (h10 - h00) * fv + (h11 - h10) * fu,
        )

    def height_xy(self, xy: np.ndarray) -> FloatArray:
        """:meth:`height` at each point of ``xy`` (n, 2) [m] (n,): one compiled call (sim.native's
        `height_xy`, height_at's arithmetic per point) when it is built."""
        module = sim_native.module()
        if module is not None:
            return module.height_xy(
                self.heights, self.origin[0], self.origin[1], self.resolution, xy
            )
        xy = np.asarray(xy, dtype=np.float64)
        return np.asarray(self.height(xy[:, 0].copy(), xy[:, 1].copy()), dtype=float)

    def height_at(self, x: float, y: float) -> float:
        """:meth:`height` at one point (x, y floats) [m]: one compiled call (sim.native's
        `height_at`, bit for bit the Python below) when it is built, else pure Python, a few
        µs instead of tens, the same arithmetic."""
        module = sim_native.module()
        if module is not None:
            return module.height_at(
                self.heights, self.origin[0], self.origin[1], self.resolution, x, y
            )
        ny, nx = self.heights.shape
        u = min(max((x - self.origin[0]) / self.resolution, 0.0), nx - 1.0)
        v = min(max((y - self.origin[1]) / self.resolution, 0.0), ny - 1.0)
        i = min(int(u), nx - 2)
        j = min(int(v), ny - 2)
        fu = u - i
        fv = v - j
        H = self.heights
        h00 = float(H[j, i])
        h11 = float(H[j + 1, i + 1])
        if fu >= fv:
            h01 = float(H[j, i + 1])
            return h00 + (h01 - h00) * fu + (h11 - h01) * fv
        h10 = float(H[j + 1, i])
        return h00 + (h10 - h00) * fv + (h11 - h10) * fu

    def gradient(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """(dh/dx, dh/dy) of the triangle under world (x, y), shape broadcast(x, y) + (2,).

        Zero along a direction in which the query point is clamped (outside the grid).
        """
        i, j, _, _, lower, inside = self._cells(x, y)
        H = self.heights
        h00 = H[j, i]
        h01 = H[j, i + 1]
        h10 = H[j + 1, i]
        h11 = H[j + 1, i + 1]
        gx = np.where(lower, h01 - h00, h11 - h10) * inside[0]
        gy = np.where(lower, h11 - h01, h10 - h00) * inside[1]
        return np.stack([gx, gy], axis=-1) / self.resolution

    def normal(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Unit upward normal of the triangle under world (x, y), shape broadcast(x, y) + (3,).

        On a triangle edge or vertex the triangle picked by :meth:`height` is used.
        """
        g = self.gradient(x, y)
        n = np.concatenate([-g, np.ones(g.shape[:-1] + (1,))], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def ground_at(self, x: float, y: float) -> tuple[float, float, float, float]:
        """(:meth:`normal`, :meth:`height`) at one point, in Python floats: the same triangle,
        clamping and arithmetic in the same order, ~3 µs instead of ~50 µs through numpy (the
        feasible-region observer asks it for every foot at 50 Hz)."""
        ny, nx = self.heights.shape
        res, (ox, oy) = self.resolution, self.origin
        u, v = (x - ox) / res, (y - oy) / res
        uc, vc = min(max(u, 0.0), nx - 1.0), min(max(v, 0.0), ny - 1.0)
        i, j = min(int(uc), nx - 2), min(int(vc), ny - 2)
        fu, fv = uc - i, vc - j
        h = self.heights
        h00, h11 = float(h[j, i]), float(h[j + 1, i + 1])
        if fu >= fv:
            h01 = float(h[j, i + 1])
            gx, gy = h01 - h00, h11 - h01
            z = h00 + (h01 - h00) * fu + (h11 - h01) * fv
        else:
            h10 = float(h[j + 1, i])
            gx, gy = h11 - h10, h10 - h00
            z = h00 + (h10 - h00) * fv + (h11 - h10) * fu
        gx, gy = gx * float(u == uc) / res, gy * float(v == vc) / res
        norm = math.sqrt(gx * gx + gy * gy + 1.0)
        return -gx / norm, -gy / norm, 1.0 / norm, z

    def patch(self, x: float, y: float, half_size: float, n: int, yaw: float = 0.0) -> FloatArray:
        """Heights in [m] on an n x n grid centred at world (x, y), rotated by yaw [rad].

        The grid spans [-half_size, half_size] [m] along its local x and y axes; local x points
        along yaw. Result rows run along local y and columns along local x, like ``heights``.
        With n odd, ``patch[n // 2, n // 2] == height(x, y)``.
        """
        if n < 1:
            raise ConfigError(f"patch needs n >= 1, got {n}")
        s = _offsets(float(half_size), n)
        c, sn = math.cos(yaw), math.sin(yaw)
        lx = s[None, :]
        ly = s[:, None]
        return self.height(x + c * lx - sn * ly, y + sn * lx + c * ly)

    def patches(self, xy: ArrayLike, half_size: float, n: int, yaw: float = 0.0) -> FloatArray:
        """`patch` around each point of ``xy`` (k, 2): (k, n, n), in one height query (the
        same arithmetic per point as k calls of `patch`)."""
        if n < 1:
            raise ConfigError(f"patch needs n >= 1, got {n}")
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        s = _offsets(float(half_size), n)
        c, sn = math.cos(yaw), math.sin(yaw)
        lx = s[None, :]
        ly = s[:, None]
        x, y = pts[:, 0, None, None], pts[:, 1, None, None]
        return self.height(x + c * lx - sn * ly, y + sn * lx + c * ly)

    # ------------------------------------------------------------------ MuJoCo
    def add_to_spec(
        self,
        spec: mujoco.MjSpec,
        name: str = "terrain",
        friction: tuple[float, float, float] = (0.8, 0.02, 0.01),
        bottom: float = 0.1,
    ) -> mujoco.MjsGeom:
        """Add this field to ``spec`` as an hfield asset and a static world geom, both ``name``.

        MuJoCo's surface then equals :meth:`height` (to float32 precision of its hfield data).
        MuJoCo puts hfield row 0 at y min and column 0 at x min, and rescales ``userdata`` to
        [0, 1] by (h - min) / (max - min) whatever we pass, so the geom sits at z = min height
        and ``size[2]`` is the height range.

        Args:
            spec: Model spec to extend.
            name: Name of the hfield asset and of the geom.
            friction: Geom friction (sliding, torsional, rolling).
            bottom: Thickness of the solid below the lowest vertex in [m].

        Returns:
            The added geom.
        """
        if not bottom > 0.0:
            raise ConfigError(f"bottom must be > 0 [m], got {bottom}")
        ny, nx = self.shape
        hmin = float(self.heights.min())
        span = float(self.heights.max()) - hmin
        if span > 1e-9:
            data = (self.heights - hmin) / span
        else:
            data = np.zeros_like(self.heights)
            span = _FLAT_EPS
        rx, ry = 0.5 * self.size_x, 0.5 * self.size_y
        spec.add_hfield(
            name=name,
            size=[rx, ry, span, bottom],
            nrow=ny,
            ncol=nx,
            userdata=data.ravel().tolist(),
        )
        return spec.worldbody.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_HFIELD,
            hfieldname=name,
            pos=[self.origin[0] + rx, self.origin[1] + ry, hmin],
            friction=list(friction),
            condim=3,
        )


def from_array(
    heights: ArrayLike,
    resolution: float,
    *,
    start_inset: float = 0.5,
    pad_half_size: float = 0.5,
    blend: float = 0.2,
) -> Heightfield:
    """Place a user's height array so the robot starts at world (0, 0) facing +x.

    The start point lies ``start_inset`` in from the -x edge, centred in y. Heights are shifted
    so the surface height at the start is 0, and a flat pad at 0 is made over
    ``|x|, |y| <= pad_half_size``, blended smoothly into the user terrain over ``blend``.

    Args:
        heights: Heights in [m], shape (ny, nx), rows along y and columns along x.
        resolution: Vertex spacing in [m].
        start_inset: Distance of the start point from the -x edge in [m].
        pad_half_size: Half size of the square flat pad around the start in [m].
        blend: Width of the smooth pad-to-terrain blend in [m].
    """
    arr = _validate_heights(heights, float(resolution))
    ny, nx = arr.shape
    if not 0.0 <= start_inset < (nx - 1) * resolution:
        raise ConfigError(
            f"start_inset {start_inset} m must lie inside the field (x size "
            f"{(nx - 1) * resolution} m)"
        )
    if pad_half_size < 0.0 or blend < 0.0:
        raise ConfigError("pad_half_size and blend must be >= 0 [m]")
    origin = (-float(start_inset), -0.5 * (ny - 1) * float(resolution))
    placed = Heightfield(arr, resolution, origin)
    h0 = placed.height(0.0, 0.0)
    dist = np.maximum(np.abs(placed.xs())[None, :], np.abs(placed.ys())[:, None]) - pad_half_size
    w = smoothstep(dist / blend) if blend > 0.0 else (dist > 0.0).astype(np.float64)
    return Heightfield(w * (arr - h0), resolution, origin)


def load_npy(path: str | Path, resolution: float, **kwargs: float) -> Heightfield:
    """:func:`from_array` on a ``.npy`` file; kwargs go to :func:`from_array`."""
    try:
        arr = np.load(Path(path), allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read height array {path}: {exc}") from exc
    return from_array(arr, resolution, **kwargs)


def smoothstep(t: ArrayLike) -> FloatArray:
    """3t^2 - 2t^3 of t clipped to [0, 1]: 0 below 0, 1 above 1, zero slope at both ends."""
    tc = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
    return tc * tc * (3.0 - 2.0 * tc)


@njit(cache=True, nogil=True)
def _height_points(H, ox, oy, res, x, y):  # pragma: no cover - compiled
    """:meth:`Heightfield.height` for 1-D float64 x, y: per point the operations of the
    numpy expression in its order (clip as max then min, truncation toward zero, the
    triangle's interpolation), so the same numbers bit for bit."""
    ny, nx = H.shape
    out = np.empty(x.shape[0])
    for k in range(x.shape[0]):
        u = min(max((x[k] - ox) / res, 0.0), nx - 1.0)
        v = min(max((y[k] - oy) / res, 0.0), ny - 1.0)
        if not (u == u and v == v):  # numpy's path fails on a NaN too (an index error)
            raise ValueError("Heightfield.height: a query point is NaN")
        i = min(int(u), nx - 2)
        j = min(int(v), ny - 2)
        fu = u - i
        fv = v - j
        h00 = H[j, i]
        h11 = H[j + 1, i + 1]
        if fu >= fv:
            h01 = H[j, i + 1]
            out[k] = h00 + (h01 - h00) * fu + (h11 - h01) * fv
        else:
            h10 = H[j + 1, i]
            out[k] = h00 + (h10 - h00) * fv + (h11 - h10) * fu
    return out
