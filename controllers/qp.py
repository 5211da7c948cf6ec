"""A small QP layer: problem and result types, and a registry of solver backends.

The problem is

    minimise    ½ xᵀ H x + gᵀ x
    subject to  A x = b,   l ≤ C x ≤ u,   lb ≤ x ≤ ub

with every constraint block optional (``l`` and ``u`` may hold ±inf). Dual sign convention,
for every backend: the Lagrangian is ½xᵀHx + gᵀx + y_eqᵀ(Ax − b) + z_ineqᵀ Cx + z_boxᵀ x, so at
a solution ``H x + g + Aᵀ y_eq + Cᵀ z_ineq + z_box = 0``, a positive ``z`` marks an active
upper bound and a negative one an active lower bound (ProxSuite's and OSQP's convention).

Backends are built by name through :func:`make_backend`. They keep their workspace between
calls (warm start) and never raise on a numerical failure: the failure is the result's
``status``.
"""

from __future__ import annotations

import math
import time
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from controllers.exceptions import ConfigError, ShapeError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

QPStatus = Literal["solved", "infeasible", "max_iter", "nan", "error"]
"""Outcome of a solve. Only ``"solved"`` carries a usable ``x``."""

_INF_CLIP = 1e30  # what "infinite" means for solvers that want finite numbers (DAQP's INF)


def _vec(v: Any) -> FloatArray | None:
    if v is None or (isinstance(v, np.ndarray) and v.dtype == np.float64 and v.ndim == 1):
        return v
    return np.asarray(v, dtype=np.float64).reshape(-1)


