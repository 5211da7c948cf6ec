"""Tests of the convex MPC on Go2-like parameters."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from controllers.exceptions import ConfigError, ShapeError
from controllers.mpc import ConvexMPC, MPCConfig, MPCSolution, rot_z

MASS = 16.085  # [kg], example-robot-data Go2
INERTIA = np.diag([0.166, 0.501, 0.562])  # [kg m²] about the COM, stand pose
COM_HEIGHT = 0.28  # [m]
FEET_XY = np.array([[0.1934, 0.142], [0.1934, -0.142], [-0.1934, 0.142], [-0.1934, -0.142]])
G = 9.81
N = 10
DT = 0.03
FL, FR, RL, RR = range(4)


def stand_state() -> np.ndarray:
    x = np.zeros(13)
    x[5] = COM_HEIGHT
    x[12] = -G
    return x


def feet_on_ground(com_xy: np.ndarray | None = None) -> np.ndarray:
    feet = np.zeros((N, 4, 3))
    feet[:, :, :2] = FEET_XY + (0.0 if com_xy is None else com_xy)
    return feet


def trot_contact() -> np.ndarray:
    """Diagonal pairs alternating every 5 steps: FL+RR, then FR+RL."""
    contact = np.zeros((N, 4), dtype=bool)
    contact[:5, [FL, RR]] = True
    contact[5:, [FR, RL]] = True
    return contact


def forward_reference(x0: np.ndarray, v: float) -> np.ndarray:
    x_ref = np.tile(x0[:12], (N, 1))
    x_ref[:, 9] = v
    x_ref[:, 3] = x0[3] + v * DT * np.arange(1, N + 1)
    return x_ref


def assert_friction(sol: MPCSolution, cfg: MPCConfig, tol: float = 1e-5) -> None:
    f = sol.forces_horizon
    assert np.all(np.abs(f[..., 0]) <= cfg.mu * f[..., 2] + tol)
    assert np.all(np.abs(f[..., 1]) <= cfg.mu * f[..., 2] + tol)
    assert np.all(f[..., 2] >= -tol)
    assert np.all(f[..., 2] <= cfg.fz_max + tol)


@pytest.fixture(scope="module")
def mpc() -> ConvexMPC:
    return ConvexMPC(MPCConfig(horizon=N, dt=DT), MASS, INERTIA)


# ------------------------------------------------------------------------------------------
# The fast condensation against a slow textbook one (scipy expm, explicit block products)
# ------------------------------------------------------------------------------------------


def textbook_qp(cfg, mass, inertia, x0, x_ref, feet, contact):
    """Condensed MPC written the long way: expm per step, B_qp blocks by matrix products."""
    n_steps = len(x_ref)
    yaw = np.arctan2(np.sin(x_ref[:, 2]).sum(), np.cos(x_ref[:, 2]).sum())
    c, s = np.cos(yaw), np.sin(yaw)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    I_world = Rz @ inertia @ Rz.T
    A = np.zeros((13, 13))
    A[0:3, 6:9] = Rz.T
    A[3:6, 9:12] = np.eye(3)
    A[11, 12] = 1.0
    x = np.append(x0[:12], -cfg.gravity)
    Ad, Bd = [], []
    for k in range(n_steps):
        com = x[3:6] if k == 0 else x_ref[k - 1, 3:6]
        Bc = np.zeros((13, 12))
        for i in range(4):
            r = feet[k, i] - com
            skew = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
            Bc[6:9, 3 * i : 3 * i + 3] = np.linalg.solve(I_world, skew)
            Bc[9:12, 3 * i : 3 * i + 3] = np.eye(3) / mass
        aug = np.zeros((25, 25))
        aug[:13, :13] = A * cfg.dt
        aug[:13, 13:] = Bc * cfg.dt
        E = scipy.linalg.expm(aug)
        Ad.append(E[:13, :13])
        Bd.append(E[:13, 13:])
    A_qp = np.zeros((13 * n_steps, 13))
    B_qp = np.zeros((13 * n_steps, 12 * n_steps))
    P = np.eye(13)
    for k in range(n_steps):
        P = Ad[k] @ P
        A_qp[13 * k : 13 * k + 13] = P
        for j in range(k + 1):
            T = np.eye(13)
            for step in range(j + 1, k + 1):
                T = Ad[step] @ T
            B_qp[13 * k : 13 * k + 13, 12 * j : 12 * j + 12] = T @ Bd[j]
    cols = np.flatnonzero(np.repeat(contact.reshape(-1), 3))
    B = B_qp[:, cols]
    S = np.diag(np.tile(np.append(cfg.Q, 0.0), n_steps))
    X_ref = np.hstack([x_ref[:, :12], np.full((n_steps, 1), -cfg.gravity)]).reshape(-1)
    H = 2 * (B.T @ S @ B + cfg.R * np.eye(cols.size))
    g = 2 * B.T @ S @ (A_qp @ x - X_ref)
    if cfg.force_reference == "gravity":
        U_g = np.zeros((n_steps, 4, 3))
        U_g[..., 2] = contact * (mass * cfg.gravity / np.maximum(contact.sum(1), 1))[:, None]
        g -= 2 * cfg.R * U_g.reshape(-1)[cols]
    return H, g, A_qp @ x, B, cols


@pytest.mark.parametrize("force_reference", ["zero", "gravity"])
def test_condensation_matches_textbook(force_reference: str) -> None:
    rng = np.random.default_rng(0)
    cfg = MPCConfig(horizon=N, dt=DT, force_reference=force_reference)
    inertia = INERTIA.copy()
    inertia[0, 1] = inertia[1, 0] = 0.02  # off-diagonal terms must be handled too
    mpc = ConvexMPC(cfg, MASS, inertia)
    x0 = stand_state() + 0.1 * rng.standard_normal(13)
    x0[2] = 0.7
    x_ref = 0.1 * rng.standard_normal((N, 12))
    x_ref[:, 2] = 0.6 + 0.03 * np.arange(N)
    feet = 0.2 * rng.standard_normal((N, 4, 3))
    contact = rng.random((N, 4)) < 0.6
    cond = mpc.condense(x0, x_ref, feet, contact)
    H, g, free, B, cols = textbook_qp(cfg, MASS, inertia, x0, x_ref, feet, contact)
    np.testing.assert_array_equal(cond.columns, cols)
    # 1e-10 of the largest entry: the two products sum in different orders, and how far their
    # last bits part depends on the BLAS kernel and its threads (a 1e-12 bound failed once in a
    # full run on a loaded machine and passed alone)
    np.testing.assert_allclose(cond.problem.H, H, rtol=0, atol=1e-10 * np.abs(H).max())
    np.testing.assert_allclose(cond.problem.g, g, rtol=0, atol=1e-10 * np.abs(g).max())
    np.testing.assert_allclose(cond.free_response.reshape(-1), free, atol=1e-12)
    u = 20.0 * rng.standard_normal(cols.size)
    np.testing.assert_allclose(mpc.predict(cond, u).reshape(-1), free + B @ u, atol=1e-10)


# ------------------------------------------------------------------------------------------
# Behaviour
# ------------------------------------------------------------------------------------------


def test_static_stance_carries_the_weight(mpc: ConvexMPC) -> None:
    x0 = stand_state()
    sol = mpc.solve(x0, np.tile(x0[:12], (N, 1)), feet_on_ground(), np.ones((N, 4), bool))
    assert sol.ok and sol.status == "solved"
    total = sol.forces.sum(axis=0)
    weight = MASS * G
    assert abs(total[2] - weight) < 0.01 * weight
    assert np.all(np.abs(total[:2]) < 0.01 * weight)
    assert np.all(sol.forces[:, 2] > 0.2 * weight / 4)  # every foot carries a share
    assert_friction(sol, mpc.cfg)
    # Holding the weight keeps the body where it is.
    np.testing.assert_allclose(sol.states_pred[:, 3:6], np.tile(x0[3:6], (N, 1)), atol=2e-3)


def test_trot_accelerates_forward_on_stance_legs_only(mpc: ConvexMPC) -> None:
    x0 = stand_state()
    contact = trot_contact()
    sol = mpc.solve(x0, forward_reference(x0, 0.5), feet_on_ground(), contact)
    assert sol.ok
    swing = ~contact
    assert np.all(sol.forces_horizon[swing] == 0.0)
    assert np.all(sol.forces_horizon[contact][:, 2] > 1.0)
    assert_friction(sol, mpc.cfg)
    assert sol.forces[:, 0].sum() > 1.0  # net push forwards, from rest towards 0.5 m/s
    assert np.all(sol.forces[[FR, RL]] == 0.0)
    assert sol.states_pred[-1, 9] > 0.2  # predicted forward speed builds up
    assert sol.forces.shape == (4, 3) and sol.forces_horizon.shape == (N, 4, 3)
    assert sol.problem.n == 3 * int(contact.sum())


def test_planned_footholds_change_the_forces(mpc: ConvexMPC) -> None:
    x0 = stand_state()
    x_ref = forward_reference(x0, 0.5)
    contact = trot_contact()
    feet = feet_on_ground()
    base = mpc.solve(x0, x_ref, feet, contact)
    moved = feet.copy()
    moved[5:, [FR, RL], 0] += 0.1  # the next stance pair lands 10 cm further forward
    other = mpc.solve(x0, x_ref, moved, contact)
    assert base.ok and other.ok
    change = np.abs(other.forces_horizon - base.forces_horizon)
    assert change[5:].max() > 1.0  # [N]
    # Swing-leg entries are ignored: garbage there changes nothing.
    junk = feet.copy()
    junk[~contact] = np.nan
    same = mpc.solve(x0, x_ref, junk, contact)
    np.testing.assert_allclose(same.forces_horizon, base.forces_horizon, atol=1e-9)


def test_rotating_the_world_rotates_the_forces(mpc: ConvexMPC) -> None:
    """The yaw linearisation is exact for a pure yaw: rotate everything, get rotated forces."""
    psi = 1.1
    Rz = rot_z(psi)
    x0 = stand_state()
    x0[9:12] = [0.2, 0.05, 0.0]
    x_ref = forward_reference(x0, 0.5)
    feet = feet_on_ground()
    contact = trot_contact()
    base = mpc.solve(x0, x_ref, feet, contact)

    def rotate(x: np.ndarray) -> np.ndarray:
        y = x.copy()
        for sl in (slice(3, 6), slice(6, 9), slice(9, 12)):
            y[..., sl] = x[..., sl] @ Rz.T
        y[..., 2] = x[..., 2] + psi
        return y

    turned = mpc.solve(rotate(x0), rotate(x_ref), feet @ Rz.T, contact)
    assert base.ok and turned.ok
    np.testing.assert_allclose(turned.forces_horizon, base.forces_horizon @ Rz.T, atol=1e-4)


BACKENDS = ["quadprog", "daqp", "proxsuite", "osqp", "casadi", "qpsolvers:daqp"]
BACKENDS += ["qpsolvers:quadprog"]


def hard_problem() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A trot from rest to 1 m/s with a yaw error: friction and f_z ≥ 0 rows are active."""
    x0 = stand_state()
    x0[0:3] = [0.05, -0.04, 0.1]
    x0[6:9] = [0.2, -0.3, 0.4]
    x_ref = forward_reference(x0, 1.0)
    x_ref[:, 2] = 0.0
    feet = feet_on_ground()
    feet[5:, [FR, RL], 0] += 0.08
    return x0, x_ref, feet, trot_contact()


