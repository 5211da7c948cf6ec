"""Planar support geometry: convex hulls, signed distances, areas, COP and ZMP of points.

The one implementation the safety guards (planners.guards), the stability metrics
(bench.stability) and the training environment (policies.env) use.

Pure Python on lists of (x, y): for the 2-8 points of a support polygon this is several times
faster than numpy, which matters at 100 Hz inside a 500 Hz loop. The numpy-facing wrappers
(`convex_hull`, `signed_distance`, `support_geometry`, ...) are what tests and other modules
use.

Degenerate supports, one convention everywhere:

=========  ===================  ===========  ====================
vertices   signed distance      area         shortest edge
=========  ===================  ===========  ====================
0 (none)   NaN (no polygon)     0            NaN
1 (point)  −distance to it      0            NaN (no edge)
2 (seg.)   −distance to it      0            segment length
>= 3       > 0 in, < 0 out      polygon's    shortest hull edge
=========  ===================  ===========  ====================

Collinear and duplicate points are dropped from a hull, so three collinear feet are a
segment. A caller that needs a number for "no support" decides what NaN means to it (the
support guard scales the residual to 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRAVITY = 9.81
"""[m/s^2]."""

Point = tuple[float, float]


def _cross(o: Point, a: Point, b: Point) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _hull(points: list[Point]) -> list[Point]:
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts
    lower: list[Point] = []
    for p in pts:
        while len(lower) >= 2 and _cross(lower[-2], lower[-1], p) <= 1e-12:
            lower.pop()
        lower.append(p)
    upper: list[Point] = []
    for p in reversed(pts):
        while len(upper) >= 2 and _cross(upper[-2], upper[-1], p) <= 1e-12:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def _segment_distance(px: float, py: float, a: Point, b: Point) -> float:
    abx, aby = b[0] - a[0], b[1] - a[1]
    denom = abx * abx + aby * aby
    t = (
        0.0
        if denom < 1e-18
        else min(1.0, max(0.0, ((px - a[0]) * abx + (py - a[1]) * aby) / denom))
    )
    return math.hypot(px - a[0] - t * abx, py - a[1] - t * aby)


def _signed_distance(px: float, py: float, hull: list[Point]) -> float:
    m = len(hull)
    if m == 0:
        return float("nan")
    if m == 1:
        return -math.hypot(px - hull[0][0], py - hull[0][1])
    if m == 2:
        return -_segment_distance(px, py, hull[0], hull[1])
    inside = math.inf
    for i in range(m):
        a, b = hull[i], hull[(i + 1) % m]
        ex, ey = b[0] - a[0], b[1] - a[1]
        d = (ex * (py - a[1]) - ey * (px - a[0])) / math.hypot(ex, ey)
        if d < 0.0:
            return -min(_segment_distance(px, py, hull[j], hull[(j + 1) % m]) for j in range(m))
        inside = min(inside, d)
    return inside


def _area(hull: list[Point]) -> float:
    m = len(hull)
    if m < 3:
        return 0.0
    return 0.5 * sum(
        hull[i][0] * hull[(i + 1) % m][1] - hull[(i + 1) % m][0] * hull[i][1] for i in range(m)
    )


def _shortest_edge(hull: list[Point]) -> float:
    m = len(hull)
    if m < 2:
        return float("nan")
    if m == 2:
        return math.hypot(hull[1][0] - hull[0][0], hull[1][1] - hull[0][1])
    return min(
        math.hypot(hull[(i + 1) % m][0] - hull[i][0], hull[(i + 1) % m][1] - hull[i][1])
        for i in range(m)
    )


def _points(a) -> list[Point]:
    return [(float(p[0]), float(p[1])) for p in np.asarray(a, dtype=float).reshape(-1, 2)]


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (m, 2) of a few points (n, 2) (Andrew's monotone chain).

    Collinear and duplicate points are dropped, so a degenerate set gives 1 or 2 vertices.
    """
    return np.array(_hull(_points(points)), dtype=float).reshape(-1, 2)


def signed_distance(point: np.ndarray, hull: np.ndarray) -> float:
    """Signed distance [m] of `point` (2,) to the convex polygon `hull` (m, 2), CCW.

    > 0 inside (distance to the nearest edge), < 0 outside; a segment or a point has no
    inside, so the result is minus the distance to it.
    """
    return _signed_distance(float(point[0]), float(point[1]), _points(hull))