def _mat(m: Any) -> FloatArray | None:
    if m is None or (isinstance(m, np.ndarray) and m.dtype == np.float64):
        return m
    return np.asarray(m, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class QPProblem:
    """A dense convex QP; ``None`` leaves a constraint block out.

    H: Hessian (n, n), symmetric positive semi-definite.
    g: Linear cost (n,).
    A, b: Equalities A x = b, (n_eq, n) and (n_eq,).
    C, l, u: Inequalities l ≤ C x ≤ u, (n_in, n); ``l`` or ``u`` may be None (= ∓inf).
    lb, ub: Variable bounds (n,); either may be None (= ∓inf).
    """

    H: FloatArray
    g: FloatArray
    A: FloatArray | None = None
    b: FloatArray | None = None
    C: FloatArray | None = None
    u: FloatArray | None = None
    l: FloatArray | None = None
    lb: FloatArray | None = None
    ub: FloatArray | None = None

    def __post_init__(self) -> None:
        for name in ("H", "A", "C"):
            object.__setattr__(self, name, _mat(getattr(self, name)))
        for name in ("g", "b", "u", "l", "lb", "ub"):
            object.__setattr__(self, name, _vec(getattr(self, name)))
        n = self.g.shape[0]
        if self.H.shape != (n, n):
            raise ShapeError(f"H has shape {self.H.shape}, expected {(n, n)}")
        if (self.A is None) != (self.b is None):
            raise ShapeError("A and b must be given together")
        if self.A is not None and self.b is not None and self.A.shape != (self.b.shape[0], n):
            raise ShapeError(f"A has shape {self.A.shape}, expected {(self.b.shape[0], n)}")
        if self.C is None:
            if self.u is not None or self.l is not None:
                raise ShapeError("l or u given without C")
        else:
            if self.u is None and self.l is None:
                raise ShapeError("C given without l or u")
            m = self.C.shape[0]
            if self.C.shape != (m, n):
                raise ShapeError(f"C has shape {self.C.shape}, expected ({m}, {n})")
            for name in ("u", "l"):
                v = getattr(self, name)
                if v is not None and v.shape != (m,):
                    raise ShapeError(f"{name} has shape {v.shape}, expected {(m,)}")
        for name in ("lb", "ub"):
            v = getattr(self, name)
            if v is not None and v.shape != (n,):
                raise ShapeError(f"{name} has shape {v.shape}, expected {(n,)}")

    @property
    def n(self) -> int:
        """Number of variables."""
        return int(self.g.shape[0])

    @property
    def n_eq(self) -> int:
        """Number of equality rows."""
        return 0 if self.A is None else int(self.A.shape[0])

    @property
    def n_in(self) -> int:
        """Number of rows of C (bounds not counted)."""
        return 0 if self.C is None else int(self.C.shape[0])

    @property
    def has_bounds(self) -> bool:
        """Whether lb or ub is given."""
        return self.lb is not None or self.ub is not None

    def lower(self) -> FloatArray:
        """Lower limits of C x (−inf where none)."""
        return self.l if self.l is not None else np.full(self.n_in, -np.inf)

    def upper(self) -> FloatArray:
        """Upper limits of C x (+inf where none)."""
        return self.u if self.u is not None else np.full(self.n_in, np.inf)

    def lower_bounds(self) -> FloatArray:
        """Variable lower bounds (−inf where none)."""
        return self.lb if self.lb is not None else np.full(self.n, -np.inf)

    def upper_bounds(self) -> FloatArray:
        """Variable upper bounds (+inf where none)."""
        return self.ub if self.ub is not None else np.full(self.n, np.inf)

    @cached_property
    def box_index(self) -> IntArray:
        """Variables with at least one finite bound (those that become rows when stacked)."""
        if not self.has_bounds:
            return np.zeros(0, dtype=np.intp)
        finite = np.isfinite(self.lower_bounds()) | np.isfinite(self.upper_bounds())
        return np.flatnonzero(finite)

    @cached_property
    def stacked(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(G, lo, hi)``: C's rows followed by one identity row per bounded variable."""
        idx = self.box_index
        C = self.C if self.C is not None else np.zeros((0, self.n))
        if idx.size == 0:
            return C, self.lower(), self.upper()
        eye = np.zeros((idx.size, self.n))
        eye[np.arange(idx.size), idx] = 1.0
        return (
            np.vstack([C, eye]),
            np.concatenate([self.lower(), self.lower_bounds()[idx]]),
            np.concatenate([self.upper(), self.upper_bounds()[idx]]),
        )

    @cached_property
    def two_sided(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(M, lo, hi)``: the equality rows (lo = hi = b) followed by :attr:`stacked`."""
        G, lo, hi = self.stacked
        if self.A is None or self.b is None:
            return G, lo, hi
        return (
            np.vstack([self.A, G]),
            np.concatenate([self.b, lo]),
            np.concatenate([self.b, hi]),
        )

    @cached_property
    def one_sided(self) -> tuple[FloatArray, FloatArray, IntArray | None, FloatArray | None]:
        """``(G, h, rows, signs)`` with G x ≤ h, finite h only.

        Row k of G is ``signs[k]`` times row ``rows[k]`` of :attr:`stacked`'s G; ``rows`` and
        ``signs`` are None when G is that matrix itself (C with finite u only, no bounds).
        """
        if self.l is None and not self.has_bounds and self.C is not None and self.u is not None:
            if np.isfinite(self.u).all():
                return self.C, self.u, None, None
        G, lo, hi = self.stacked
        up = np.flatnonzero(np.isfinite(hi))
        down = np.flatnonzero(np.isfinite(lo))
        rows = np.concatenate([up, down])
        signs = np.concatenate([np.ones(up.size), -np.ones(down.size)])
        return (
            np.vstack([G[up], -G[down]]),
            np.concatenate([hi[up], -lo[down]]),
            rows,
            signs,
        )

    def one_sided_duals_to_stacked(self, z: FloatArray) -> FloatArray:
        """Map multipliers of :attr:`one_sided`'s rows (≥ 0) onto :attr:`stacked`'s rows."""
        _, _, rows, signs = self.one_sided
        if rows is None or signs is None:
            return z
        z_rows = np.zeros(self.n_in + self.box_index.size)
        np.add.at(z_rows, rows, signs * z)
        return z_rows

    def split_stacked_duals(self, z: FloatArray) -> tuple[FloatArray | None, FloatArray | None]:
        """Split multipliers of the :attr:`stacked` rows into ``(z_ineq, z_box)``."""
        m = self.n_in
        z_ineq = z[:m] if self.C is not None else None
        z_box = None
        if self.has_bounds:
            z_box = np.zeros(self.n)
            z_box[self.box_index] = z[m:]
        return z_ineq, z_box

    def objective(self, x: FloatArray) -> float:
        """½ xᵀHx + gᵀx."""
        return float(0.5 * x @ self.H @ x + self.g @ x)

    def max_violation(self, x: FloatArray) -> float:
        """Largest constraint violation at x (0 when feasible)."""
        viol = 0.0
        if self.A is not None and self.b is not None:
            viol = float(np.max(np.abs(self.A @ x - self.b), initial=0.0))
        if self.C is not None:
            Cx = self.C @ x
            if self.u is not None:
                viol = max(viol, float(np.max(Cx - self.u, initial=0.0)))
            if self.l is not None:
                viol = max(viol, float(np.max(self.l - Cx, initial=0.0)))
        if self.lb is not None:
            viol = max(viol, float(np.max(self.lb - x, initial=0.0)))
        if self.ub is not None:
            viol = max(viol, float(np.max(x - self.ub, initial=0.0)))
        return viol

    def limit_scale(self) -> float:
        """Largest finite |limit| among b, l, u, lb, ub (0 if none)."""
        scale = 0.0
        for v in (self.b, self.l, self.u, self.lb, self.ub):
            if v is not None and v.size:
                finite = np.abs(v[np.isfinite(v)])
                if finite.size:
                    scale = max(scale, float(finite.max()))
        return scale

    def precheck(self) -> tuple[QPStatus, str] | None:
        """Cheap checks that need no solver: NaN/inf data, crossed limits."""
        for name in ("H", "g", "A", "b", "C"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(v.sum()):  # NaN/inf propagate through sums
                return "nan", f"non-finite (or overflowing) entries in {name}"
        for name in ("l", "u", "lb", "ub"):
            v = getattr(self, name)
            if v is not None and np.isnan(v).any():
                return "nan", f"NaN entries in {name}"
        if self.l is not None and self.u is not None and (self.l > self.u).any():
            return "infeasible", "l > u"
        if self.lb is not None and self.ub is not None and (self.lb > self.ub).any():
            return "infeasible", "lb > ub"
        return None

    def save(self, path: str | Path) -> None:
        """Write the problem to an ``.npz`` file (None blocks are left out)."""
        arrays = {k: getattr(self, k) for k in _FIELDS if getattr(self, k) is not None}
        np.savez(path, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> QPProblem:
        """Read a problem written by :meth:`save`."""
        with np.load(path) as data:
            return cls(**{k: data[k] for k in data.files if k in _FIELDS})


_FIELDS = ("H", "g", "A", "b", "C", "u", "l", "lb", "ub")


@dataclass(frozen=True, eq=False)
class QPResult:
    """Outcome of one solve.

    x: Primal solution (n,); NaN-filled when the solver gave none.
    y_eq: Equality multipliers (n_eq,), or None.
    z_ineq: Multipliers of C's rows (n_in,), or None (sign convention in the module docstring).
    status: One of "solved", "infeasible", "max_iter", "nan", "error".
    solve_time_s: Wall time of the backend call, conversions included, in [s].
    iterations: Solver iterations (0 where the solver does not say).
    z_box: Bound multipliers (n,), or None.
    backend: Name of the backend that produced it.
    message: Solver's own status text or the exception text, for humans.
    """

    x: FloatArray
    y_eq: FloatArray | None
    z_ineq: FloatArray | None
    status: QPStatus
    solve_time_s: float
    iterations: int = 0
    z_box: FloatArray | None = None
    backend: str = ""
    message: str = ""

    @property
    def ok(self) -> bool:
        """True only for status "solved" (whose x is then finite)."""
        return self.status == "solved"


class _Raw(NamedTuple):
    """What a backend's ``_solve`` hands back to :meth:`QPBackend.solve`."""

    x: FloatArray | None
    status: QPStatus
    y_eq: FloatArray | None = None
    z_ineq: FloatArray | None = None
    z_box: FloatArray | None = None
    iterations: int = 0
    message: str = ""


class QPBackend(ABC):
    """A QP solver with a persistent workspace.

    :meth:`solve` times the call, screens the data, turns exceptions into status "error" and a
    non-finite x into status "nan"; subclasses implement :meth:`_solve` only.
    """

    name: str = "?"
    feasibility_tol: float = 1e-5
    """A "solved" x may violate a constraint by this much times (1 + largest finite limit);
    beyond that the result is reported as "error" (the solver's claim is checked)."""

    def solve(self, problem: QPProblem) -> QPResult:
        """Solve ``problem``; never raises on a numerical failure."""
        t0 = time.perf_counter()
        pre = problem.precheck()
        if pre is not None:
            raw = _Raw(None, pre[0], message=pre[1])
        else:
            try:
                raw = self._solve(problem)
            except Exception as exc:  # failure is data: any solver exception becomes a status
                raw = _Raw(None, "error", message=f"{type(exc).__name__}: {exc}")
        x, status = raw.x, raw.status
        if x is None:
            x = np.full(problem.n, np.nan)
            if status == "solved":
                status = "nan"
        elif status in ("solved", "max_iter") and not np.isfinite(x).all():
            status = "nan"
        elif status == "solved":
            viol = problem.max_violation(x)
            if viol > self.feasibility_tol * (1.0 + problem.limit_scale()):
                status = "error"
                raw = raw._replace(message=f"reported solved with violation {viol:.3g}")
        if status != "solved":
            self.reset()
        return QPResult(
            x=x,
            y_eq=raw.y_eq,
            z_ineq=raw.z_ineq,
            status=status,
            solve_time_s=time.perf_counter() - t0,
            iterations=int(raw.iterations),
            z_box=raw.z_box,
            backend=self.name,
            message=raw.message,
        )

    def reset(self) -> None:  # noqa: B027 - optional hook, stateless backends keep the default
        """Forget the workspace and warm start (called after every failed solve)."""

    @abstractmethod
    def _solve(self, problem: QPProblem) -> _Raw: ...


# --------------------------------------------------------------------------------------------
# ProxSuite (dense ProxQP)
# --------------------------------------------------------------------------------------------


class ProxsuiteBackend(QPBackend):
    """Dense ProxQP with a persistent workspace (a new one when the dimensions change).

    Bounds go into C's rows (ProxQP's box path does not mix well with warm starts). The
    duality gap is checked too: without it ProxQP stopped on small primal and dual residuals
    with complementarity still off (x wrong by 7e-5 at eps_abs 1e-8 on a 4-variable QP).

    eps_abs: Absolute stopping tolerance (residuals and duality gap).
    eps_rel: Relative stopping tolerance.
    eps_primal_inf: Primal infeasibility tolerance; ProxSuite 0.8's default (1e-4) reports
        false PRIMAL_INFEASIBLE on well-posed MPC problems.
    eps_dual_inf: Dual infeasibility tolerance.
    max_iter: Iteration limit.
    warm_start: When the dimensions are unchanged, ``update`` the workspace and warm start
        ``solve(x, y, z)`` from the previous solution (0.21 ms against 0.31 ms for a fresh
        workspace on the N = 10 trot MPC stream). Not WARM_START_WITH_PREVIOUS_RESULT: after
        ``update`` that stalled for seconds, then hit MAX_ITER, whenever the contact table
        changed (ProxSuite 0.8). A failed solve starts the next one from a fresh workspace.
    """

    name = "proxsuite"

    def __init__(
        self,
        eps_abs: float = 1e-6,
        eps_rel: float = 0.0,
        eps_primal_inf: float = 1e-12,
        eps_dual_inf: float = 1e-12,
        max_iter: int = 1000,
        warm_start: bool = True,
        verbose: bool = False,
    ) -> None:
        import proxsuite

        self._proxqp = proxsuite.proxqp
        self._guess = proxsuite.proxqp.InitialGuess
        self._settings = {
            "eps_abs": eps_abs,
            "eps_rel": eps_rel,
            "eps_primal_inf": eps_primal_inf,
            "eps_dual_inf": eps_dual_inf,
            "max_iter": max_iter,
            "verbose": verbose,
            "check_duality_gap": True,
            "eps_duality_gap_abs": eps_abs,
            "eps_duality_gap_rel": 0.0,
        }
        self._warm = warm_start
        self._qp: Any = None
        self._key: tuple[int, int, int] | None = None
        self._solved = False
        out = self._proxqp.QPSolverOutput
        self._status: dict[Any, QPStatus] = {
            out.PROXQP_SOLVED: "solved",
            out.PROXQP_MAX_ITER_REACHED: "max_iter",
            out.PROXQP_PRIMAL_INFEASIBLE: "infeasible",
            out.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: "infeasible",
            out.PROXQP_DUAL_INFEASIBLE: "infeasible",
        }

    def reset(self) -> None:
        self._solved = False

    def _solve(self, problem: QPProblem) -> _Raw:
        G, lo, hi = problem.stacked
        key = (problem.n, problem.n_eq, G.shape[0])
        Gm = G if G.shape[0] else None
        lo_v = lo if G.shape[0] else None
        hi_v = hi if G.shape[0] else None
        warm = self._warm and self._solved and key == self._key
        if not warm:
            # A fresh workspace for every cold solve: no state of an earlier (or failed)
            # solve leaks in, and building one is cheap next to the solve.
            qp = self._proxqp.dense.QP(*key)
            for k, v in self._settings.items():
                setattr(qp.settings, k, v)
            self._qp, self._key = qp, key
        qp = self._qp
        if warm:
            res = qp.results
            x, y, z = res.x.copy(), res.y.copy(), res.z.copy()
            qp.update(problem.H, problem.g, problem.A, problem.b, Gm, lo_v, hi_v)
            qp.settings.initial_guess = self._guess.WARM_START
            qp.solve(x, y, z)
        else:
            qp.settings.initial_guess = self._guess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            qp.init(problem.H, problem.g, problem.A, problem.b, Gm, lo_v, hi_v)
            qp.solve()
        res = qp.results
        status = self._status.get(res.info.status, "error")
        self._solved = status == "solved"
        z_ineq, z_box = problem.split_stacked_duals(np.array(res.z))
        return _Raw(
            x=np.array(res.x),
            status=status,
            y_eq=np.array(res.y) if problem.n_eq else None,
            z_ineq=z_ineq,
            z_box=z_box,
            iterations=res.info.iter,
            message=str(res.info.status),
        )


# --------------------------------------------------------------------------------------------
# OSQP (1.x API, sparse)
# --------------------------------------------------------------------------------------------


class OsqpBackend(QPBackend):
    """OSQP with a persistent solver while the sparsity pattern is unchanged.

    eps_abs, eps_rel: ADMM stopping tolerances.
    max_iter: ADMM iteration limit.
    polish: Polish the solution (active-set refinement). Off by default: OSQP 1.x prints
        "Polishing not needed ..." to stdout on every solve with no active constraint, even
        with verbose off (osqp/osqp#785).
    warm_start: Warm start ADMM from the previous solution.
    """

    name = "osqp"

    def __init__(
        self,
        eps_abs: float = 1e-7,
        eps_rel: float = 1e-7,
        max_iter: int = 20000,
        polish: bool = False,
        warm_start: bool = True,
        verbose: bool = False,
        **settings: Any,
    ) -> None:
        import osqp
        import scipy.sparse as sp

        self._osqp = osqp
        self._sp = sp
        self._settings = {
            "eps_abs": eps_abs,
            "eps_rel": eps_rel,
            "max_iter": max_iter,
            "polishing": polish,
            "warm_starting": warm_start,
            "verbose": verbose,
            **settings,
        }
        self._solver: Any = None
        self._pattern: tuple[NDArray[Any], ...] | None = None
        S = osqp.SolverStatus
        self._status: dict[int, QPStatus] = {
            S.OSQP_SOLVED: "solved",
            S.OSQP_SOLVED_INACCURATE: "max_iter",
            S.OSQP_MAX_ITER_REACHED: "max_iter",
            S.OSQP_TIME_LIMIT_REACHED: "max_iter",
            S.OSQP_PRIMAL_INFEASIBLE: "infeasible",
            S.OSQP_PRIMAL_INFEASIBLE_INACCURATE: "infeasible",
            S.OSQP_DUAL_INFEASIBLE: "infeasible",
            S.OSQP_DUAL_INFEASIBLE_INACCURATE: "infeasible",
        }

    def reset(self) -> None:
        self._solver = None
        self._pattern = None

    def _solve(self, problem: QPProblem) -> _Raw:
        sp = self._sp
        M, lo, hi = problem.two_sided
        P = sp.triu(sp.csc_matrix(problem.H), format="csc")
        Am = sp.csc_matrix(M)
        P.sort_indices()
        Am.sort_indices()
        pattern = (P.indices, P.indptr, Am.indices, Am.indptr, np.array(Am.shape))
        same = self._pattern is not None and all(
            a.shape == b.shape and np.array_equal(a, b)
            for a, b in zip(pattern, self._pattern, strict=True)
        )
        if self._solver is not None and same:
            self._solver.update(q=problem.g, l=lo, u=hi, Px=P.data, Ax=Am.data)
        else:
            solver = self._osqp.OSQP()
            solver.setup(P, problem.g, Am, lo, hi, **self._settings)
            self._solver, self._pattern = solver, pattern
        res = self._solver.solve(raise_error=False)
        status = self._status.get(int(res.info.status_val), "error")
        y = np.array(res.y)
        me = problem.n_eq
        z_ineq, z_box = problem.split_stacked_duals(y[me:])
        return _Raw(
            x=np.array(res.x),
            status=status,
            y_eq=y[:me] if me else None,
            z_ineq=z_ineq,
            z_box=z_box,
            iterations=res.info.iter,
            message=str(res.info.status),
        )


# --------------------------------------------------------------------------------------------
# CasADi conic
# --------------------------------------------------------------------------------------------

_CASADI_DEFAULTS: dict[str, dict[str, Any]] = {
    "qpoases": {"printLevel": "none", "sparse": False},
    "osqp": {
        "osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": False},
        "warm_start_primal": True,
    },
    "proxqp": {"proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "eps_primal_inf": 1e-12}},
}


class CasadiBackend(QPBackend):
    """``casadi.conic`` with a plugin from the CasADi wheel (qpoases, osqp, proxqp, daqp, ...).

    plugin: CasADi conic plugin name.
    options: Plugin options, merged over the defaults of this module.
    """

    name = "casadi"

    def __init__(self, plugin: str = "qpoases", **options: Any) -> None:
        import casadi

        if not casadi.has_conic(plugin):
            raise ConfigError(f"CasADi has no conic plugin {plugin!r}")
        self._ca = casadi
        self._plugin = plugin
        self._options = {"error_on_fail": False, **_CASADI_DEFAULTS.get(plugin, {}), **options}
        self._fn: Any = None
        self._key: tuple[int, int] | None = None
        self._x0: FloatArray | None = None

    def reset(self) -> None:
        self._x0 = None

    def _solve(self, problem: QPProblem) -> _Raw:
        ca = self._ca
        M, lo, hi = problem.two_sided
        n, m = problem.n, M.shape[0]
        if self._fn is None or self._key != (n, m):
            sparsity = {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(m, n)}
            self._fn = ca.conic("qp", self._plugin, sparsity, self._options)
            self._key = (n, m)
            self._x0 = None
        args: dict[str, Any] = {"h": problem.H, "g": problem.g, "a": M, "lba": lo, "uba": hi}
        if problem.has_bounds:
            args["lbx"] = problem.lower_bounds()
            args["ubx"] = problem.upper_bounds()
        if self._x0 is not None:
            args["x0"] = self._x0
        out = self._fn(**args)
        stats = self._fn.stats()
        x = np.array(out["x"]).reshape(-1)
        lam_a = np.array(out["lam_a"]).reshape(-1)
        me = problem.n_eq
        z_ineq, _ = problem.split_stacked_duals(lam_a[me:])
        z_box = np.array(out["lam_x"]).reshape(-1) if problem.has_bounds else None
        status = self._status(stats)
        self._x0 = x if status == "solved" else None
        return _Raw(
            x=x,
            status=status,
            y_eq=lam_a[:me] if me else None,
            z_ineq=z_ineq,
            z_box=z_box,
            iterations=int(stats.get("iter_count", 0) or 0),
            message=str(stats.get("return_status", "")),
        )

    @staticmethod
    def _status(stats: dict[str, Any]) -> QPStatus:
        if stats.get("success", False):
            return "solved"
        unified = str(stats.get("unified_return_status", ""))
        text = (unified + " " + str(stats.get("return_status", ""))).lower()
        if "infeasib" in text:
            return "infeasible"
        if "limited" in text or "iter" in text or "nwsr" in text:
            return "max_iter"
        if "nan" in text:
            return "nan"
        return "error"


# --------------------------------------------------------------------------------------------
# DAQP (direct)
# --------------------------------------------------------------------------------------------


class DaqpBackend(QPBackend):
    """DAQP's dual active-set solver through its own Python API (no qpsolvers overhead).

    Bounds are passed as DAQP simple bounds, equalities with sense 5. H must be positive
    definite unless ``eps_prox`` > 0.

    primal_tol, dual_tol: Feasibility tolerances.
    iter_limit: Active-set iteration limit.
    eps_prox: Proximal regularisation (0: off).
    warm_start: Pass the previous solution as ``primal_start`` when dimensions are unchanged.
    """

    name = "daqp"

    _EXIT: dict[int, QPStatus] = {
        1: "solved",
        2: "solved",  # soft-optimal (only with soft constraints, which are not used here)
        -1: "infeasible",
        -3: "infeasible",  # unbounded
        -4: "max_iter",
    }

    def __init__(
        self,
        primal_tol: float = 1e-6,
        dual_tol: float = 1e-12,
        iter_limit: int = 1000,
        eps_prox: float = 0.0,
        warm_start: bool = False,
        **settings: Any,
    ) -> None:
        import daqp

        self._daqp = daqp
        self._settings = {
            "primal_tol": primal_tol,
            "dual_tol": dual_tol,
            "iter_limit": iter_limit,
            "eps_prox": eps_prox,
            **settings,
        }
        self._warm = warm_start
        self._x0: FloatArray | None = None
        self._sense_key: tuple[int, int, int] | None = None
        self._sense: NDArray[np.intc] = np.zeros(0, dtype=np.intc)

    def reset(self) -> None:
        self._x0 = None

    def _solve(self, problem: QPProblem) -> _Raw:
        n, me, mi = problem.n, problem.n_eq, problem.n_in
        ms = n if problem.has_bounds else 0
        blocks, up, low = [], [], []
        if ms:
            up.append(problem.upper_bounds())
            low.append(problem.lower_bounds())
        if problem.A is not None and problem.b is not None:
            blocks.append(problem.A)
            up.append(problem.b)
            low.append(problem.b)
        if problem.C is not None:
            blocks.append(problem.C)
            up.append(problem.upper())
            low.append(problem.lower())
        if len(blocks) == 1:  # DAQP's Cython wrapper wants writable C-ordered buffers
            M = np.require(blocks[0], np.float64, ["C", "W"])
        else:
            M = np.vstack(blocks) if blocks else np.zeros((0, n))
        bup = np.minimum(np.concatenate(up), _INF_CLIP) if up else np.zeros(0)
        blo = np.maximum(np.concatenate(low), -_INF_CLIP) if low else np.zeros(0)
        key = (ms, me, mi)
        if key != self._sense_key:
            self._sense = np.zeros(ms + me + mi, dtype=np.intc)
            self._sense[ms : ms + me] = 5
            self._sense_key = key
            self._x0 = None
        sense = self._sense.copy()  # DAQP may write its final active set into sense
        start = self._x0 if self._warm and self._x0 is not None and self._x0.size == n else None
        H = np.require(problem.H, np.float64, ["C", "W"])
        f = np.require(problem.g, np.float64, ["C", "W"])
        x, _, exitflag, info = self._daqp.solve(
            H, f, M, bup, blo, sense, primal_start=start, **self._settings
        )
        status = self._EXIT.get(int(exitflag), "error")
        lam = np.asarray(info["lam"], dtype=np.float64)
        x = np.asarray(x, dtype=np.float64)
        self._x0 = x if status == "solved" else None
        return _Raw(
            x=x,
            status=status,
            y_eq=lam[ms : ms + me] if me else None,
            z_ineq=lam[ms + me :] if problem.C is not None else None,
            z_box=lam[:ms] if ms else None,
            iterations=int(info.get("iterations", 0)),
            message=f"exitflag {int(exitflag)}",
        )


# --------------------------------------------------------------------------------------------
# quadprog (direct)
# --------------------------------------------------------------------------------------------


class QuadprogBackend(QPBackend):
    """Goldfarb–Idnani dual active set (quadprog) called directly; H must be positive definite.

    Stateless (quadprog has no warm start); two-sided rows and bounds become one-sided rows.
    """

    name = "quadprog"

    def __init__(self) -> None:
        import quadprog

        self._quadprog = quadprog

    def _solve(self, problem: QPProblem) -> _Raw:
        G, h, _, _ = problem.one_sided
        me = problem.n_eq
        if problem.A is not None and problem.b is not None:
            Cq: FloatArray | None = np.vstack([problem.A, -G]).T
            bq: FloatArray | None = np.concatenate([problem.b, -h])
        elif G.shape[0]:
            Cq, bq = -G.T, -h
        else:
            Cq, bq = None, None
        try:
            x, _, _, iters, lag, _ = self._quadprog.solve_qp(problem.H, -problem.g, Cq, bq, me)
        except ValueError as exc:
            text = str(exc)
            status: QPStatus = "infeasible" if "inconsistent" in text else "error"
            return _Raw(None, status, message=text)
        lag = np.asarray(lag, dtype=np.float64)
        z_ineq, z_box = problem.split_stacked_duals(problem.one_sided_duals_to_stacked(lag[me:]))
        return _Raw(
            x=np.asarray(x, dtype=np.float64),
            status="solved",
            y_eq=-lag[:me] if me else None,
            z_ineq=z_ineq,
            z_box=z_box,
            iterations=int(iters[0]),
        )


# --------------------------------------------------------------------------------------------
# Any qpsolvers solver
# --------------------------------------------------------------------------------------------

QPSOLVERS_PREFIX = "qpsolvers:"

_QPSOLVERS_DEFAULTS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": False},  # osqp/osqp#785
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0},
}


class QpsolversBackend(QPBackend):
    """Any solver of ``qpsolvers.available_solvers`` through ``qpsolvers.solve_problem``.

    Two-sided rows and finite bounds become one-sided rows G x ≤ h. qpsolvers only says
    ``found``; a solution not found is reported "infeasible" unless the solver's extras say it
    ran out of iterations.

    solver: qpsolvers solver name.
    options: Forwarded to the solver.
    """

    def __init__(self, solver: str, warm_start: bool = False, **options: Any) -> None:
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise ConfigError(
                f"qpsolvers solver {solver!r} is not available; "
                f"available: {sorted(qpsolvers.available_solvers)}"
            )
        import scipy.sparse as sp

        self._qpsolvers = qpsolvers
        self._sp = sp
        self._solver = solver
        self._sparse = solver in qpsolvers.sparse_solvers and solver not in qpsolvers.dense_solvers
        self._options = {**_QPSOLVERS_DEFAULTS.get(solver, {}), **options}
        self._warm = warm_start
        self._x0: FloatArray | None = None
        self.name = QPSOLVERS_PREFIX + solver

    def reset(self) -> None:
        self._x0 = None

    def _solve(self, problem: QPProblem) -> _Raw:
        G, h, _, _ = problem.one_sided
        wr = ["W"]  # some wrapped solvers (DAQP) reject read-only buffers
        H: Any = np.require(problem.H, None, wr)
        A: Any = None if problem.A is None else np.require(problem.A, None, wr)
        b = None if problem.b is None else np.require(problem.b, None, wr)
        Gm: Any = np.require(G, None, wr) if G.shape[0] else None
        h = np.require(h, None, wr)
        if self._sparse:
            csc = self._sp.csc_matrix
            H, A, Gm = csc(H), None if A is None else csc(A), None if Gm is None else csc(Gm)
        qp = self._qpsolvers.Problem(H, problem.g, Gm, h if Gm is not None else None, A, b)
        warm = self._warm and self._x0 is not None and self._x0.size == problem.n
        with warnings.catch_warnings():  # qpsolvers warns on failures; the status says it
            warnings.simplefilter("ignore")
            sol = self._qpsolvers.solve_problem(
                qp, solver=self._solver, initvals=self._x0 if warm else None, **self._options
            )
        if not sol.found or sol.x is None:
            text = " ".join(str(v) for v in (sol.extras or {}).values()).lower()
            limited = "max_iter" in text or "iter_limit" in text or "maximum" in text
            status: QPStatus = "max_iter" if limited else "infeasible"
            return _Raw(None, status, message="qpsolvers: found=False")
        x = np.asarray(sol.x, dtype=np.float64)
        self._x0 = x
        z_one = np.asarray(sol.z, dtype=np.float64) if sol.z is not None else np.zeros(h.size)
        z_ineq, z_box = problem.split_stacked_duals(problem.one_sided_duals_to_stacked(z_one))
        y_eq = np.asarray(sol.y, dtype=np.float64) if problem.n_eq and sol.y is not None else None
        return _Raw(x=x, status="solved", y_eq=y_eq, z_ineq=z_ineq, z_box=z_box)


# --------------------------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------------------------

QP_BACKENDS: dict[str, Callable[..., QPBackend]] = {
    "proxsuite": ProxsuiteBackend,
    "osqp": OsqpBackend,
    "casadi": CasadiBackend,
    "daqp": DaqpBackend,
    "quadprog": QuadprogBackend,
}
"""Backends by name; ``"qpsolvers:<solver>"`` names are resolved by :func:`make_backend`."""


def backend_names() -> list[str]:
    """Every name :func:`make_backend` accepts on this machine."""
    import qpsolvers

    return list(QP_BACKENDS) + [QPSOLVERS_PREFIX + s for s in sorted(qpsolvers.available_solvers)]


def check_backend_name(name: str) -> None:
    """Raise :class:`ConfigError` unless ``name`` is a valid backend name (builds nothing)."""
    if name in QP_BACKENDS:
        return
    if name.startswith(QPSOLVERS_PREFIX):
        import qpsolvers

        if name[len(QPSOLVERS_PREFIX) :] in qpsolvers.available_solvers:
            return
    raise ConfigError(f"unknown QP backend {name!r}; valid names: {backend_names()}")


def make_backend(name: str, **opts: Any) -> QPBackend:
    """Build the backend ``name`` (see :func:`backend_names`) with solver options ``opts``."""
    check_backend_name(name)
    if name.startswith(QPSOLVERS_PREFIX):
        return QpsolversBackend(name[len(QPSOLVERS_PREFIX) :], **opts)
    return QP_BACKENDS[name](**opts)