def test_all_backends_agree_on_an_mpc_problem() -> None:
    cfg = MPCConfig(horizon=N, dt=DT, mu=0.3)
    reference = ConvexMPC(cfg, MASS, INERTIA).solve(*hard_problem())
    assert reference.ok
    U = reference.forces_horizon
    f = U[trot_contact()]
    active = np.isclose(np.abs(f[:, :2]), cfg.mu * f[:, 2:3], atol=1e-4).sum()
    active += np.isclose(f[:, 2], 0.0, atol=1e-4).sum()
    assert active >= 1  # the problem exercises the constraints
    for name in BACKENDS:
        sol = ConvexMPC(dataclasses.replace(cfg, backend=name), MASS, INERTIA).solve(
            *hard_problem()
        )
        assert sol.ok, (name, sol.status)
        err = np.linalg.norm(sol.forces_horizon - U) / np.linalg.norm(U)
        assert err < 1e-3, (name, err)


@pytest.mark.parametrize("name", ["proxsuite", "osqp", "casadi", "daqp"])
def test_warm_started_backends_follow_a_gait_stream(name: str) -> None:
    """Persistent workspaces stay right while the contact table rolls (same QP size).

    ProxSuite's WARM_START_WITH_PREVIOUS_RESULT stalled on exactly this stream.
    """
    cfg = MPCConfig(horizon=N, dt=DT)
    warm = ConvexMPC(dataclasses.replace(cfg, backend=name), MASS, INERTIA)
    fresh = ConvexMPC(cfg, MASS, INERTIA)
    rng = np.random.default_rng(1)
    for k in range(10):
        x0 = stand_state()
        x0[9] = 0.3 + 0.2 * rng.random()
        x0[6:9] = 0.1 * rng.standard_normal(3)
        args = (x0, forward_reference(x0, 0.5), feet_on_ground(), np.roll(trot_contact(), -k, 0))
        a, b = warm.solve(*args), fresh.solve(*args)
        assert a.ok, (name, k, a.status)
        err = np.linalg.norm(a.forces_horizon - b.forces_horizon)
        assert err < 1e-3 * np.linalg.norm(b.forces_horizon), (name, k, err)


