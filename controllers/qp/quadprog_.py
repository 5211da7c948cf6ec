"""QP backend: quadprog (direct)."""

from __future__ import annotations

import numpy as np

from controllers.qp.problem import FloatArray, QPBackend, QPProblem, QPStatus, _Raw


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
