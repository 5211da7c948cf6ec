"""Per-trial stability and planner observers: support margins, COP, ZMP, residuals, guards, slip.

Definitions (seed 002, FT-Net; REFERENCE.md §5), all in the horizontal (xy) plane:

- Support polygon: convex hull of the feet in MEASURED contact. Evaluated only in stance
  phases, i.e. samples with at least two feet in contact; with two feet it is a segment.
  Sampling starts once the robot has landed from its spawn pose (all four feet in contact,
  or the end of the stand phase), so the drop onto the ground is not scored.
- Signed distance of a point to the polygon: distance to its boundary, > 0 inside, < 0
  outside. For a segment every point is "outside" (0 on the segment itself).
- margin_*: signed distance of the COM ground projection; cop_margin_min: of the COP, the
  vertical-force-weighted mean of the contact points; zmp_margin_min: of the ZMP computed
  from the finite-differenced total momentum (see `zmp`).
- support_edge_min: shortest edge of the polygon (the segment length with two feet);
  support_area_ratio_min: polygon area / nominal four-foot area, over 3–4-foot phases.
- foot_slip_m: horizontal displacement of each foot between consecutive samples at which it
  is in contact, summed.

Everything is sampled every `MetricsConfig.every` ticks (pure-Python geometry on the 2-4
stance feet keeps the cost to ~1-2 % of a trial); momentum is read one tick before each
sample so the ZMP uses a one-tick (2 ms) finite difference, which makes it the COP of the
contact impulse of that step (checked in tests).

Traces: every `MetricsConfig.trace_every` ticks the observer also keeps the time, the three
margins and the COM / COP / ZMP ground points (NaN where undefined); with `trace_dir` set,
`TraceSaver` writes them, with the feasible-region checks (bench.feasible) and the fault
onsets, to TRACE_DIR/<trial_id>.npz (float32, ~10 kB for 12 s) for the report's fault traces.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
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
    feasible_every: int = 50
    """Ticks between feasible-region checks (bench.feasible; 50 × 2 ms = 0.1 s); 0: none."""
    trace_every: int = 25
    """Ticks between the points of a margin trace (25 × 2 ms = 50 ms)."""
    trace_dir: str | None = None
    """Directory to write each trial's traces to (<trial_id>.npz); None: keep none."""