# ------------------------------------------------------------------------------------------
# Failure as data, configuration, shapes
# ------------------------------------------------------------------------------------------


def test_nan_state_is_a_failed_solution_not_an_exception(mpc: ConvexMPC) -> None:
    x0 = stand_state()
    x0[9] = np.nan
    sol = mpc.solve(x0, np.tile(stand_state()[:12], (N, 1)), feet_on_ground(), trot_contact())
    assert not sol.ok and sol.status == "nan"
    assert np.all(sol.forces == 0.0) and np.all(np.isfinite(sol.forces_horizon))
    assert np.isnan(sol.states_pred).all()


def test_flight_phase_has_nothing_to_solve(mpc: ConvexMPC) -> None:
    x0 = stand_state()
    sol = mpc.solve(x0, np.tile(x0[:12], (N, 1)), feet_on_ground(), np.zeros((N, 4), bool))
    assert sol.ok and sol.problem.n == 0
    assert np.all(sol.forces_horizon == 0.0)
    assert sol.states_pred[-1, 11] == pytest.approx(-G * N * DT)  # free fall


@pytest.mark.parametrize(
    "change",
    [
        {"horizon": 0},
        {"dt": 0.0},
        {"Q": (1.0,) * 11},
        {"R": 0.0},
        {"mu": -0.1},
        {"fz_min": 10.0, "fz_max": 5.0},
        {"force_reference": "one"},
        {"backend": "not-a-solver"},
    ],
)
def test_bad_config_is_rejected(change: dict) -> None:
    with pytest.raises(ConfigError):
        MPCConfig(**change)


