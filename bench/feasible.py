"""Feasible region (Orsolino et al., T-RO 2020): static balance under friction and torque limits.

For the current feet and joint configuration, a COM ground projection c is statically feasible
when contact forces f_i exist with

- Σ f_i = (0, 0, m g)                            (forces balance gravity),
- Σ (p_i − o) × f_i = (c − o) × (0, 0, m g)      (moments balance, about any point o),
- |f_i · t_ik| ≤ μ_i f_i · n_i, k = 1, 2         (friction pyramid, MuJoCo's pyramidal cone),
- |τ_i| ≤ τ_max,i with τ_i = −J_iᵀ f_i           (joint torques of leg i within their limits),

J_i the linear Jacobian of contact point i with respect to that leg's three joints (the
configuration is held fixed, as in Orsolino et al.). The constraints are linear in (f, c), so
feasibility is a linear programme, and so are:

- `region_extent`: how far the region reaches from a point along each direction (one LP per
  direction, maximising the step: exact, where a bisection on feasibility would need ~15);
- `feasible_margin`: the signed distance of c to the region's boundary in the norm whose unit
  ball is the regular polygon with `directions` vertices (8: an octagon, within 8 % of the
  Euclidean distance on both sides). Inside: the largest r such that c + r·u_k is feasible for
  every vertex u_k (the region is convex, so the polygon is then inside it). Outside: minus
  the smallest Σλ_k with c + Σ λ_k u_k feasible, λ ≥ 0.

The inside radius decomposes: as one LP it has a force set per vertex sharing only r, so
r* = min_k r_k with r_k the `region_extent` along u_k (c feasible and the region convex, the
steps s ≥ 0 with c + s·u_k feasible are the interval [0, r_k]). And c is feasible exactly when
every ray LP is: were c outside, a line through c would leave the region strictly on one
side, and one of n ≥ 3 evenly spaced rays points away from it. So `feasible_margin` solves the
n small ray LPs (13 variables with 4 feet), stopping at the first infeasible one; a COM it
finds outside goes to the QP check (`is_feasible`) and then the λ LP. The LPs are solved by
DAQP (`bench.lp`: ~11 µs each, against ~3 ms for HiGHS on the joint LP of 97 variables),
whose answers are accepted only with a KKT certificate, else re-solved by HiGHS; nothing is
warm-started, so a result depends only on its problem. `feasible_margin_lp` and
`region_extent_lp` are the joint LPs by `scipy.optimize.linprog` (HiGHS), the reference the
tests compare with (margins equal to ~1e-15 m on trial states).

The observer checks feasibility every `FeasibleConfig.every` ticks (50 Hz) and the margin at
every `margin_every`-th check (10 Hz); feet not in contact are projected vertically
onto the ground, as FT-Net does (seed 002, §III-A-2), so a trot's two stance feet do not make
every check infeasible; a fault's lost torque enters through the joint limits
(`sim.faults.FaultInjector.capacity`: a joint with zero torque carries no moment, a locked
one any). An LP that fails numerically is counted, not raised.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from bench import lp
from bench.lp import R_MAX
from sim.terrain import Heightfield

if TYPE_CHECKING:
    from bench.trial import TrialContext
    from planners.base import FootholdPlan
    from sim.state import Command, RobotState

GRAVITY = 9.81
"""[m/s^2]."""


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


def is_feasible(p: StaticProblem, com_xy: np.ndarray) -> bool | None:
    """Whether a static force distribution exists with the COM over `com_xy` (None: failed).

    Solved as the smallest-norm force set min ½|f|² under the same constraints (a strictly
    convex QP, feasible exactly when the LP is) with quadprog: ~30× cheaper than linprog on
    these 12-variable problems, so the check can run at 50 Hz. `is_feasible_lp` is the LP.
    """
    return lp.min_norm_feasible(p, np.asarray(com_xy, dtype=float))


def is_feasible_lp(p: StaticProblem, com_xy: np.ndarray) -> bool | None:
    """`is_feasible` by linear programming (HiGHS); None: the LP failed."""
    status = lp.feasible_reference(p, np.asarray(com_xy, dtype=float))
    return True if status == 0 else False if status == 2 else None


def directions(n: int) -> np.ndarray:
    """n unit vectors (n, 2), evenly spaced from +x."""
    return _directions(n).copy()


@functools.cache
def _directions(n: int) -> np.ndarray:
    a = 2.0 * np.pi * np.arange(n) / n
    return np.stack([np.cos(a), np.sin(a)], axis=1)


def region_extent(p: StaticProblem, centre_xy: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Largest s in [0, R_MAX] with centre + s·u feasible, per direction u (n, 2) -> (n,) [m];
    NaN where no s ≥ 0 is feasible (the ray misses the region) or the LP failed."""
    centre_xy = np.asarray(centre_xy, dtype=float)
    status, r = lp.ray_extents(p, centre_xy, np.asarray(dirs, dtype=float), False)
    return np.where(status == lp.OPTIMAL, r, np.nan)


