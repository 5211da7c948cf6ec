"""Per-trial stability and planner observers: support margins, COP, ZMP, residuals, guards, slip.

Definitions (seed 002, FT-Net; REFERENCE.md §5), all in the horizontal (xy) plane:

- Support polygon: convex hull of the feet in MEASURED contact. Evaluated only in stance
  phases, i.e. ticks with at least two feet in contact; with two feet it is a segment.
  Sampling starts once the robot has landed from its spawn pose (all four feet in contact,
  or the end of the stand phase), so the drop onto the ground is not scored.
- Signed distance of a point to the polygon: distance to its boundary, > 0 inside, < 0
  outside. For a segment every point is "outside" (0 on the segment itself).
- margin_*: signed distance of the COM ground projection; cop_margin_min: of the COP, the
  vertical-force-weighted mean of the contact points; zmp_margin_min: of the ZMP computed
  from the finite-differenced total momentum (see `zmp`).
- support_edge_min: shortest edge of the polygon (the segment length with two feet);
  support_area_ratio_min: polygon area / nominal four-foot area, over 3–4-foot phases.
- foot_slip_m: horizontal displacement of each foot summed over ticks where it is in
  contact both before and after.

Stability is evaluated every `MetricsConfig.every` ticks; momentum is read one tick before
each evaluation so the ZMP uses a one-tick (2 ms) finite difference, which makes it the COP
of the contact impulse of that step (checked in tests).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

if TYPE_CHECKING:
    from bench.trial import TrialContext
    from planners.base import FootholdPlan
    from sim.state import Command, RobotState

GRAVITY = 9.81
"""[m/s^2]."""


@dataclass(frozen=True)
class MetricsConfig:
    """How the suite's observers sample a trial."""

    every: int = 5
    """Ticks between stability evaluations (5 × 2 ms = 100 Hz)."""
    min_force: float = 1.0
    """Vertical contact force below which a foot carries no load for the COP [N]."""


