"""Feasible region (Orsolino et al., T-RO 2020): static balance under friction and torque limits.

For the current feet and joint configuration, a COM ground projection c is statically feasible
when contact forces f_i exist with

- Σ f_i = (0, 0, m g)                            (forces balance gravity),
- Σ (p_i − o) × f_i = (c − o) × (0, 0, m g)      (moments balance, about any point o),
- |f_i · t_ik| ≤ μ_i f_i · n_i, k = 1, 2         (friction pyramid, MuJoCo's pyramidal cone),
- |τ_i| ≤ τ_max,i with τ_i = −J_iᵀ f_i           (joint torques of leg i within their limits),

J_i the linear Jacobian of contact point i with respect to that leg's three joints (the
configuration is held fixed, as in Orsolino et al.). The constraints are linear in (f, c), so
feasibility is a linear programme (`scipy.optimize.linprog`, HiGHS), and so are:

- `region_extent`: how far the region reaches from a point along each direction (one LP per
  direction, maximising the step: exact, where a bisection on feasibility would need ~15);
- `feasible_margin`: the signed distance of c to the region's boundary in the norm whose unit
  ball is the regular polygon with `directions` vertices (8: an octagon, within 8 % of the
  Euclidean distance on both sides). Inside: the largest r such that c + r·u_k is feasible for
  every vertex u_k (one LP with a force set per vertex; the region is convex, so the polygon
  is then inside it). Outside: minus the smallest Σλ_k with c + Σ λ_k u_k feasible, λ ≥ 0.

The observer checks feasibility every `FeasibleConfig.every` ticks (50 Hz) and the margin at
every `margin_every`-th check (10 Hz); feet not in contact are projected vertically
onto the ground, as FT-Net does (seed 002, §III-A-2), so a trot's two stance feet do not make
every check infeasible; a fault's lost torque enters through the joint limits
(`sim.faults.FaultInjector.capacity`: a joint with zero torque carries no moment, a locked
one any). An LP that fails numerically is counted, not raised.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
import quadprog
from scipy.optimize import linprog

if TYPE_CHECKING:
    from bench.trial import TrialContext
    from planners.base import FootholdPlan
    from sim.state import Command, RobotState

GRAVITY = 9.81
"""[m/s^2]."""
R_MAX = 2.0
"""Upper bound of an extent or margin [m] (keeps the LPs bounded)."""


@dataclass(frozen=True)
class StaticProblem:
    """Contacts of one static-balance question, world frame."""

    points: np.ndarray
    """Contact points (k, 3) [m]."""
    normals: np.ndarray
    """Unit ground normals (k, 3)."""
    mu: np.ndarray
    """Friction coefficients (k,)."""
    jacobians: np.ndarray
    """Linear Jacobian of each contact point w.r.t. its leg's joints (k, 3, 3) [m/rad]."""
    torque_limits: np.ndarray
    """|τ| bound of those joints (k, 3) [N m]; inf: unbounded."""
    weight: float
    """m g [N]."""


@dataclass(frozen=True)
class FeasibleCheck:
    """Result of one check at one COM position."""

    feasible: bool
    margin: float
    """Signed polygonal-norm distance to the region's boundary [m] (> 0 inside); NaN when an
    LP failed."""
    ok: bool = True
    """False when an LP ended neither optimal nor infeasible (a numerical failure)."""


