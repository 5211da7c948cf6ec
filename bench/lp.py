"""The linear programmes of bench.feasible: assembly, DAQP (certified), HiGHS as reference.

A `DenseLP` is min cᵀx subject to lower ≤ x[:n_bounded] ≤ upper (the bounded variables come
first) and row_lower ≤ A x ≤ row_upper, its first `n_eq` rows equalities. `solve` runs DAQP's
dual active-set method (`H = 0` with proximal regularisation: an exact LP solver, ~10 µs on
the 13-variable problems of bench.feasible, where HiGHS needs ~80 µs even warm-started, most
of it set-up) and accepts its answer only with a KKT certificate checked here: the point is
feasible, the multipliers make the Lagrangian stationary, have the sign of their bound and
vanish on inactive rows (`TOL`, in the LP's own, well-scaled units). An optimum so certified
is the LP's optimum value up to rounding, whichever vertex it is. Anything else (not
certified, or a DAQP status other than optimal or infeasible) is solved again by
`scipy.optimize.linprog` (HiGHS), the reference. DAQP keeps no state between calls: a result
depends only on its problem.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import daqp
import numpy as np
import quadprog
from scipy.optimize import linprog

if TYPE_CHECKING:
    from bench.feasible import StaticProblem

R_MAX = 2.0
"""Upper bound of an extent or margin [m] (keeps the LPs bounded)."""

OPTIMAL, FAILED, INFEASIBLE = 0, 1, 2
"""`solve` statuses (linprog's numbering: 0 optimal, 2 infeasible; 1 here: any failure)."""
TOL = 1e-9
"""Primal, dual and complementarity tolerance of the certificate."""
EPS_PROX = 0.1
"""DAQP's proximal weight for an LP (H = 0): positive forces the proximal iterations."""
_EQ, _INEQ = 5, 0  # DAQP constraint senses


@dataclass(frozen=True)
class DenseLP:
    """min cost·x, lower ≤ x[:nb] ≤ upper, row_lower ≤ a x ≤ row_upper (rows [:n_eq]: =)."""

    cost: np.ndarray
    a: np.ndarray
    row_lower: np.ndarray
    row_upper: np.ndarray
    n_eq: int
    lower: np.ndarray
    upper: np.ndarray


def daqp_form(lp: DenseLP) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """DAQP's (H = 0, bupper, blower, sense) of an LP, shared by LPs that differ in a only."""
    nb, n = len(lp.lower), len(lp.cost)
    sense = np.full(nb + len(lp.a), _INEQ, dtype=np.int32)
    sense[nb : nb + lp.n_eq] = _EQ
    upper = np.concatenate([lp.upper, lp.row_upper])
    lower = np.concatenate([lp.lower, lp.row_lower])
    return np.zeros((n, n)), upper, lower, sense


def certified(
    cost: np.ndarray,
    a_full: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    x: np.ndarray,
    lam: np.ndarray,
) -> np.ndarray:
    """KKT check of a batch (b,) of candidates -> (b,) bool. a_full (b, nb + m, n): each LP's
    bound rows (identity) then its rows, lower ≤ a_full x ≤ upper; x (b, n) and DAQP's
    multipliers lam (b, nb + m). An equality row needs no sign: it is active when feasible."""
    vals = (a_full @ x[:, :, None])[:, :, 0]
    ok = (vals >= lower - TOL) & (vals <= upper + TOL)
    ok &= (lam <= TOL) | (vals >= upper - TOL)
    ok &= (lam >= -TOL) | (vals <= lower + TOL)
    grad = (lam[:, None, :] @ a_full)[:, 0, :] + cost
    return ok.all(axis=1) & (np.abs(grad) <= TOL).all(axis=1)


def _full(lp: DenseLP) -> np.ndarray:
    """The matrix of bound rows then rows (nb + m, n)."""
    return np.vstack([np.eye(len(lp.lower), len(lp.cost)), lp.a])


def solve_reference(lp: DenseLP) -> tuple[int, np.ndarray]:
    """The LP by `scipy.optimize.linprog` (HiGHS): (linprog's status, x or NaNs)."""
    n, nb = len(lp.cost), len(lp.lower)
    bounds = np.empty((n, 2))
    bounds[:nb, 0], bounds[:nb, 1] = lp.lower, lp.upper
    bounds[nb:] = (-np.inf, np.inf)
    eq, ineq = lp.a[: lp.n_eq], lp.a[lp.n_eq :]
    lo, up = lp.row_lower[lp.n_eq :], lp.row_upper[lp.n_eq :]
    has_up, has_lo = np.isfinite(up), np.isfinite(lo)
    a_ub = np.vstack([ineq[has_up], -ineq[has_lo]])
    b_ub = np.concatenate([up[has_up], -lo[has_lo]])
    res = linprog(
        lp.cost, A_ub=a_ub, b_ub=b_ub, A_eq=eq, b_eq=lp.row_upper[: lp.n_eq], bounds=bounds
    )
    x = np.asarray(res.x, dtype=float) if res.status == 0 else np.full(n, np.nan)
    return int(res.status), x


def solve(lp: DenseLP) -> tuple[int, np.ndarray]:
    """(OPTIMAL, x) | (INFEASIBLE, NaNs) | (FAILED, NaNs): DAQP, certified, else HiGHS."""
    h, upper, lower, sense = daqp_form(lp)
    x, _, flag, info = daqp.solve(h, lp.cost, lp.a, upper, lower, sense, eps_prox=EPS_PROX)
    if (
        flag == 1
        and certified(lp.cost, _full(lp)[None], lower, upper, x[None], info["lam"][None])[0]
    ):
        return OPTIMAL, x
    if flag == -1:
        return INFEASIBLE, np.full(len(lp.cost), np.nan)
    status, x = solve_reference(lp)
    return (status if status in (OPTIMAL, INFEASIBLE) else FAILED), x


# -- the feasible region's LPs ---------------------------------------------------------------
def friction_edges(normals: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """Rows (k, 4, 3) of the friction pyramids: ±t1 − μn, ±t2 − μn, t1 ∥ n × e_x (n × e_y
    where |n_x| ≥ 0.9) and t2 = n × t1; in Python floats (~4× cheaper than numpy on 4 feet)."""
    rows: list[float] = []
    for (x, y, z), m in zip(normals.tolist(), mu.tolist(), strict=True):
        a, b, c = (0.0, z, -y) if abs(x) < 0.9 else (-z, 0.0, x)
        s = math.sqrt(a * a + b * b + c * c)
        a, b, c = a / s, b / s, c / s
        d, e, f = y * c - z * b, z * a - x * c, x * b - y * a
        mx, my, mz = m * x, m * y, m * z
        rows += (a - mx, b - my, c - mz, -a - mx, -b - my, -c - mz)
        rows += (d - mx, e - my, f - mz, -d - mx, -e - my, -f - mz)
    return np.array(rows).reshape(-1, 4, 3)


_SKEW = np.zeros((3, 3, 3))
_SKEW[0, 2, 1], _SKEW[0, 1, 2] = 1.0, -1.0
_SKEW[1, 0, 2], _SKEW[1, 2, 0] = 1.0, -1.0
_SKEW[2, 1, 0], _SKEW[2, 0, 1] = 1.0, -1.0
_SKEW_FLAT = _SKEW.reshape(3, 9)


def skew(r: np.ndarray) -> np.ndarray:
    """Cross-product matrices (k, 3, 3) of r (k, 3): skew(r)[i] @ v = r[i] × v."""
    return (r @ _SKEW_FLAT).reshape(-1, 3, 3)


_EQ_EYE = np.eye(3)[:, None, :]
_MOMENT_OF_C = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, -1.0], [1.0, 0.0], [0.0, 0.0]])


