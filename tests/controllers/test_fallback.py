"""Failure handling: infeasible and NaN QPs trigger the named fallbacks and are counted."""

import numpy as np

from controllers.fault_detect import DetectorConfig
from controllers.mpc import MPCConfig
from controllers.qp import QPResult
from controllers.stack import LocomotionStack, StackConfig
from controllers.wbc import WBCConfig
from sim.state import Command
from sim.terrain_families import make_terrain
from sim.world import World


def _setup(cfg: StackConfig | None = None):
    world = World(make_terrain("flat", 0.0, 0))
    state = world.reset()
    stack = LocomotionStack(world.robot, world.dt, cfg or StackConfig())
    feet = state.foot_pos.copy()
    return world, state, stack, feet


def test_infeasible_wbc_qp_holds_then_damps():
    # fz_min > fz_max: every stance normal-force row has l > u, a really infeasible QP.
    cfg = StackConfig(wbc=WBCConfig(fz_min=200.0, fz_max=150.0), hold_ticks=3)
    world, state, stack, feet = _setup(cfg)
    taus, states = [], []
    for _ in range(6):
        states.append(state)
        taus.append(stack.step(state, feet, Command()))
        world.step(taus[-1])
        state = world.state()
    c = stack.counters
    assert c.wbc_fail == 6 and c.fallback_ticks >= 6 and stack.failing_ticks == 6
    # First failure before any good solve: hold the (zero) last torques, then damping.
    assert np.allclose(taus[0], 0.0) and np.allclose(taus[2], 0.0)
    for k in (3, 4, 5):  # after hold_ticks = 3: joint damping of that tick's velocities
        want = np.clip(-cfg.damping_kd * states[k].dq, -stack.tau_max, stack.tau_max)
        assert np.allclose(taus[k], want) and np.abs(want).max() > 0
    for t in taus:
        assert np.isfinite(t).all() and (np.abs(t) <= stack.tau_max + 1e-9).all()


def test_nan_wbc_solution_is_caught_and_last_torques_held(monkeypatch):
    # This test feeds the same state tick after tick (no physics in between): the fault
    # detector would read that as joints that do not move under their torques, so it is
    # switched off (an unreachable threshold).
    # The Python solve (WBCConfig.native=False: its DAQP call is replaced here); the
    # compiled one's failures are tests/sim/test_native.py's.
    cfg = StackConfig(detector=DetectorConfig(r_min=1e9), wbc=WBCConfig(native=False))
    world, state, stack, feet = _setup(cfg)
    for _ in range(5):  # some good ticks first
        tau_good = stack.step(state, feet, Command())
        world.step(tau_good)
        state = world.state()
    assert stack.counters.wbc_fail == 0
    hot = stack.wbc._hot
    monkeypatch.setattr(
        hot,
        "_daqp",
        type("D", (), {"solve": staticmethod(lambda *a: (np.full(30, np.nan), 0.0, 1, {}))}),
    )
    tau = stack.step(state, feet, Command())
    assert stack.counters.wbc_fail == 1 and stack.counters.fallback_ticks == 1
    assert np.allclose(tau, tau_good)  # "hold_torque" fallback: the last good torques
    for _ in range(stack.cfg.hold_ticks + 2):
        tau = stack.step(state, feet, Command())
    assert np.allclose(
        tau, np.clip(-stack.cfg.damping_kd * state.dq, -stack.tau_max, stack.tau_max)
    )


def test_failed_mpc_keeps_last_plan_then_static_split(monkeypatch):
    # the Python path: its QP backend is what fails here (the compiled one fails the same
    # way on a NaN state: tests/sim/test_native.py)
    cfg = StackConfig(mpc_hold=1, mpc_every=1, mpc=MPCConfig(native=False))
    world, state, stack, feet = _setup(cfg)
    stack.step(state, feet, Command())
    good = stack._plan
    assert good is not None and stack.counters.mpc_fail == 0

    def failing(problem):
        x = np.full(problem.n, np.nan)
        return QPResult(x=x, y_eq=None, z_ineq=None, status="nan", solve_time_s=0.0)

    monkeypatch.setattr(stack.mpc.backend, "solve", failing)
    stack.step(state, feet, Command())
    assert stack.counters.mpc_fail == 1 and stack._plan is good
    f = stack._current_forces(np.ones(4, bool))
    assert np.isfinite(f).all()
    stack.step(state, feet, Command())
    f = stack._current_forces(np.ones(4, bool))
    assert stack.counters.mpc_fail == 2
    assert np.allclose(f[:, 2], stack.mass * 9.81 / 4) and np.allclose(f[:, 0:2], 0.0)
    assert stack.counters.fallback_ticks > 0
