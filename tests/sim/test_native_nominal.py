"""sim.native/nominal.cpp (`Raibert`, `QuadsdkNominal`) against the planners' Python paths, bit
for bit, on the contexts of real trials (turning, pushed, on slopes and stairs) with the
commands and velocities varied so that the offset clips, and on whole trials' rows."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bench.spec import TrialSpec
from bench.trial import run_trial
from planners.raibert import RaibertPlanner
from sim import native
from sim.state import Command

pytestmark = pytest.mark.skipif(not native.available(), reason="sim.native is not built")


@pytest.mark.parametrize(
    "spec",
    [
        TrialSpec(terrain="slopes", difficulty=0.75, seed=3, duration=1.5, vx=0.5, yaw_rate=0.4),
        TrialSpec(terrain="stairs", difficulty=0.5, seed=1, duration=1.5, vx=0.4, vy=0.1),
    ],
)
def test_nominal_matches_python(plan_contexts, spec):
    assert native.libm_is_numpys(native.PLANNER_LIBM)
    ctxs = plan_contexts(spec)
    nat, py = RaibertPlanner(), RaibertPlanner(native=False)
    rng = np.random.default_rng(5)
    clipped = 0
    for ctx in ctxs[::2]:
        for _ in range(3):
            cmd = Command(*rng.normal(0.0, (0.6, 0.3, 0.8)))
            st = dataclasses.replace(ctx.state, vel=ctx.state.vel + rng.normal(0.0, 0.5, 3))
            c = dataclasses.replace(ctx, command=cmd, state=st)
            a, b = nat.nominal(c), py.nominal(c)
            assert a.tobytes() == b.tobytes(), (a, b)
            v, vd = st.vel[0:2], cmd.world_velocity(st.rpy[2])[0:2]
            raw = 0.5 * c.stance_time * v + py.cfg.k_feedback * (v - vd)
            clipped += int(np.abs(raw).max() > py.cfg.max_offset)
    assert nat._native is not None and nat._native[1] is not None
    assert clipped > 10


def test_whole_trial_rows_identical(monkeypatch, same_rows):
    spec = TrialSpec(terrain="rough", difficulty=0.5, seed=2, duration=3.0, vx=0.4)
    row_native = run_trial(spec)
    monkeypatch.setattr(RaibertPlanner, "_native_for", lambda self, terrain: None)
    row_python = run_trial(spec)
    same_rows(row_native, row_python)


@pytest.mark.parametrize("yaw_rate", [0.0, 0.6])
def test_quadsdk_nominal_matches_python(plan_contexts, yaw_rate):
    """QuadSDKPlanner._nominal_xy compiled (sim.native's `QuadsdkNominal`) against its numpy,
    straight and turning, with the commands varied (a zero yaw rate is its own branch)."""
    from planners.quadsdk import QuadSDKPlanner

    spec = TrialSpec(planner="quadsdk", terrain="stones", difficulty=0.5, seed=2, duration=1.5,
                     vx=0.4, yaw_rate=yaw_rate)  # fmt: skip
    ctxs = plan_contexts(spec)
    nat, py = QuadSDKPlanner(), QuadSDKPlanner(native=False)
    rng = np.random.default_rng(9)
    for ctx in ctxs[::3]:
        tmaps = [p.traversability(ctx.terrain) for p in (nat, py)]
        for _ in range(3):
            w = yaw_rate * rng.choice([0.0, 1.0, -2.0])
            cmd = Command(float(rng.normal(0.3, 0.3)), float(rng.normal(0.0, 0.2)), w)
            c = dataclasses.replace(ctx, command=cmd)
            a, b = nat._nominal_xy(c, tmaps[0]), py._nominal_xy(c, tmaps[1])
            assert a.shape == b.shape and a.tobytes() == b.tobytes(), (a, b)
    assert nat._nominal_native is not None and nat._nominal_native[1] is not None