def test_bad_shapes_are_rejected(mpc: ConvexMPC) -> None:
    x0 = stand_state()
    x_ref = np.tile(x0[:12], (N, 1))
    feet, contact = feet_on_ground(), trot_contact()
    with pytest.raises(ShapeError):
        mpc.solve(x0[:5], x_ref, feet, contact)
    with pytest.raises(ShapeError):
        mpc.solve(x0, x_ref[:-1], feet, contact)
    with pytest.raises(ShapeError):
        mpc.solve(x0, x_ref, feet[:, :3], contact)
    with pytest.raises(ShapeError):
        mpc.solve(x0, x_ref, feet, contact[:, :2])
    with pytest.raises(ConfigError):
        ConvexMPC(MPCConfig(), -1.0, INERTIA)
    with pytest.raises(ConfigError):
        ConvexMPC(MPCConfig(), MASS, -INERTIA)


def test_patterns_are_shared_per_configuration_and_change_nothing():
    """Two MPCs of one configuration and mass share their contact-table patterns (a trial
    reuses those its process built before); another configuration has its own; a solve on a
    warm pattern is the cold solve bit for bit."""
    import controllers.mpc as mpc_mod

    cfg = MPCConfig()
    inertia = np.diag([0.1, 0.25, 0.3])
    mpc_mod._PATTERNS.clear()
    a, b = ConvexMPC(cfg, 15.0, inertia), ConvexMPC(cfg, 15.0, inertia)
    other = ConvexMPC(dataclasses.replace(cfg, fz_max=cfg.fz_max + 1.0), 15.0, inertia)
    heavier = ConvexMPC(cfg, 16.0, inertia)
    assert a._patterns is b._patterns
    assert other._patterns is not a._patterns and heavier._patterns is not a._patterns
    n = cfg.horizon
    x0 = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.28, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0])
    x_ref = np.tile(x0, (n, 1))
    feet = np.tile(np.array([[0.2, 0.15, 0.0], [0.2, -0.15, 0.0], [-0.2, 0.15, 0.0],
                             [-0.2, -0.15, 0.0]]), (n, 1, 1))  # fmt: skip
    contact = np.zeros((n, 4), dtype=bool)
    contact[:, [0, 3]] = np.arange(n)[:, None] % 6 < 3
    contact[:, [1, 2]] = ~contact[:, [0, 3]]
    cold = a.solve(x0, x_ref, feet, contact)
    assert len(a._patterns) == 1 and len(other._patterns) == 0
    warm = b.solve(x0, x_ref, feet, contact)
    assert len(b._patterns) == 1
    np.testing.assert_array_equal(cold.forces_horizon, warm.forces_horizon)
    np.testing.assert_array_equal(cold.states_pred, warm.states_pred)
    assert cold.ok and warm.ok
