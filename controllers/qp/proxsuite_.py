"""QP backend: ProxSuite (dense ProxQP)."""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.qp.problem import QPBackend, QPProblem, QPStatus, _Raw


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
