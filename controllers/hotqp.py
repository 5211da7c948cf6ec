"""Persistent workspaces for the fixed-size QP solved every control tick.

The generic `controllers.qp` layer validates and converts each problem (~30 µs); at 500 Hz the
WBC cannot afford it. These workspaces take the raw arrays of a problem whose dimensions never
change, warm start from the previous tick, and still report failure as a status string
("solved", "infeasible", "max_iter", "nan", "error"), never as an exception.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from controllers.exceptions import ConfigError


@njit(cache=True, nogil=True)
def crossed(lo, up):
    """Some lower bound lies above its upper bound (`(lo > up).any()`, compiled)."""
    for i in range(lo.shape[0]):
        if lo[i] > up[i]:
            return True
    return False


@njit(cache=True, nogil=True)
def daqp_bounds(b, lo, up, bu, bl):
    """DAQP's stacked bounds: b on both sides of the equality rows, then lo / up clipped to
    ±1e30 (its infinity), in place."""
    ne = b.shape[0]
    for i in range(ne):
        bu[i] = b[i]
        bl[i] = b[i]
    for i in range(lo.shape[0]):
        bu[ne + i] = min(up[i], 1e30)
        bl[ne + i] = max(lo[i], -1e30)


@njit(cache=True, nogil=True)
def violation(A, b, C, lo, up, x):
    """Largest violation of A x = b and lo ≤ C x ≤ u, and max |b| (for the relative test),
    in one compiled pass (~12 numpy calls before); NaN when x is not finite."""
    for c in range(x.shape[0]):
        if not math.isfinite(x[c]):
            return math.nan, 0.0
    worst = 0.0
    bmax = 0.0
    n = x.shape[0]
    for r in range(A.shape[0]):
        s = 0.0
        for c in range(n):
            s += A[r, c] * x[c]
        worst = max(worst, abs(s - b[r]))
        bmax = max(bmax, abs(b[r]))
    for r in range(C.shape[0]):
        s = 0.0
        for c in range(n):
            s += C[r, c] * x[c]
        worst = max(worst, s - up[r], lo[r] - s)
    return worst, bmax


DAQP_SETTINGS = (
    "primal_tol", "dual_tol", "zero_tol", "pivot_tol", "progress_tol", "cycle_tol",
    "iter_limit", "fval_bound", "eps_prox", "eta_prox", "rho_soft", "rel_subopt",
    "abs_subopt", "sing_tol", "refactor_tol", "time_limit", "w_soft", "eq_reduction",
    "presolve",
)  # fmt: skip
"""The fields of DAQP's settings struct, in its order (daqp.solve's keyword names)."""


def daqp_defaults() -> dict[str, float]:
    """The settings `daqp.solve` passes to DAQP when none are given (its signature's
    defaults), by DAQP_SETTINGS name."""
    import inspect

    import daqp

    params = inspect.signature(daqp.solve).parameters
    return {k: params[k].default for k in DAQP_SETTINGS}


NATIVE_DAQP = "0.11.0"
"""The daqp release whose C structs sim/native/wbc_front.cpp declares (constraints.txt pins
it); with another, the WBC solves through `daqp.solve`."""


class HotQP:
    """min ½xᵀHx + gᵀx  s.t.  A x = b,  l ≤ C x ≤ u, fixed (n, n_eq, n_in)."""

    name = "?"

    def __init__(self, n: int, n_eq: int, n_in: int) -> None:
        self.n, self.n_eq, self.n_in = n, n_eq, n_in
        self.iterations = 0

    tol: float = 1e-4
    """Largest constraint violation a "solved" result may have."""

    def solve(self, H, g, A, b, C, lo, up) -> tuple[np.ndarray, str]:
        """Solve; the status is checked against the data, not taken on trust."""
        if crossed(lo, up):
            self.reset()
            return np.full(self.n, np.nan), "infeasible"
        x, status = self._solve(H, g, A, b, C, lo, up)
        if status == "solved":
            viol, b_max = violation(A, b, C, lo, up, x)
            if viol != viol:
                status = "nan"
            elif viol > self.tol * (1.0 + b_max):
                status = "infeasible"
        if status != "solved":
            self.reset()
        return x, status

    def _solve(self, H, g, A, b, C, lo, up) -> tuple[np.ndarray, str]:
        raise NotImplementedError

    def reset(self) -> None:
        """Drop the warm start (after a failure)."""


class ProxHot(HotQP):
    """ProxSuite dense ProxQP, warm started with the previous result."""

    name = "proxsuite"

    def __init__(self, n: int, n_eq: int, n_in: int, eps_abs: float = 1e-6) -> None:
        super().__init__(n, n_eq, n_in)
        import proxsuite

        self._px = proxsuite.proxqp
        self._eps = eps_abs
        self._qp: Any = None
        out = self._px.QPSolverOutput
        self._status = {
            out.PROXQP_SOLVED: "solved",
            out.PROXQP_MAX_ITER_REACHED: "max_iter",
            out.PROXQP_PRIMAL_INFEASIBLE: "infeasible",
            out.PROXQP_DUAL_INFEASIBLE: "infeasible",
            out.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: "infeasible",
        }

    def reset(self) -> None:
        self._qp = None

    def _solve(self, H, g, A, b, C, lo, up) -> tuple[np.ndarray, str]:
        try:
            if self._qp is None:
                qp = self._px.dense.QP(self.n, self.n_eq, self.n_in)
                s = qp.settings
                s.eps_abs = self._eps
                s.eps_rel = 0.0
                s.eps_primal_inf = 1e-12  # ProxSuite 0.8 false PRIMAL_INFEASIBLE otherwise
                s.eps_dual_inf = 1e-12
                s.max_iter = 200
                s.initial_guess = self._px.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
                qp.init(H, g, A, b, C, lo, up)
                qp.solve()
                qp.settings.initial_guess = self._px.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                self._qp = qp
            else:
                qp = self._qp
                qp.update(H, g, A, b, C, lo, up)
                qp.solve()
            res = qp.results
            self.iterations = int(res.info.iter)
            status = self._status.get(res.info.status, "error")
            x = np.array(res.x)
        except Exception:  # failure is data
            x, status = np.full(self.n, np.nan), "error"
        return x, status


class DaqpHot(HotQP):
    """DAQP dual active set (dense), cold started (its cold solve is ~17 µs here)."""

    name = "daqp"

    def __init__(self, n: int, n_eq: int, n_in: int) -> None:
        super().__init__(n, n_eq, n_in)
        import daqp

        self._daqp = daqp
        self._A = np.zeros((n_eq + n_in, n))
        self._bu = np.zeros(n_eq + n_in)
        self._bl = np.zeros(n_eq + n_in)
        self._sense = np.concatenate([np.full(n_eq, 5), np.zeros(n_in)]).astype(np.int32)

    def buffers(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The stacked constraint matrix, its upper and lower bounds and the sense array
        this workspace passes to DAQP (for sim.native's compiled call of the same solve)."""
        return self._A, self._bu, self._bl, self._sense

    def version(self) -> str:
        """The installed daqp package's version."""
        from importlib.metadata import version

        return version("daqp")

    def library(self) -> str:
        """Path of the daqp module's shared library (DAQP's C functions are in it)."""
        return str(self._daqp.__file__)

    def settings(self) -> dict[str, float]:
        """The settings `daqp.solve` passes to DAQP when none are given: its defaults."""
        return daqp_defaults()

    def stacked(self) -> tuple[np.ndarray, np.ndarray]:
        """Views (A, C) of the solver's own stacked constraint matrix: a caller that fills
        these spares the copy of both into it on every solve."""
        return self._A[: self.n_eq], self._A[self.n_eq :]

    def _solve(self, H, g, A, b, C, lo, up) -> tuple[np.ndarray, str]:
        ne = self.n_eq
        if A.base is not self._A or C.base is not self._A:
            self._A[:ne] = A
            self._A[ne:] = C
        daqp_bounds(b, lo, up, self._bu, self._bl)
        try:
            x, _, exitflag, info = self._daqp.solve(H, g, self._A, self._bu, self._bl, self._sense)
            self.iterations = int(info.get("iterations", 0)) if isinstance(info, dict) else 0
            status = (
                "solved" if exitflag in (1, 2) else ("infeasible" if exitflag == -1 else "error")
            )
            x = np.asarray(x, dtype=float)
        except Exception:  # failure is data
            x, status = np.full(self.n, np.nan), "error"
        return x, status


HOT_BACKENDS = {"proxsuite": ProxHot, "daqp": DaqpHot}


def make_hot(name: str, n: int, n_eq: int, n_in: int) -> HotQP:
    try:
        return HOT_BACKENDS[name](n, n_eq, n_in)
    except KeyError:
        raise ConfigError(
            f"no hot-path workspace {name!r}; valid: {', '.join(HOT_BACKENDS)}"
        ) from None
