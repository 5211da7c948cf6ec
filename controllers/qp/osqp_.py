"""QP backend: OSQP (1.x API, sparse)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.qp.problem import QPBackend, QPProblem, QPStatus, _Raw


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