# -- planar geometry -------------------------------------------------------------------------
def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (m, 2) of a few points (n, 2) (Andrew's monotone chain).

    Collinear and duplicate points are dropped, so a degenerate set gives 1 or 2 vertices.
    """
    pts = sorted({(float(x), float(y)) for x, y in points})
    if len(pts) <= 2:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-12:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-12:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    denom = float(ab @ ab)
    t = 0.0 if denom < 1e-18 else min(1.0, max(0.0, float((p - a) @ ab) / denom))
    return float(np.hypot(*(p - (a + t * ab))))


def signed_distance(point: np.ndarray, hull: np.ndarray) -> float:
    """Signed distance [m] of `point` (2,) to the convex polygon `hull` (m, 2), CCW.

    > 0 inside (distance to the nearest edge), < 0 outside; a segment or a point has no
    inside, so the result is minus the distance to it.
    """
    m = len(hull)
    if m == 0:
        return float("nan")
    if m == 1:
        return -float(np.hypot(*(point - hull[0])))
    if m == 2:
        return -_segment_distance(point, hull[0], hull[1])
    nxt = np.roll(hull, -1, axis=0)
    edges = nxt - hull
    rel = point[None, :] - hull
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    d_line = (edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]) / lengths
    if np.all(d_line >= 0.0):
        return float(d_line.min())
    return -min(_segment_distance(point, hull[i], nxt[i]) for i in range(m))


def polygon_area(hull: np.ndarray) -> float:
    """Area [m^2] of a CCW polygon (0 for fewer than three vertices)."""
    if len(hull) < 3:
        return 0.0
    x, y = hull[:, 0], hull[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def shortest_edge(hull: np.ndarray) -> float:
    """Shortest edge [m] of a polygon; a segment's length; NaN for a point."""
    if len(hull) < 2:
        return float("nan")
    if len(hull) == 2:
        return float(np.hypot(*(hull[1] - hull[0])))
    e = np.roll(hull, -1, axis=0) - hull
    return float(np.hypot(e[:, 0], e[:, 1]).min())


def cop(foot_pos: np.ndarray, foot_force: np.ndarray, min_force: float = 1.0) -> np.ndarray:
    """Centre of pressure (2,): contact points weighted by their vertical force (NaN if none)."""
    fz = foot_force[:, 2]
    w = np.where(fz > min_force, fz, 0.0)
    total = float(w.sum())
    if total <= 0.0:
        return np.full(2, np.nan)
    return (w @ foot_pos[:, 0:2]) / total


def zmp(
    com: np.ndarray,
    p_dot: np.ndarray,
    l_dot: np.ndarray,
    mass: float,
    ground_z: float,
    g: float = GRAVITY,
) -> np.ndarray:
    """Zero-moment point (2,) on the plane z = ground_z.

    `p_dot`: rate of total linear momentum [N]; `l_dot`: rate of angular momentum about the
    COM [N m], world frame. With L_O = L_c + c × P about a ground point this is REFERENCE
    §5's p_x = (M g x − L̇_y)/(M g + Ṗ_z), p_y = (M g y + L̇_x)/(M g + Ṗ_z); nothing moving
    gives the COM projection (the static check).
    """
    h = float(com[2]) - ground_z
    fz = mass * g + float(p_dot[2])
    if fz <= 1e-9:
        return np.full(2, np.nan)
    x = com[0] - (l_dot[1] + h * p_dot[0]) / fz
    y = com[1] + (l_dot[0] - h * p_dot[1]) / fz
    return np.array([x, y])


def _stat(values: list[float], how: str) -> float:
    if not values:
        return float("nan")
    a = np.asarray(values)
    if how == "min":
        return float(a.min())
    if how == "mean":
        return float(a.mean())
    return float(np.percentile(a, 5))


# -- observers -------------------------------------------------------------------------------
class StabilityObserver:
    """Support-polygon, COP and ZMP margins, support geometry and foot slip of one trial."""

    def __init__(self, cfg: MetricsConfig = MetricsConfig()) -> None:
        self.cfg = cfg

    def start(self, ctx: TrialContext, state: RobotState) -> None:
        world = ctx.world
        self._model, self._data = world.model, world.data
        self._body = world.index.base_body
        self._mass = float(world.model.body_subtreemass[self._body])
        self._radius = float(ctx.stack.foot_radius)
        self._dt = world.dt
        self._nominal_area = polygon_area(convex_hull(ctx.stack.hips_body[:, 0:2]))
        self._k = 0
        self._prev_momentum: tuple[np.ndarray, np.ndarray] | None = None
        self._margin: list[float] = []
        self._edge: list[float] = []
        self._area: list[float] = []
        self._cop: list[float] = []
        self._zmp: list[float] = []
        self._slip = 0.0
        self._prev_feet = state.foot_pos[:, 0:2].copy()
        self._prev_contact = state.foot_contact.copy()
        self._settled = False
        self._stand_time = float(ctx.stack.cfg.stand_time)

    def _momentum(self) -> tuple[np.ndarray, np.ndarray]:
        mujoco.mj_subtreeVel(self._model, self._data)
        d, b = self._data, self._body
        return self._mass * d.subtree_linvel[b].copy(), d.subtree_angmom[b].copy()

    def on_step(
        self,
        ctx: TrialContext,
        state: RobotState,
        cmd: Command,
        plan: FootholdPlan,
        tau: np.ndarray,
    ) -> None:
        feet = state.foot_pos[:, 0:2]
        contact = state.foot_contact
        if not self._settled:
            self._settled = bool(contact.all()) or state.t >= self._stand_time
            if not self._settled:
                self._prev_feet = feet.copy()
                self._prev_contact = contact.copy()
                return
        k, every = self._k, self.cfg.every
        self._k = k + 1
        both = contact & self._prev_contact
        if both.any():
            d = feet[both] - self._prev_feet[both]
            self._slip += float(np.sqrt((d * d).sum(axis=1)).sum())
        self._prev_feet = feet.copy()
        self._prev_contact = contact.copy()
        if (k + 1) % every == 0:
            self._prev_momentum = self._momentum()
            return
        if k % every != 0:
            return
        prev, self._prev_momentum = self._prev_momentum, None
        n = int(contact.sum())
        if n < 2:
            return
        hull = convex_hull(feet[contact])
        com = state.com
        self._margin.append(signed_distance(com[0:2], hull))
        self._edge.append(shortest_edge(hull))
        if n >= 3:
            self._area.append(polygon_area(hull) / self._nominal_area)
        c = cop(state.foot_pos[contact], state.foot_force[contact], self.cfg.min_force)
        if np.all(np.isfinite(c)):
            self._cop.append(signed_distance(c, hull))
        if prev is not None:
            p1, l1 = self._momentum()
            ground = float(state.foot_pos[contact, 2].mean()) - self._radius
            z = zmp(com, (p1 - prev[0]) / self._dt, (l1 - prev[1]) / self._dt, self._mass, ground)
            if np.all(np.isfinite(z)):
                self._zmp.append(signed_distance(z, hull))

    def summary(self, ctx: TrialContext, state: RobotState) -> dict[str, Any]:
        return {
            "margin_min": _stat(self._margin, "min"),
            "margin_mean": _stat(self._margin, "mean"),
            "margin_p05": _stat(self._margin, "p05"),
            "support_edge_min": _stat(self._edge, "min"),
            "support_area_ratio_min": _stat(self._area, "min"),
            "cop_margin_min": _stat(self._cop, "min"),
            "zmp_margin_min": _stat(self._zmp, "min"),
            "stability_samples": len(self._margin),
            "foot_slip_m": self._slip,
        }


class PlanMetrics:
    """Residual magnitude and guard counters of the planner, once per new plan."""

    def start(self, ctx: TrialContext, state: RobotState) -> None:
        self._last: object = None
        self._norms: list[float] = []
        self._counters: dict[str, int] = {}

    def on_step(self, ctx, state, cmd, plan, tau) -> None:
        if plan is self._last:
            return
        self._last = plan
        r = np.asarray(plan.residual, dtype=float).ravel()
        self._norms.append(float(np.sqrt(r @ r)))
        for key, value in plan.counters.items():
            self._counters[key] = self._counters.get(key, 0) + int(value)

    def summary(self, ctx: TrialContext, state: RobotState) -> dict[str, Any]:
        c = self._counters
        return {
            "residual_norm_mean": float(np.mean(self._norms)) if self._norms else 0.0,
            "residual_norm_max": max(self._norms) if self._norms else 0.0,
            "guard_clamps": c.get("guard_clamps", 0),
            "guard_scalings": c.get("guard_scalings", 0),
            "planner_counters": json.dumps(dict(sorted(c.items())), separators=(",", ":")),
        }


def suite_observers(cfg: MetricsConfig = MetricsConfig()) -> list[Any]:
    """The observers every benchmark trial runs with, beside bench.trial's CoreMetrics."""
    return [StabilityObserver(cfg), PlanMetrics()]


__all__ = [
    "MetricsConfig",
    "PlanMetrics",
    "StabilityObserver",
    "convex_hull",
    "cop",
    "polygon_area",
    "shortest_edge",
    "signed_distance",
    "suite_observers",
    "zmp",
]
