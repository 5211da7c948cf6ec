"""QP backend: CasADi conic."""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.exceptions import ConfigError
from controllers.qp.problem import FloatArray, QPBackend, QPProblem, QPStatus, _Raw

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