def feasible_margin(p: StaticProblem, com_xy: np.ndarray, n_dirs: int = 8) -> FeasibleCheck:
    """Feasibility of `com_xy` and its signed distance to the region's boundary (module doc:
    the ray LPs; a COM outside by them and by the QP check gets the λ LP, where the QP
    disagrees `feasible_margin_lp` decides)."""
    com_xy = np.asarray(com_xy, dtype=float)
    dirs = _directions(n_dirs)
    status, r = lp.ray_extents(p, com_xy, dirs, True)
    if np.all(status == lp.OPTIMAL):
        return FeasibleCheck(True, float(np.min(r)))
    if not np.any(status == lp.INFEASIBLE):
        return FeasibleCheck(False, float("nan"), ok=False)
    if is_feasible(p, com_xy) is not False:  # the QP disagrees: the reference decides
        return feasible_margin_lp(p, com_xy, n_dirs)
    return _outside_check(*lp.outside_distance(p, com_xy, dirs))


def _outside_check(status: int, dist: float) -> FeasibleCheck:
    if status == lp.INFEASIBLE:  # nowhere within R_MAX: no static solution at all
        return FeasibleCheck(False, -R_MAX)
    if status != lp.OPTIMAL:
        return FeasibleCheck(False, float("nan"), ok=False)
    return FeasibleCheck(dist <= 1e-9, -dist)