def polygon_area(hull: np.ndarray) -> float:
    """Area [m^2] of a CCW polygon (0 for fewer than three vertices)."""
    return _area(_points(hull))


def shortest_edge(hull: np.ndarray) -> float:
    """Shortest edge [m] of a polygon; a segment's length; NaN for a point or nothing."""
    return _shortest_edge(_points(hull))


@dataclass(frozen=True, slots=True)
class SupportGeometry:
    """Support polygon of the stance feet and the COM's place in it."""

    vertices: np.ndarray
    """(m, 2) convex hull, counter-clockwise (m = 0, 1 or 2: none, a point, a segment) [m]."""
    margin: float
    """Signed distance of the COM projection to the polygon: > 0 inside (distance to the
    nearest edge), < 0 outside (minus the distance to the polygon) [m]. For one or two
    feet, minus the distance to the point or segment; NaN for no feet."""
    area: float
    """Polygon area [m^2] (0 for fewer than 3 hull vertices)."""
    min_edge: float
    """Shortest hull edge [m] (a segment's length; NaN for a point or no feet)."""


def support_geometry(points_xy: np.ndarray, com_xy: np.ndarray) -> SupportGeometry:
    """Support polygon of ``points_xy`` (n, 2) and the signed margin of ``com_xy`` (2,) [m]."""
    hull = _hull(_points(points_xy))
    c = np.asarray(com_xy, dtype=float)
    return SupportGeometry(
        vertices=np.array(hull, dtype=float).reshape(-1, 2),
        margin=_signed_distance(float(c[0]), float(c[1]), hull),
        area=_area(hull),
        min_edge=_shortest_edge(hull),
    )


def support_margin(points_xy: np.ndarray, com_xy: np.ndarray) -> float:
    """Signed distance [m] of ``com_xy`` to the support polygon of ``points_xy`` (> 0 inside;
    for two points minus the distance to the segment; NaN for none). See SupportGeometry."""
    c = np.asarray(com_xy, dtype=float)
    return _signed_distance(float(c[0]), float(c[1]), _hull(_points(points_xy)))


def cop(foot_pos: np.ndarray, foot_force: np.ndarray, min_force: float = 1.0) -> np.ndarray:
    """Centre of pressure (2,): contact points weighted by their vertical force (NaN if none)."""
    fz = foot_force[:, 2]
    w = np.where(fz > min_force, fz, 0.0)
    total = float(w.sum())
    if total <= 0.0:
        return np.full(2, np.nan)
    return (w @ foot_pos[:, 0:2]) / total


def _zmp(
    cx: float, cy: float, cz: float, p_dot, l_dot, mass: float, ground_z: float, g: float
) -> tuple[float, float] | None:
    fz = mass * g + p_dot[2]
    if not fz > 1e-9:
        return None
    h = cz - ground_z
    x = cx - (l_dot[1] + h * p_dot[0]) / fz
    y = cy + (l_dot[0] - h * p_dot[1]) / fz
    return (x, y) if math.isfinite(x) and math.isfinite(y) else None


def zmp(
    com: np.ndarray,
    p_dot: np.ndarray,
    l_dot: np.ndarray,
    mass: float,
    ground_z: float,
    g: float = GRAVITY,
) -> np.ndarray:
    """Zero-moment point (2,) on the plane z = ground_z (NaN when the robot is in free fall).

    `p_dot`: rate of total linear momentum [N]; `l_dot`: rate of angular momentum about the
    COM [N m], world frame. With L_O = L_c + c × P about a ground point this is REFERENCE
    §5's p_x = (M g x − L̇_y)/(M g + Ṗ_z), p_y = (M g y + L̇_x)/(M g + Ṗ_z); nothing moving
    gives the COM projection (the static check).
    """
    c = [float(v) for v in com]
    z = _zmp(
        c[0],
        c[1],
        c[2],
        [float(v) for v in p_dot],
        [float(v) for v in l_dot],
        float(mass),
        float(ground_z),
        float(g),
    )
    return np.full(2, np.nan) if z is None else np.array(z)


__all__ = [
    "GRAVITY",
    "Point",
    "SupportGeometry",
    "convex_hull",
    "cop",
    "polygon_area",
    "shortest_edge",
    "signed_distance",
    "support_geometry",
    "support_margin",
    "zmp",
]
