"""Exceptions of the ``controllers`` package.

Numerical failures (an infeasible QP, a solver that stops at its iteration limit) are *data*:
they come back as a status in :class:`controllers.qp.QPResult` or
:class:`controllers.mpc.MPCSolution`. The exceptions below are for programming and
configuration errors, and for callers that choose to turn a failed solve into an exception.

Every one of them is a :class:`sim.exceptions.StepbenchError` (the CLIs catch that base), and
``ConfigError`` is the project's one ``sim.exceptions.ConfigError``, re-exported here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sim.exceptions import ConfigError, StepbenchError

if TYPE_CHECKING:
    from controllers.qp import QPProblem, QPResult


class ControllerError(StepbenchError):
    """Base class of the errors only the ``controllers`` package raises (its configuration
    errors are the project's ``ConfigError``)."""


class ShapeError(ControllerError, ValueError):
    """An input array has the wrong shape."""


class QPSolveError(ControllerError):
    """A QP did not solve; keeps the problem and the result for inspection.

    Backends never raise it. It exists for callers that want to escalate a failed result::

        result = backend.solve(problem)
        if not result.ok:
            raise QPSolveError(problem, result)
    """

    def __init__(self, problem: QPProblem, result: QPResult) -> None:
        super().__init__(
            f"QP ({problem.n} variables, {problem.n_eq} equalities, {problem.n_in} inequalities) "
            f"not solved by {result.backend!r}: status {result.status!r}"
            + (f" ({result.message})" if result.message else "")
        )
        self.problem = problem
        self.result = result


__all__ = ["ConfigError", "ControllerError", "QPSolveError", "ShapeError", "StepbenchError"]