@functools.cache
def _diagonal(k: int) -> np.ndarray:
    """Flat indices into (k, 10, k, 3) of its diagonal blocks for the per-contact rows
    (k, 10, 3) concatenated as [4 edges, +J0, +J1, +J2, −J0, −J1, −J2], which the blocks
    hold interleaved: 4 edges, +J0, −J0, +J1, −J1, +J2, −J2."""
    row = np.array([0, 1, 2, 3, 4, 6, 8, 5, 7, 9])  # concatenated position -> row of block
    i = np.arange(k)[:, None, None]
    return (((i * 10 + row[None, :, None]) * k + i) * 3 + np.arange(3)[None, None, :]).ravel()


def blocks(
    p: StaticProblem, origin: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A_eq (6, 3k), A_ub (m, 3k), b_ub (m,), moment_of_c (6, 2)) for one force set f.

    Equalities: A_eq f + moment_of_c (c − origin) = (0, 0, m g, 0, 0, 0).
    Rows of A_ub per contact: its four pyramid edges, then ± each joint column with a finite
    torque limit (the order of a row-by-row build), assembled without a loop over contacts.
    """
    k = len(p.points)
    a_eq = np.empty((6, k, 3))
    a_eq[0:3] = _EQ_EYE
    a_eq[3:6] = skew(p.points - (origin[0], origin[1], 0.0)).transpose(1, 0, 2)
    jt = p.jacobians.transpose(0, 2, 1)
    local = np.concatenate([friction_edges(p.normals, p.mu), jt, -jt], axis=1)  # (k, 10, 3)
    rows = np.zeros((k, 10, k, 3))  # block diagonal; local rows in the order 4 edges, ±J
    rows.reshape(-1)[_diagonal(k)] = local.reshape(-1)
    limits = np.asarray(p.torque_limits, dtype=float).reshape(k, 3)
    bounds = np.zeros((k, 10))
    bounds[:, 4:10:2] = bounds[:, 5:10:2] = limits
    a_ub, b_ub = rows.reshape(10 * k, 3 * k), bounds.reshape(10 * k)
    finite = np.isfinite(limits)
    if not finite.all():
        keep = np.ones((k, 10), dtype=bool)
        keep[:, 4:10:2] = keep[:, 5:10:2] = finite
        a_ub, b_ub = a_ub[keep.ravel()], b_ub[keep.ravel()]
    return a_eq.reshape(6, 3 * k), a_ub, b_ub, _MOMENT_OF_C * p.weight


def rhs(p: StaticProblem) -> np.ndarray:
    """Right-hand side of the equalities: the weight and no moment."""
    return np.array([0.0, 0.0, p.weight, 0.0, 0.0, 0.0])


@functools.cache
def _qp_cost(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(I, 0) of the min-norm QP on n forces (quadprog does not write to them)."""
    return np.eye(n), np.zeros(n)