def region_extent_lp(p: StaticProblem, centre_xy: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """`region_extent` by linprog (HiGHS), one LP per direction: the reference."""
    centre_xy = np.asarray(centre_xy, dtype=float)
    return lp.extent_reference(p, centre_xy, np.asarray(dirs, dtype=float))


def feasible_margin_lp(p: StaticProblem, com_xy: np.ndarray, n_dirs: int = 8) -> FeasibleCheck:
    """`feasible_margin` by the joint LPs (linprog, HiGHS): the reference, ~20× slower."""
    com_xy = np.asarray(com_xy, dtype=float)
    dirs = directions(n_dirs)
    # r = 0 is admissible exactly when com itself is feasible: one LP decides and measures
    status, r = lp.inside_reference(p, com_xy, dirs)
    if status == 0:
        return FeasibleCheck(True, r)
    if status != 2:
        return FeasibleCheck(False, float("nan"), ok=False)
    return _outside_check(*lp.outside_reference(p, com_xy, dirs))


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
        self.frames = [int(f) for f in robot.foot_frames]
        self._heightfield = isinstance(terrain, Heightfield)
        self._gathers: dict[tuple[int, ...], np.ndarray] = {}

    def _ground(self, feet: list[list[float]]) -> list[tuple[float, ...]]:
        """(normal, height) of the ground below each foot [(x, y, z), ...]."""
        if self._heightfield:
            return [self.terrain.ground_at(f[0], f[1]) for f in feet]
        xs, ys = [f[0] for f in feet], [f[1] for f in feet]
        normals, heights = self.terrain.normal(xs, ys), self.terrain.height(xs, ys)
        return [(*n, z) for n, z in zip(normals.tolist(), heights.tolist(), strict=True)]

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
        contact = state.foot_contact
        use = [i for i in range(4) if legs[i] and (project_swing or contact[i])]
        k = len(use)
        sel = slice(None) if k == 4 else use  # a slice: no gather in the common case
        feet = np.asarray(state.foot_pos)[sel].tolist()
        ground = self._ground(feet)
        points, radius = [], self.radius
        for (nx, ny, nz, z), (x, y, _), i in zip(ground, feet, use, strict=True):
            ox, oy, oz = d.oMf[self.frames[i]].translation.tolist()
            if contact[i]:
                px, py, pz = ox - radius * nx, oy - radius * ny, oz - radius * nz
            else:  # projected: on the ground below the foot
                px, py, pz = x, y, z
            points.append((px, py, pz))
        normals = np.array([g[0:3] for g in ground]).reshape(k, 3)
        at = np.array(points).reshape(k, 3)
        # d.J: the joints' spatial motion in the world frame at its origin, so a point p of
        # the leg moves with J_lin − [p]× J_ang (what getFrameJacobian + the shift gave)
        j6 = np.asarray(d.J).reshape(-1)[self._gather(use)].reshape(k, 2, 3, 3)
        jac = j6[:, 0] - lp.skew(at) @ j6[:, 1]
        cap = np.asarray(capacity, dtype=float).reshape(4, 3)[sel]
        limits = self.limits[sel] * cap
        locked = np.isinf(cap)
        if locked.any():  # a locked joint holds any torque, also where its limit is 0
            limits[locked] = np.inf
        return StaticProblem(
            points=at,
            normals=normals,
            mu=np.array(mu, dtype=float)[sel],
            jacobians=jac,
            torque_limits=limits,
            weight=self.weight,
        )

    def _gather(self, use: list[int]) -> np.ndarray:
        """Flat indices into data.J (6, nv) of each used leg's joint columns (k, 2, 3, 3):
        linear rows then angular rows (cached per set of legs)."""
        key = tuple(use)
        if key not in self._gathers:
            rows = np.arange(6).reshape(1, 2, 3, 1) * self.model.nv
            self._gathers[key] = (rows + self.cols[use][:, None, None, :]).reshape(-1)
        return self._gathers[key]


@dataclass(frozen=True)
class FeasibleConfig:
    """How often and how the feasible region is checked during a trial."""

    every: int = 10
    """Ticks between feasibility checks (10 × 2 ms = 50 Hz); 0 disables the observer."""
    margin_every: int = 5
    """Checks between two margin evaluations (a margin: 8 ray LPs, ~4x a check); 1: all."""
    directions: int = 8
    """Vertices of the polygonal norm of the margin."""
    project_swing: bool = True
    """Project feet out of contact onto the ground (FT-Net); False: stance feet only."""
    native: bool = True
    """Check in one compiled call (sim.native's `Feasible`, bit for bit the Python path) where
    it applies: the module built, a heightfield, swing feet projected, quadprog and daqp the
    releases it calls; anything it does not decide goes to the Python path."""


_ALL_LEGS = np.ones(4, dtype=bool)
_ALL_LEGS.setflags(write=False)

_NATIVE_DONE, _NATIVE_FAILED, _NATIVE_PYTHON = 0, 1, 2
"""sim.native's `Feasible.check` codes: its result, an LP failed, the Python path decides."""


def native_checker(builder: ProblemBuilder, n_dirs: int) -> Any | None:
    """sim.native's `Feasible` on `builder`'s model, data and terrain, or None where it does
    not apply (not built, not a heightfield, other quadprog / daqp releases)."""
    from importlib.metadata import version

    from controllers.hotqp import NATIVE_DAQP, daqp_defaults
    from controllers.mpc import NATIVE_QUADPROG
    from sim import native

    module = native.module()
    terrain = builder.terrain
    if module is None or not isinstance(terrain, Heightfield):
        return None
    if version("quadprog") != NATIVE_QUADPROG or version("daqp") != NATIVE_DAQP:
        return None
    import daqp
    import quadprog

    settings = daqp_defaults()
    settings["eps_prox"] = lp.EPS_PROX
    return module.Feasible(
        builder.model,
        builder.data,
        builder.frames,
        [int(c) for c in builder.cols.ravel()],
        builder.radius,
        builder.weight,
        np.ascontiguousarray(builder.limits, dtype=float).ravel(),
        np.ascontiguousarray(terrain.heights, dtype=float),
        float(terrain.resolution),
        float(terrain.origin[0]),
        float(terrain.origin[1]),
        _directions(n_dirs),
        lp.TOL,
        R_MAX,
        quadprog.__file__,
        daqp.__file__,
        settings,
    )


class FeasibleRegionObserver:
    """Checks the COM against the feasible region every `cfg.every` ticks once landed."""

    def __init__(self, cfg: FeasibleConfig = FeasibleConfig()) -> None:
        self.cfg = cfg

    def start(self, ctx: TrialContext, state: RobotState) -> None:
        world = ctx.world
        mass = float(world.model.body_subtreemass[world.index.base_body])
        self._builder = ProblemBuilder(world.robot, world.terrain, ctx.stack.foot_radius, mass)
        use_native = self.cfg.native and self.cfg.project_swing and self.cfg.every > 0
        self._native = native_checker(self._builder, self.cfg.directions) if use_native else None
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
        with_margin = self._checks % max(1, self.cfg.margin_every) == 0
        self._checks += 1
        ok, feasible, margin = self._check(state, mu, capacity, with_margin)
        if not ok:
            self.failures += 1
            return
        self.times.append(state.t)
        self.feasible.append(feasible)
        if not feasible and not np.isfinite(self.first_infeasible):
            self.first_infeasible = float(state.t)
        if with_margin:
            self.margin_times.append(state.t)
            self.margins.append(margin)

    def _check(
        self, state: RobotState, mu: np.ndarray, capacity: np.ndarray, with_margin: bool
    ) -> tuple[bool, bool, float]:
        """(ok, feasible, margin: NaN without `with_margin`) of the state's COM."""
        if self._native is not None:
            code, feasible, margin = self._native.check(
                state.q_pin, state.foot_pos, state.foot_contact, state.com, mu, capacity,
                with_margin,
            )  # fmt: skip
            if code != _NATIVE_PYTHON:
                return code == _NATIVE_DONE, feasible, margin
        problem = self._builder.build(state, _ALL_LEGS, mu, capacity, self.cfg.project_swing)
        if with_margin:
            check = feasible_margin(problem, state.com[0:2], self.cfg.directions)
            return check.ok, check.feasible, check.margin
        result = is_feasible(problem, state.com[0:2])
        return result is not None, bool(result), float("nan")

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
    "feasible_margin_lp",
    "is_feasible",
    "is_feasible_lp",
    "native_checker",
    "region_extent",
    "region_extent_lp",
]
