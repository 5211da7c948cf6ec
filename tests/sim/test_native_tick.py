"""sim.native/tick.cpp (`NominalTick`, the stack's compiled nominal tick between MPC solves)
against the stack's Python path on the same compiled parts, bit for bit: whole trials'
rows (walking, falling, a failing WBC, the suite's observers on), and which ticks it takes."""

from __future__ import annotations

import dataclasses

import pytest

from bench.spec import TrialSpec
from bench.stability import suite_observers
from bench.trial import run_trial
from controllers.stack import LocomotionStack, StackConfig
from sim import native

pytestmark = pytest.mark.skipif(not native.available(), reason="sim.native is not built")


def _rows(spec: TrialSpec, stack_cfg: StackConfig | None = None, observers=()):
    """(row with the compiled tick, row without it, ticks it ran, ticks the stack stepped,
    MPC ticks among them)."""
    seen: dict[str, object] = {}

    def count(ctx) -> None:
        stack = ctx.stack
        fast, step = stack._fast, stack.step
        assert fast is not None
        calls = {"fast": 0, "all": 0, "mpc": 0}

        class Counting:
            def tick(self, *args):
                out = fast.tick(*args)
                calls["fast"] += out is not False
                calls["mpc"] += isinstance(out, tuple)
                return out

            def finish(self, *args):
                return fast.finish(*args)

            def timing(self, t):
                return fast.timing(t)

        def counted(*args):
            calls["all"] += 1
            return step(*args)

        stack._fast, stack.step = Counting(), counted
        seen["calls"] = calls

    def python_path(ctx) -> None:
        ctx.stack._fast = None

    cfg = {} if stack_cfg is None else {"stack_cfg": stack_cfg}
    a = run_trial(spec, observers=list(observers), setup=count, **cfg)
    b = run_trial(spec, observers=[type(o)() for o in observers], setup=python_path, **cfg)
    calls = seen["calls"]
    assert isinstance(calls, dict)
    return a, b, calls["fast"], calls["all"], calls["mpc"]


@pytest.mark.parametrize(
    ("planner", "terrain", "seed", "duration"),
    [("quadsdk", "stairs", 1, 2.5), ("raibert", "stones", 0, 3.0)],
)
def test_trials_are_the_python_paths_rows(planner, terrain, seed, duration, same_rows):
    """Trials with the suite's observers (a walk up stairs, a fall on stepping stones): the
    same rows, with the compiled tick on every tick (the MPC's in two calls around the
    solve; a tick the detector judges, many while the robot falls, after its judgement in
    Python, in a second call without the detector's part)."""
    spec = TrialSpec(planner=planner, terrain=terrain, difficulty=0.5, seed=seed, duration=duration)
    fast, slow, n_fast, n_all, n_mpc = _rows(spec, observers=suite_observers())
    same_rows(fast, slow)
    assert n_fast == n_all
    mpc_ticks = -(-n_all // StackConfig().mpc_every)
    assert 0.85 * mpc_ticks < n_mpc <= mpc_ticks
    if terrain == "stones":
        assert fast["outcome"] == "fall"


def test_a_failing_wbc_falls_back_as_in_python(same_rows):
    """A WBC whose normal-force bounds cross (min above max) fails on the compiled tick:
    the stack's fallback (held torques, then damping) and its counts are the Python path's,
    up to the solver_failure that ends the trial."""
    base = StackConfig()
    cfg = dataclasses.replace(base, wbc=dataclasses.replace(base.wbc, fz_min=160.0))
    spec = TrialSpec(planner="raibert", terrain="flat", seed=0, duration=2.0)
    fast, slow, n_fast, _, _ = _rows(spec, cfg)
    same_rows(fast, slow)
    assert fast["wbc_fail"] > 0 and fast["fallback_ticks"] > 0
    assert n_fast > 0


@pytest.mark.parametrize("gait", ["trot", "stand"])
def test_timing_is_the_python_paths(gait):
    """LocomotionStack.timing compiled: contact and time to touchdown over the stand and
    the gait that follows (and a stack whose gait is the stand itself), bit for bit."""
    import numpy as np

    from sim.robot import load_pinocchio

    cfg = dataclasses.replace(StackConfig(), gait=gait)
    stack = LocomotionStack(load_pinocchio(), 0.002, cfg)
    assert stack._fast is not None
    fast = stack._fast
    for t in np.concatenate([np.linspace(0.0, 1.2, 601), [cfg.stand_time]]):
        stack._fast = fast
        a = stack.timing(float(t))
        stack._fast = None
        b = stack.timing(float(t))
        np.testing.assert_array_equal(a.contact, b.contact)
        np.testing.assert_array_equal(a.time_to_touchdown, b.time_to_touchdown)
        assert a.contact.dtype == b.contact.dtype and (a.stance_time, a.swing_time) == (
            b.stance_time,
            b.swing_time,
        )