def min_norm_feasible(p: StaticProblem, com_xy: np.ndarray) -> bool | None:
    """bench.feasible.is_feasible: the min-norm force QP by quadprog (None: it failed)."""
    a_eq, a_ub, b_ub, _ = blocks(p, com_xy)
    n = a_eq.shape[1]
    scale = 1.0 / p.weight  # forces in units of the weight: a well-conditioned QP
    c = np.empty((n, 6 + len(a_ub)))
    c[:, :6], c[:, 6:] = a_eq.T, -a_ub.T
    b = np.empty(6 + len(a_ub))
    b[:6], b[6:] = rhs(p) * scale, -b_ub * scale
    eye, zero = _qp_cost(n)
    try:
        quadprog.solve_qp(eye, zero, c, b, 6)
    except ValueError as exc:
        if "inconsistent" in str(exc):
            return False
        return None
    return True


def outside_distance(p: StaticProblem, com_xy: np.ndarray, dirs: np.ndarray) -> tuple[int, float]:
    """(status, min Σλ) with com + Σ λ_k u_k feasible, λ in [0, R_MAX], by `solve`."""
    nf, nd = 3 * len(p.points), len(dirs)
    out = scaled_lp(p, com_xy, nd, np.concatenate([np.ones(nd), np.zeros(nf)]))
    out.a[:6, :nd] = step_columns(dirs).T
    status, x = solve(out)
    return status, float(np.sum(x[:nd]))


def scaled_lp(p: StaticProblem, com_xy: np.ndarray, n_steps: int, cost: np.ndarray) -> DenseLP:
    """x = (steps (n_steps,) in [0, R_MAX], f / m g): rows A_eq, then A_ub; step columns 0."""
    a_eq, a_ub, b_ub, _ = blocks(p, com_xy)
    m, nf = 6 + len(a_ub), a_eq.shape[1]
    a = np.zeros((m, n_steps + nf))
    a[:6, n_steps:], a[6:, n_steps:] = a_eq, a_ub
    lower = np.full(m, -np.inf)
    upper = np.empty(m)
    upper[6:] = b_ub / p.weight
    upper[:6] = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    lower[:6] = upper[:6]
    return DenseLP(cost, a, lower, upper, 6, np.zeros(n_steps), np.full(n_steps, R_MAX))


def step_columns(dirs: np.ndarray) -> np.ndarray:
    """moment_of_c @ u / m g for each direction (n, 6): the COM's moment per metre along u."""
    cols = np.zeros((len(dirs), 6))
    cols[:, 3], cols[:, 4] = -dirs[:, 1], dirs[:, 0]
    return cols


def ray_extents(
    p: StaticProblem, com_xy: np.ndarray, dirs: np.ndarray, stop_infeasible: bool
) -> tuple[np.ndarray, np.ndarray]:
    """(status (n,), r (n,)): the ray LP max s, com + s·u_k feasible, per direction; with
    `stop_infeasible` the directions after the first infeasible one are left FAILED."""
    nf = 3 * len(p.points)
    base = scaled_lp(p, com_xy, 1, np.concatenate([[-1.0], np.zeros(nf)]))
    h, upper, lower, sense = daqp_form(base)
    n = len(dirs)
    a_full = np.zeros((n, 1 + len(base.a), 1 + nf))  # [s bound row; rows] per direction
    a_full[:, 0, 0] = 1.0
    a_full[:, 1:] = base.a
    a_full[:, 1:7, 0] = step_columns(dirs)
    status = np.full(n, FAILED)
    r = np.full(n, np.nan)
    xs, lams, done = [], [], []
    for k in range(n):
        x, _, flag, info = daqp.solve(
            h, base.cost, a_full[k, 1:], upper, lower, sense, eps_prox=EPS_PROX
        )
        if flag == 1:
            xs.append(x)
            lams.append(info["lam"])
            done.append(k)
            continue
        status[k], r[k] = _solve_ray(base, a_full[k, 1:], flag)
        if stop_infeasible and status[k] == INFEASIBLE:
            return status, r
    if done:
        ok = certified(base.cost, a_full[done], lower, upper, np.array(xs), np.array(lams))
        for k, good, x in zip(done, ok, xs, strict=True):
            status[k], r[k] = (OPTIMAL, x[0]) if good else _solve_ray(base, a_full[k, 1:])
    return status, r


