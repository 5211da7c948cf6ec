"""QP backend: DAQP (direct)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.qp.problem import _INF_CLIP, FloatArray, QPBackend, QPProblem, QPStatus, _Raw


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
