"""QP backend: any solver of qpsolvers, by name ("qpsolvers:<solver>")."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from controllers.exceptions import ConfigError
from controllers.qp.problem import FloatArray, QPBackend, QPProblem, QPStatus, _Raw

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