def _solve_ray(base: DenseLP, a: np.ndarray, flag: int = 0) -> tuple[int, float]:
    """A ray LP that DAQP found infeasible (flag -1), or else by the reference."""
    if flag == -1:
        return INFEASIBLE, np.nan
    status, x = solve_reference(replace(base, a=a))
    return status, float(x[0])


def _bounds(n_free: int, n_bounded: int, upper: float = R_MAX) -> np.ndarray:
    """Bounds of n_free free variables then n_bounded in [0, upper] (an array: linprog
    validates it faster than a list of tuples)."""
    b = np.empty((n_free + n_bounded, 2))
    b[:n_free] = (-np.inf, np.inf)
    b[n_free:] = (0.0, upper)
    return b


def _linprog(c, a_ub, b_ub, a_eq, b_eq, bounds):
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")
    return res.status, res


def feasible_reference(p: StaticProblem, com_xy: np.ndarray) -> int:
    """linprog's status of the feasibility LP at com_xy (0 feasible, 2 infeasible)."""
    a_eq, a_ub, b_ub, _ = blocks(p, com_xy)
    n = a_eq.shape[1]
    return _linprog(np.zeros(n), a_ub, b_ub, a_eq, rhs(p), _bounds(n, 0))[0]


def extent_reference(p: StaticProblem, centre_xy: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Ray extents by linprog, one LP per direction; NaN where it is not optimal."""
    a_eq, a_ub, b_ub, mc = blocks(p, centre_xy)
    nf = a_eq.shape[1]
    out = np.full(len(dirs), np.nan)
    a_ub_s = np.hstack([a_ub, np.zeros((len(a_ub), 1))])
    cost = np.zeros(nf + 1)
    cost[-1] = -1.0
    bounds = _bounds(nf, 1)
    for i, u in enumerate(dirs):
        a_eq_s = np.hstack([a_eq, (mc @ u)[:, None]])
        status, res = _linprog(cost, a_ub_s, b_ub, a_eq_s, rhs(p), bounds)
        if status == 0:
            out[i] = float(res.x[-1])
    return out


def outside_reference(p: StaticProblem, com_xy: np.ndarray, dirs: np.ndarray):
    """(status, min Σλ) with com + Σ λ_k u_k feasible, λ ≥ 0, by linprog."""
    a_eq, a_ub, b_ub, mc = blocks(p, com_xy)
    nf, nd = a_eq.shape[1], len(dirs)
    a_eq_l = np.hstack([a_eq, mc @ dirs.T])
    a_ub_l = np.hstack([a_ub, np.zeros((len(a_ub), nd))])
    cost = np.concatenate([np.zeros(nf), np.ones(nd)])
    status, res = _linprog(cost, a_ub_l, b_ub, a_eq_l, rhs(p), _bounds(nf, nd))
    return status, (float(res.fun) if status == 0 else np.nan)


def inside_reference(p: StaticProblem, com_xy: np.ndarray, dirs: np.ndarray):
    """(status, largest r with com + r u_k feasible for every k) by linprog: the joint LP, one
    force set per vertex sharing r."""
    a_eq, a_ub, b_ub, mc = blocks(p, com_xy)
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
    status, res = _linprog(cost, ub, np.tile(b_ub, nd), eq, np.tile(rhs(p), nd), bounds)
    return status, (float(res.x[-1]) if status == 0 else np.nan)


__all__ = [
    "FAILED",
    "INFEASIBLE",
    "OPTIMAL",
    "R_MAX",
    "DenseLP",
    "blocks",
    "certified",
    "extent_reference",
    "feasible_reference",
    "friction_edges",
    "inside_reference",
    "min_norm_feasible",
    "outside_distance",
    "outside_reference",
    "ray_extents",
    "rhs",
    "scaled_lp",
    "skew",
    "solve",
    "solve_reference",
    "step_columns",
]