# -- planar geometry -------------------------------------------------------------------------
# Pure Python on lists of (x, y): for the 2-4 points of a support polygon this is several
# times faster than numpy, which matters at 100 Hz inside a 500 Hz loop.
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
    """Shortest edge [m] of a polygon; a segment's length; NaN for a point."""
    return _shortest_edge(_points(hull))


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
        self._nominal_area = _area(_hull(_points(ctx.stack.hips_body[:, 0:2])))
        self._stand_time = float(ctx.stack.cfg.stand_time)
        self._settled = False
        self._k = 0
        self._prev_momentum: tuple[list[float], list[float]] | None = None
        self._prev_feet: list[list[float]] | None = None
        self._prev_contact: list[bool] = [False] * 4
        self._margin: list[float] = []
        self._edge: list[float] = []
        self._area: list[float] = []
        self._cop: list[float] = []
        self._zmp: list[float] = []
        self._slip = 0.0
        self._stride = max(1, self.cfg.trace_every // max(1, self.cfg.every))
        self._samples = 0
        self.trace: list[tuple[float, ...]] = []
        """(t, margin, cop margin, zmp margin, com x, y, cop x, y, zmp x, y) per trace point."""

    def _momentum(self) -> tuple[list[float], list[float]]:
        mujoco.mj_subtreeVel(self._model, self._data)
        d, b, m = self._data, self._body, self._mass
        v = d.subtree_linvel[b].tolist()
        return [m * v[0], m * v[1], m * v[2]], d.subtree_angmom[b].tolist()

    def on_step(
        self,
        ctx: TrialContext,
        state: RobotState,
        cmd: Command,
        plan: FootholdPlan,
        tau: np.ndarray,
    ) -> None:
        k, every = self._k, self.cfg.every
        self._k = k + 1
        phase = k % every
        if phase == every - 1 and self._settled:
            self._prev_momentum = self._momentum()
            return
        if phase != 0:
            return
        contact = state.foot_contact.tolist()
        if not self._settled:
            if not (all(contact) or state.t >= self._stand_time):
                return
            self._settled = True
        feet = state.foot_pos.tolist()
        prev_feet, prev_contact = self._prev_feet, self._prev_contact
        if prev_feet is not None:
            for i in range(4):
                if contact[i] and prev_contact[i]:
                    self._slip += math.hypot(
                        feet[i][0] - prev_feet[i][0], feet[i][1] - prev_feet[i][1]
                    )
        self._prev_feet, self._prev_contact = feet, contact
        prev, self._prev_momentum = self._prev_momentum, None
        record = self._samples % self._stride == 0
        self._samples += 1
        stance = [i for i in range(4) if contact[i]]
        cx, cy, cz = state.com.tolist()
        if len(stance) < 2:
            if record:
                self.trace.append((state.t, *([math.nan] * 3), cx, cy, *([math.nan] * 4)))
            return
        nan = math.nan
        margin = cop_margin = zmp_margin = px = py = zx = zy = nan
        hull = _hull([(feet[i][0], feet[i][1]) for i in stance])
        margin = _signed_distance(cx, cy, hull)
        self._margin.append(margin)
        self._edge.append(_shortest_edge(hull))
        if len(stance) >= 3:
            self._area.append(_area(hull) / self._nominal_area)
        forces = state.foot_force.tolist()
        w = [forces[i][2] if forces[i][2] > self.cfg.min_force else 0.0 for i in stance]
        total = sum(w)
        if total > 0.0:
            px = sum(wi * feet[i][0] for wi, i in zip(w, stance, strict=True)) / total
            py = sum(wi * feet[i][1] for wi, i in zip(w, stance, strict=True)) / total
            cop_margin = _signed_distance(px, py, hull)
            self._cop.append(cop_margin)
        if prev is not None:
            p1, l1 = self._momentum()
            inv = 1.0 / self._dt
            p_dot = [(a - b) * inv for a, b in zip(p1, prev[0], strict=True)]
            l_dot = [(a - b) * inv for a, b in zip(l1, prev[1], strict=True)]
            ground = sum(feet[i][2] for i in stance) / len(stance) - self._radius
            z = _zmp(cx, cy, cz, p_dot, l_dot, self._mass, ground, GRAVITY)
            if z is not None:
                zx, zy = z
                zmp_margin = _signed_distance(zx, zy, hull)
                self._zmp.append(zmp_margin)
        if record:
            self.trace.append((state.t, margin, cop_margin, zmp_margin, cx, cy, px, py, zx, zy))

    def summary(self, ctx: TrialContext, state: RobotState) -> dict[str, Any]:
        tr = np.asarray(self.trace, dtype=np.float32).reshape(-1, 10)
        ctx.extras.setdefault("trace", {}).update(
            t=tr[:, 0],
            margin=tr[:, 1],
            cop_margin=tr[:, 2],
            zmp_margin=tr[:, 3],
            com_xy=tr[:, 4:6],
            cop_xy=tr[:, 6:8],
            zmp_xy=tr[:, 8:10],
        )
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


class TraceSaver:
    """Writes the traces the other observers left in ctx.extras["trace"] to
    DIR/<trial_id>.npz, with the fault onsets; run it last. Adds no columns."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)

    def start(self, ctx: TrialContext, state: RobotState) -> None:
        pass

    def on_step(self, ctx, state, cmd, plan, tau) -> None:
        pass

    def summary(self, ctx: TrialContext, state: RobotState) -> dict[str, Any]:
        if not self.directory.parent.is_dir():  # the results directory is gone (moved)
            return {}
        arrays = dict(ctx.extras.get("trace", {}))
        faults = ctx.extras.get("faults")
        onsets = dict(faults.onsets) if faults is not None else {}
        arrays["fault_names"] = np.asarray(list(onsets), dtype=str)
        arrays["fault_onsets"] = np.asarray(list(onsets.values()), dtype=np.float32)
        arrays["t_end"] = np.float32(state.t)
        self.directory.mkdir(exist_ok=True)
        path = self.directory / f"{ctx.spec.trial_id}.npz"
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, **arrays)
        tmp.replace(path)
        return {}


def suite_observers(cfg: MetricsConfig = MetricsConfig()) -> list[Any]:
    """The observers every benchmark trial runs with, beside bench.trial's CoreMetrics."""
    from bench.feasible import FeasibleConfig, FeasibleRegionObserver

    obs: list[Any] = [
        StabilityObserver(cfg),
        FeasibleRegionObserver(FeasibleConfig(every=cfg.feasible_every)),
        PlanMetrics(),
    ]
    if cfg.trace_dir is not None:
        obs.append(TraceSaver(cfg.trace_dir))
    return obs


__all__ = [
    "MetricsConfig",
    "PlanMetrics",
    "StabilityObserver",
    "TraceSaver",
    "convex_hull",
    "cop",
    "polygon_area",
    "shortest_edge",
    "signed_distance",
    "suite_observers",
    "zmp",
]
