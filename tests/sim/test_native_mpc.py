"""The compiled MPC (sim.native's `Mpc`) gives the Python path's numbers bit for bit."""

from dataclasses import replace

import numpy as np
import pytest

import controllers.mpc as mpc_mod
import sim.native as native
from controllers.mpc import ConvexMPC, MPCConfig
from controllers.stack import LocomotionStack, StackConfig
from sim.robot import body_inertia, load_pinocchio

pytestmark = pytest.mark.skipif(not native.available(), reason="sim.native not built")

HIPS = np.array([[0.19, 0.14, 0.0], [0.19, -0.14, 0.0], [-0.19, 0.14, 0.0], [-0.19, -0.14, 0.0]])


def _pair(cfg: MPCConfig | None = None) -> tuple[ConvexMPC, ConvexMPC]:
    cfg = MPCConfig() if cfg is None else cfg
    robot = load_pinocchio("go2")
    inertia, mass = body_inertia(robot)[0], robot.mass
    compiled = ConvexMPC(replace(cfg, native=True), mass, inertia)
    python = ConvexMPC(replace(cfg, native=False), mass, inertia)
    assert compiled.engine == "native" and python.engine == "python"
    return compiled, python


def _case(rng: np.random.Generator, N: int, contact: np.ndarray):
    x0 = np.zeros(13)
    x0[0:3] = rng.uniform(-0.2, 0.2, 3) + [0.0, 0.0, rng.uniform(-3, 3)]
    x0[3:6] = [rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.22, 0.34)]
    x0[6:12] = rng.normal(0.0, 0.4, 6)
    x0[12] = -9.81
    v = rng.uniform(-0.6, 0.6, 3)
    k = 0.03 * np.arange(1, N + 1)
    x_ref = np.tile(x0[:12], (N, 1))
    x_ref[:, 2] += rng.uniform(-1, 1) * k
    x_ref[:, 3:6] += k[:, None] * v
    x_ref[:, 9:12] = v
    feet = x0[3:6] + HIPS[None] + rng.normal(0.0, 0.05, (N, 4, 3))
    feet[:, :, 2] = rng.normal(0.0, 0.03, (N, 4))
    return x0, x_ref, feet, contact


def _same(a, b) -> bool:
    arrays = ("forces", "forces_horizon", "states_pred")
    return (
        a.status == b.status
        and a.ok == b.ok
        and a.iterations == b.iterations
        and all(np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True) for k in arrays)
        and np.array_equal(a.problem.H, b.problem.H, equal_nan=True)
        and np.array_equal(a.problem.g, b.problem.g, equal_nan=True)
    )


def _tables(rng: np.random.Generator, N: int) -> list[np.ndarray]:
    k = np.arange(N)[:, None]
    trot = ((k // 5) % 2 == 0) == np.array([True, False, False, True])
    tables = [np.ones((N, 4), bool), trot, ~trot, np.roll(trot, 3, axis=0)]
    tables += [rng.random((N, 4)) < 0.6 for _ in range(4)]
    return tables


@pytest.mark.parametrize("force_reference", ["gravity", "zero"])
def test_solve_is_the_python_paths_bit_for_bit(force_reference):
    """Every array, status and iteration count of a solve, on random states, references,
    footholds and contact tables (full stand, both trot phases, random patterns), with a
    13-column and a 12-column reference."""
    compiled, python = _pair(MPCConfig(force_reference=force_reference))
    rng = np.random.default_rng(7)
    N = compiled.cfg.horizon
    n = 0
    for _ in range(12):
        for contact in _tables(rng, N):
            x0, x_ref, feet, con = _case(rng, N, contact)
            for xr in (x_ref, np.hstack([x_ref, np.full((N, 1), -9.81)])):
                a, b = compiled.solve(x0, xr, feet, con), python.solve(x0, xr, feet, con)
                assert a.ok and _same(a, b)
                n += 1
    assert n == 12 * 8 * 2


def test_no_stance_and_a_nan_state_are_the_python_paths():
    compiled, python = _pair()
    rng = np.random.default_rng(3)
    N = compiled.cfg.horizon
    x0, x_ref, feet, _ = _case(rng, N, np.ones((N, 4), bool))
    none = np.zeros((N, 4), bool)
    a, b = compiled.solve(x0, x_ref, feet, none), python.solve(x0, x_ref, feet, none)
    assert a.ok and a.problem.n == 0 and _same(a, b)
    assert np.array_equal(a.states_pred[:, 11], b.states_pred[:, 11])  # the free fall
    bad = x0.copy()
    bad[9] = np.nan
    full = np.ones((N, 4), bool)
    a, b = compiled.solve(bad, x_ref, feet, full), python.solve(bad, x_ref, feet, full)
    assert a.status == b.status == "nan" and not a.ok and _same(a, b)
    assert not a.forces_horizon.any() and np.isnan(a.states_pred).all()


def test_other_backends_and_releases_solve_in_python(monkeypatch):
    robot = load_pinocchio("go2")
    inertia, mass = body_inertia(robot)[0], robot.mass
    assert ConvexMPC(MPCConfig(backend="daqp"), mass, inertia).engine == "python"
    assert ConvexMPC(MPCConfig(horizon=1), mass, inertia).engine == "python"
    monkeypatch.setattr(mpc_mod, "NATIVE_QUADPROG", "0.0.0")
    assert ConvexMPC(MPCConfig(), mass, inertia).engine == "python"


def test_the_contact_table_is_the_gaits_at_every_step():
    """The stack's vectorised contact table is Gait.contact at each step (the stand before
    stand_time, the gait after), across the switch."""
    stack = LocomotionStack(load_pinocchio("go2"), 0.002, StackConfig())
    rng = np.random.default_rng(0)
    t_switch = stack.cfg.stand_time
    times = [*rng.uniform(0.0, 10.0, 300), t_switch, np.nextafter(t_switch, 0.0)]
    times += [t_switch - 0.03 * k for k in range(12)]
    for t in times:
        for n, dt in ((10, 0.03), (7, 0.02)):
            want = np.empty((n, 4), bool)
            for k in range(n):
                tk = t + dt * k
                gait, tau = (stack.stand, tk) if tk < t_switch else (stack.gait, tk - t_switch)
                want[k] = gait.contact(tau)
            assert np.array_equal(stack._contact_table(t, n, dt), want)