def _tangents(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents orthogonal to the unit normal n and to each other."""
    x, y, z = (float(v) for v in n)
    if abs(x) < 0.9:  # n × e_x
        t1 = np.array([0.0, z, -y])
    else:  # n × e_y
        t1 = np.array([-z, 0.0, x])
    t1 /= np.linalg.norm(t1)
    a, b, c = t1
    return t1, np.array([y * c - z * b, z * a - x * c, x * b - y * a])


_EYE_ROWS = np.eye(3)


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def _blocks(
    p: StaticProblem, origin: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A_eq (6, 3k), A_ub (m, 3k), b_ub (m,), moment_of_c (6, 2)) for one force set f.

    Equalities: A_eq f + moment_of_c (c − origin) = (0, 0, m g, 0, 0, 0).
    Rows of A_ub per contact: its four pyramid edges, then ± each joint column with a finite
    torque limit (the same rows, in the same order, as a row-by-row build).
    """
    k = len(p.points)
    n3 = 3 * k
    a_eq = np.zeros((6, n3))
    o = np.array([origin[0], origin[1], 0.0])
    rows = np.zeros((k, 10, n3))
    bounds = np.zeros((k, 10))
    limits = np.asarray(p.torque_limits, dtype=float).reshape(k, 3)
    for i in range(k):
        s = slice(3 * i, 3 * i + 3)
        a_eq[0:3, s] = _EYE_ROWS
        a_eq[3:6, s] = _skew(p.points[i] - o)
        n = p.normals[i]
        t1, t2 = _tangents(n)
        mn = p.mu[i] * n
        block = rows[i]
        block[0, s] = t1 - mn
        block[1, s] = -t1 - mn
        block[2, s] = t2 - mn
        block[3, s] = -t2 - mn
        jt = p.jacobians[i].T
        block[4:10:2, s] = jt
        block[5:10:2, s] = -jt
        bounds[i, 4:10:2] = limits[i]
        bounds[i, 5:10:2] = limits[i]
    keep = np.ones((k, 10), dtype=bool)
    finite = np.isfinite(limits)
    keep[:, 4:10:2] = finite
    keep[:, 5:10:2] = finite
    w = p.weight
    moment_of_c = np.zeros((6, 2))
    moment_of_c[3, 1] = -w
    moment_of_c[4, 0] = w
    return a_eq, rows[keep].reshape(-1, n3), bounds[keep], moment_of_c


def _rhs(p: StaticProblem) -> np.ndarray:
    return np.array([0.0, 0.0, p.weight, 0.0, 0.0, 0.0])


def _bounds(n_free: int, n_bounded: int, upper: float = R_MAX) -> np.ndarray:
    """Bounds of n_free free variables then n_bounded in [0, upper] (an array: linprog
    validates it faster than a list of tuples)."""
    b = np.empty((n_free + n_bounded, 2))
    b[:n_free] = (-np.inf, np.inf)
    b[n_free:] = (0.0, upper)
    return b


def _solve(c, a_ub, b_ub, a_eq, b_eq, bounds):
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")
    return res.status, res


def is_feasible(p: StaticProblem, com_xy: np.ndarray) -> bool | None:
    """Whether a static force distribution exists with the COM over `com_xy` (None: failed).

    Solved as the smallest-norm force set min ½|f|² under the same constraints (a strictly
    convex QP, feasible exactly when the LP is) with quadprog: ~30× cheaper than linprog on
    these 12-variable problems, so the check can run at 50 Hz. `is_feasible_lp` is the LP.
    """
    com_xy = np.asarray(com_xy, dtype=float)
    a_eq, a_ub, b_ub, mc = _blocks(p, com_xy)
    n = a_eq.shape[1]
    scale = 1.0 / p.weight  # forces in units of the weight: a well-conditioned QP
    c = np.vstack([a_eq, -a_ub]).T
    b = np.concatenate([_rhs(p) * scale, -b_ub * scale])
    try:
        quadprog.solve_qp(np.eye(n), np.zeros(n), c, b, 6)
    except ValueError as exc:
        if "inconsistent" in str(exc):
            return False
        return None
    return True


def is_feasible_lp(p: StaticProblem, com_xy: np.ndarray) -> bool | None:
    """`is_feasible` by linear programming (HiGHS); None: the LP failed."""
    com_xy = np.asarray(com_xy, dtype=float)
    a_eq, a_ub, b_ub, _ = _blocks(p, com_xy)
    n = a_eq.shape[1]
    status, _ = _solve(np.zeros(n), a_ub, b_ub, a_eq, _rhs(p), _bounds(n, 0))
    return True if status == 0 else False if status == 2 else None


def directions(n: int) -> np.ndarray:
    """n unit vectors (n, 2), evenly spaced from +x."""
    a = 2.0 * np.pi * np.arange(n) / n
    return np.stack([np.cos(a), np.sin(a)], axis=1)


def region_extent(p: StaticProblem, centre_xy: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Largest s in [0, R_MAX] with centre + s·u feasible, per direction u (n, 2) -> (n,) [m];
    NaN where no s ≥ 0 is feasible (the centre is outside) or the LP failed."""
    centre_xy = np.asarray(centre_xy, dtype=float)
    a_eq, a_ub, b_ub, mc = _blocks(p, centre_xy)
    nf = a_eq.shape[1]
    out = np.full(len(dirs), np.nan)
    a_ub_s = np.hstack([a_ub, np.zeros((len(a_ub), 1))])
    cost = np.zeros(nf + 1)
    cost[-1] = -1.0
    bounds = _bounds(nf, 1)
    for i, u in enumerate(np.asarray(dirs, dtype=float)):
        a_eq_s = np.hstack([a_eq, (mc @ u)[:, None]])
        status, res = _solve(cost, a_ub_s, b_ub, a_eq_s, _rhs(p), bounds)
        if status == 0:
            out[i] = float(res.x[-1])
    return out


def _outside_distance(p: StaticProblem, com_xy: np.ndarray, dirs: np.ndarray):
    """(status, min Σλ) with com + Σ λ_k u_k feasible, λ ≥ 0."""
    a_eq, a_ub, b_ub, mc = _blocks(p, com_xy)
    nf, nd = a_eq.shape[1], len(dirs)
    a_eq_l = np.hstack([a_eq, mc @ dirs.T])
    a_ub_l = np.hstack([a_ub, np.zeros((len(a_ub), nd))])
    cost = np.concatenate([np.zeros(nf), np.ones(nd)])
    bounds = _bounds(nf, nd)
    status, res = _solve(cost, a_ub_l, b_ub, a_eq_l, _rhs(p), bounds)
    return status, (float(res.fun) if status == 0 else np.nan)


def _inside_radius(p: StaticProblem, com_xy: np.ndarray, dirs: np.ndarray):
    """(status, largest r with com + r u_k feasible for every k): one force set per vertex."""
    a_eq, a_ub, b_ub, mc = _blocks(p, com_xy)
    nf, nd = a_eq.shape[1], len(dirs)
    n = nd * nf + 1
    eq = np.zeros((6 * nd, n))
    ub = np.zeros((len(a_ub) * nd, n))
    for k, u in enumerate(dirs):
        eq[6 * k : 6 * k + 6, nf * k : nf * (k + 1)] = a_eq
        eq[6 * k : 6 * k + 6, -1] = mc @ u
        ub[len(a_ub) * k : len(a_ub) * (k + 1), nf * k : nf * (k + 1)] = a_ub
    cost = np.zeros(n)
    cost[-1] = -1.0
    bounds = _bounds(n - 1, 1)
    status, res = _solve(cost, ub, np.tile(b_ub, nd), eq, np.tile(_rhs(p), nd), bounds)
    return status, (float(res.x[-1]) if status == 0 else np.nan)


def feasible_margin(p: StaticProblem, com_xy: np.ndarray, n_dirs: int = 8) -> FeasibleCheck:
    """Feasibility of `com_xy` and its signed distance to the region's boundary (module doc)."""
    com_xy = np.asarray(com_xy, dtype=float)
    dirs = directions(n_dirs)
    # r = 0 is admissible exactly when com itself is feasible: one LP decides and measures
    status, r = _inside_radius(p, com_xy, dirs)
    if status == 0:
        return FeasibleCheck(True, r)
    if status != 2:
        return FeasibleCheck(False, float("nan"), ok=False)
    status, dist = _outside_distance(p, com_xy, dirs)
    if status == 2:  # nowhere within R_MAX: no static solution at all
        return FeasibleCheck(False, -R_MAX)
    if status != 0:
        return FeasibleCheck(False, float("nan"), ok=False)
    return FeasibleCheck(dist <= 1e-9, -dist)


# -- from a robot state ----------------------------------------------------------------------
class ProblemBuilder:
    """Builds the StaticProblem of a robot state: contact points, normals, Jacobians, limits."""

    def __init__(self, robot, terrain, foot_radius: float, mass: float) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.terrain = terrain
        self.radius = float(foot_radius)
        self.weight = float(mass) * GRAVITY
        self.limits = robot.torque_limits().reshape(4, 3)
        self.cols = np.asarray(robot.v_idx).reshape(4, 3)

    def build(
        self,
        state: RobotState,
        legs: np.ndarray,
        mu: np.ndarray,
        capacity: np.ndarray,
        project_swing: bool = True,
    ) -> StaticProblem:
        """`legs`: which legs (4,) bool take part; feet out of contact are projected onto the
        ground when `project_swing`, else left out. `mu` (4,), `capacity` (12,) multipliers of
        the torque limits."""
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, state.q_pin)
        pin.updateFramePlacements(m, d)
        feet = np.asarray(state.foot_pos)
        use = [i for i in range(4) if legs[i] and (project_swing or state.foot_contact[i])]
        xs, ys = feet[use, 0], feet[use, 1]
        normals = np.atleast_2d(self.terrain.normal(xs, ys))
        ground = np.atleast_1d(self.terrain.height(xs, ys))
        points = np.empty((len(use), 3))
        jac = np.empty((len(use), 3, 3))
        for row, i in enumerate(use):
            frame = self.robot.foot_frames[i]
            origin = d.oMf[frame].translation
            if state.foot_contact[i]:
                points[row] = origin - self.radius * normals[row]
            else:
                points[row] = (xs[row], ys[row], ground[row])
            j6 = pin.getFrameJacobian(m, d, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            cols = self.cols[i]
            jac[row] = j6[0:3, cols] - _skew(points[row] - origin) @ j6[3:6, cols]
        cap = np.asarray(capacity, dtype=float).reshape(4, 3)[use]
        with np.errstate(invalid="ignore"):
            limits = np.where(np.isinf(cap), np.inf, self.limits[use] * cap)
        return StaticProblem(
            points=points,
            normals=normals,
            mu=np.asarray(mu, dtype=float)[use],
            jacobians=jac,
            torque_limits=limits,
            weight=self.weight,
        )


@dataclass(frozen=True)
class FeasibleConfig:
    """How often and how the feasible region is checked during a trial."""

    every: int = 10
    """Ticks between feasibility checks (10 × 2 ms = 50 Hz); 0 disables the observer."""
    margin_every: int = 5
    """Checks between two margin evaluations (a margin costs ~2.4× a feasibility LP); 1: all."""
    directions: int = 8
    """Vertices of the polygonal norm of the margin."""
    project_swing: bool = True
    """Project feet out of contact onto the ground (FT-Net); False: stance feet only."""


class FeasibleRegionObserver:
    """Checks the COM against the feasible region every `cfg.every` ticks once landed."""

    def __init__(self, cfg: FeasibleConfig = FeasibleConfig()) -> None:
        self.cfg = cfg

    def start(self, ctx: TrialContext, state: RobotState) -> None:
        world = ctx.world
        mass = float(world.model.body_subtreemass[world.index.base_body])
        self._builder = ProblemBuilder(world.robot, world.terrain, ctx.stack.foot_radius, mass)
        self._faults = ctx.extras.get("faults")
        self._mu0 = float(world.cfg.contact.friction[0])
        self._stand_time = float(ctx.stack.cfg.stand_time)
        self._settled = False
        self._k = 0
        self._checks = 0
        self.times: list[float] = []
        self.feasible: list[bool] = []
        self.margin_times: list[float] = []
        self.margins: list[float] = []
        self.first_infeasible = float("nan")
        self.failures = 0

    def on_step(
        self,
        ctx: TrialContext,
        state: RobotState,
        cmd: Command,
        plan: FootholdPlan,
        tau: np.ndarray,
    ) -> None:
        k = self._k
        self._k = k + 1
        if self.cfg.every <= 0 or k % self.cfg.every:
            return
        if not self._settled:
            if not (state.foot_contact.all() or state.t >= self._stand_time):
                return
            self._settled = True
        if not self.cfg.project_swing and state.foot_contact.sum() < 1:
            return
        feet = state.foot_pos
        if self._faults is not None:
            mu = self._faults.friction_at(feet[:, 0], feet[:, 1], self._mu0)
            capacity = self._faults.capacity()
        else:
            mu, capacity = np.full(4, self._mu0), np.ones(12)
        problem = self._builder.build(
            state, np.ones(4, dtype=bool), mu, capacity, self.cfg.project_swing
        )
        with_margin = self._checks % max(1, self.cfg.margin_every) == 0
        self._checks += 1
        if with_margin:
            check = feasible_margin(problem, state.com[0:2], self.cfg.directions)
            ok, feasible = check.ok, check.feasible
        else:
            result = is_feasible(problem, state.com[0:2])
            ok, feasible = result is not None, bool(result)
        if not ok:
            self.failures += 1
            return
        self.times.append(state.t)
        self.feasible.append(feasible)
        if not feasible and not np.isfinite(self.first_infeasible):
            self.first_infeasible = float(state.t)
        if with_margin:
            self.margin_times.append(state.t)
            self.margins.append(check.margin)

    def summary(self, ctx: TrialContext, state: RobotState) -> dict[str, Any]:
        n, nm = len(self.feasible), len(self.margins)
        ctx.extras.setdefault("trace", {}).update(
            feasible_t=np.asarray(self.times, dtype=np.float32),
            feasible=np.asarray(self.feasible, dtype=bool),
            feasible_margin_t=np.asarray(self.margin_times, dtype=np.float32),
            feasible_margin=np.asarray(self.margins, dtype=np.float32),
        )
        return {
            "feasible_checks": n,
            "feasible_fraction": float(np.mean(self.feasible)) if n else float("nan"),
            "feasible_margin_min": float(np.min(self.margins)) if nm else float("nan"),
            "feasible_margin_mean": float(np.mean(self.margins)) if nm else float("nan"),
            "feasible_lp_fail": self.failures,
            "feasible_first_fail_s": self.first_infeasible,
        }


__all__ = [
    "FeasibleCheck",
    "FeasibleConfig",
    "FeasibleRegionObserver",
    "ProblemBuilder",
    "StaticProblem",
    "directions",
    "feasible_margin",
    "is_feasible",
    "is_feasible_lp",
    "region_extent",
]
