"""The QP layer's problem and result types and the backend interface.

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
from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from controllers.exceptions import ShapeError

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
