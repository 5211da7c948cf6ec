"""Tests of the QP layer: every registered backend on QPs with known solutions."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.exceptions import ConfigError, QPSolveError
from controllers.qp import (
    QP_BACKENDS,
    QPBackend,
    QPProblem,
    QPResult,
    backend_names,
    make_backend,
)
from controllers.qp.problem import _Raw

BACKENDS = backend_names()


def analytic_problem() -> QPProblem:
    """min ½‖x − c‖², c = (1, 1, 2), s.t. x3 = 0.5, x1 + x2 ≤ 1, x1 − x2 ≥ −0.4, x1 ≤ 0.25.

    The bound on x1 and the lower side of the second row are active:
    x* = (0.25, 0.65, 0.5), y = 1.5, z_ineq = (0, −0.35), z_box = (1.1, 0, 0).
    """
    return QPProblem(
        H=np.eye(3),
        g=-np.array([1.0, 1.0, 2.0]),
        A=np.array([[0.0, 0.0, 1.0]]),
        b=np.array([0.5]),
        C=np.array([[1.0, 1.0, 0.0], [1.0, -1.0, 0.0]]),
        u=np.array([1.0, np.inf]),
        l=np.array([-np.inf, -0.4]),
        lb=np.full(3, -10.0),
        ub=np.array([0.25, 10.0, 10.0]),
    )


X_STAR = np.array([0.25, 0.65, 0.5])


def infeasible_problem() -> QPProblem:
    """x1 + x2 ≤ 1 and x1 + x2 ≥ 2 as two separate rows (no single row is crossed)."""
    return QPProblem(
        H=np.eye(2),
        g=np.zeros(2),
        C=np.array([[1.0, 1.0], [-1.0, -1.0]]),
        u=np.array([1.0, -2.0]),
    )


def stationarity(problem: QPProblem, r: QPResult) -> np.ndarray:
    res = problem.H @ r.x + problem.g
    if r.y_eq is not None and problem.A is not None:
        res = res + problem.A.T @ r.y_eq
    if r.z_ineq is not None and problem.C is not None:
        res = res + problem.C.T @ r.z_ineq
    if r.z_box is not None:
        res = res + r.z_box
    return res


@pytest.mark.parametrize("name", BACKENDS)
def test_analytic_solution(name: str) -> None:
    problem = analytic_problem()
    r = make_backend(name).solve(problem)
    assert r.status == "solved", r.message
    assert r.ok
    assert r.backend == name
    np.testing.assert_allclose(r.x, X_STAR, atol=1e-5)
    assert problem.max_violation(r.x) < 1e-5
    assert r.solve_time_s > 0
    # Duals, where the backend reports them, follow the module's sign convention.
    if r.y_eq is not None:
        np.testing.assert_allclose(r.y_eq, [1.5], atol=1e-4)
    if r.z_ineq is not None:
        np.testing.assert_allclose(r.z_ineq, [0.0, -0.35], atol=1e-4)
    if r.z_box is not None:
        np.testing.assert_allclose(r.z_box, [1.1, 0.0, 0.0], atol=1e-4)
    if r.y_eq is not None and r.z_ineq is not None and r.z_box is not None:
        np.testing.assert_allclose(stationarity(problem, r), 0.0, atol=1e-4)


@pytest.mark.parametrize("name", BACKENDS)
def test_infeasible_is_a_status(name: str) -> None:
    backend = make_backend(name)
    r = backend.solve(infeasible_problem())
    assert r.status == "infeasible", (r.status, r.message)
    assert not r.ok
    # The backend recovers: the next (feasible) problem solves.
    r2 = backend.solve(analytic_problem())
    assert r2.status == "solved"
    np.testing.assert_allclose(r2.x, X_STAR, atol=1e-5)


@pytest.mark.parametrize("name", BACKENDS)
def test_warm_started_sequence_matches_fresh_solves(name: str) -> None:
    """The persistent workspace (update + warm start, re-init on a new size) stays correct."""
    rng = np.random.default_rng(3)
    backend = make_backend(name)
    for k in range(8):
        n = 4 if k < 5 else 6  # a dimension change half way
        M = rng.standard_normal((n, n))
        H = M @ M.T + n * np.eye(n)
        C = np.vstack([np.eye(n), -np.eye(n), np.ones((1, n))])
        u = np.concatenate([np.full(n, 0.5), np.full(n, 0.5), [0.3]])
        problem = QPProblem(H=H, g=rng.standard_normal(n) * 5, C=C, u=u)
        warm = backend.solve(problem)
        fresh = make_backend("quadprog").solve(problem)
        assert warm.status == "solved" and fresh.status == "solved"
        np.testing.assert_allclose(warm.x, fresh.x, atol=1e-5)


def test_crossed_limits_are_infeasible_without_a_solver_call() -> None:
    problem = QPProblem(H=np.eye(2), g=np.zeros(2), lb=np.array([1.0, 0.0]), ub=np.zeros(2))
    for name in ("quadprog", "casadi"):  # casadi would assert on lb > ub
        assert make_backend(name).solve(problem).status == "infeasible"


@pytest.mark.parametrize("name", BACKENDS)
def test_non_finite_data_is_status_nan(name: str) -> None:
    problem = QPProblem(H=np.eye(2), g=np.array([np.nan, 0.0]), C=np.eye(2), u=np.ones(2))
    r = make_backend(name).solve(problem)
    assert r.status == "nan"
    assert r.x.shape == (2,)


class _Fake(QPBackend):
    name = "fake"

    def __init__(self, raw: _Raw | Exception) -> None:
        self.raw = raw
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def _solve(self, problem: QPProblem) -> _Raw:
        if isinstance(self.raw, Exception):
            raise self.raw
        return self.raw


def test_non_finite_solution_is_never_solved() -> None:
    fake = _Fake(_Raw(np.array([np.nan, 1.0]), "solved"))
    r = fake.solve(analytic_problem_2d())
    assert r.status == "nan"
    assert not r.ok
    assert fake.resets == 1  # the warm start is dropped after a failure


def test_claimed_solution_is_checked_against_the_constraints() -> None:
    problem = QPProblem(H=np.eye(2), g=np.zeros(2), C=np.eye(2), u=np.ones(2))
    r = _Fake(_Raw(np.array([1.5, 0.0]), "solved")).solve(problem)
    assert r.status == "error"
    assert "violation" in r.message
    assert _Fake(_Raw(np.array([1.0, 0.0]), "solved")).solve(problem).status == "solved"


def test_solver_exception_becomes_status_error() -> None:
    r = _Fake(RuntimeError("boom")).solve(analytic_problem_2d())
    assert r.status == "error"
    assert "boom" in r.message
    assert np.isnan(r.x).all()


def analytic_problem_2d() -> QPProblem:
    return QPProblem(H=np.eye(2), g=-np.ones(2))


def test_unknown_backend_lists_valid_names() -> None:
    with pytest.raises(ConfigError) as info:
        make_backend("gurobi-ultra")
    message = str(info.value)
    for name in QP_BACKENDS:
        assert name in message
    assert "qpsolvers:quadprog" in message
    assert isinstance(info.value, ValueError)
    with pytest.raises(ConfigError):
        make_backend("qpsolvers:not-a-solver")


def test_problem_shape_checks_and_roundtrip(tmp_path) -> None:
    with pytest.raises(ValueError):
        QPProblem(H=np.eye(3), g=np.zeros(2))
    with pytest.raises(ValueError):
        QPProblem(H=np.eye(2), g=np.zeros(2), C=np.eye(2))  # C without limits
    problem = analytic_problem()
    path = tmp_path / "qp.npz"
    problem.save(path)
    loaded = QPProblem.load(path)
    for name in ("H", "g", "A", "b", "C", "u", "l", "lb", "ub"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(problem, name))


def test_qp_solve_error_keeps_problem_and_result() -> None:
    problem = infeasible_problem()
    result = make_backend("quadprog").solve(problem)
    err = QPSolveError(problem, result)
    assert err.problem is problem and err.result is result
    assert "infeasible" in str(err)
