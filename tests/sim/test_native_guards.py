"""sim.native's `Guards` (sim/native/guards.cpp) against planners.guards' Python path, bit for
bit: SafetyGuards.apply on the contexts of a real trial with footholds moved to every case
the guards handle (inside, across the sagittal plane, out of reach sideways, below the reach,
straight under a hip, too close, coincident, a guarded subset), and whole trials' rows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.spec import TrialSpec
from bench.trial import run_trial
from planners.guards import SafetyGuards
from sim import native

pytestmark = pytest.mark.skipif(not native.available(), reason="sim.native is not built")


def _contexts(plan_contexts, terrain: str, planner: str) -> list:
    spec = TrialSpec(terrain=terrain, difficulty=0.75, seed=4, duration=1.5, vx=0.5,
                     planner=planner)  # fmt: skip
    return plan_contexts(spec)[60:]


def _cases(rng: np.random.Generator, ctx) -> list[tuple[np.ndarray, np.ndarray | None]]:
    st = ctx.state
    hips = st.pos + (st.R @ ctx.hips_body.T).T
    hips[:, 2] = st.foot_pos[:, 2]
    out = []
    for kind in range(8):
        f = hips + rng.normal(0.0, (0.02, 0.08, 0.3, 0.05, 0.02, 0.02, 0.02, 0.1)[kind], (4, 3))
        if kind == 3:  # across the plane
            f[:, 1] = st.pos[1] - (f[:, 1] - st.pos[1])
        if kind == 4:  # below or above the reach
            f[:, 2] += rng.choice([-0.6, -0.3, 0.25], 4)
        if kind == 5:  # a pair too close, one coincident
            f[1, 0:2] = f[0, 0:2] + rng.normal(0.0, 0.02, 2)
            f[3] = f[2]
        if kind == 6:  # straight under a hip (xy of its body-frame hip)
            f[:, 0:2] = hips[:, 0:2]
        legs = None if kind < 7 else rng.random(4) < 0.5
        out.append((f, legs))
    return out


def _same(a, b) -> bool:
    return (
        np.asarray(a.footholds).tobytes() == np.asarray(b.footholds).tobytes()
        and (a.clamps, a.scalings, a.workspace_clamps, a.side_clamps, a.clearance_pushes)
        == (b.clamps, b.scalings, b.workspace_clamps, b.side_clamps, b.clearance_pushes)
        and (a.residual_scale == b.residual_scale)
        and (a.margin == b.margin or (math.isnan(a.margin) and math.isnan(b.margin)))
    )


@pytest.mark.parametrize(("terrain", "planner"), [("stones", "quadsdk"), ("stairs", "raibert")])
def test_apply_matches_python(plan_contexts, terrain, planner):
    assert native.libm_is_numpys(native.PLANNER_LIBM)
    ctxs = _contexts(plan_contexts, terrain, planner)
    nat, py = SafetyGuards("go2"), SafetyGuards("go2", native=False)
    rng = np.random.default_rng(3)
    counts = np.zeros(3, dtype=int)
    n = 0
    for ctx in ctxs[::3]:
        for f, legs in _cases(rng, ctx):
            a, b = nat.apply(ctx, f, np.ones((4, 3)), legs), py.apply(ctx, f, np.ones((4, 3)), legs)
            assert _same(a, b), (f, legs, a, b)
            assert np.asarray(a.residual).tobytes() == np.asarray(b.residual).tobytes()
            counts += (a.side_clamps, a.workspace_clamps, a.clearance_pushes)
            n += 1
    assert nat._native is not None and nat._native[1] is not None  # the compiled path ran
    assert n > 100 and (counts > 20).all(), counts  # every guard acted, many times


def test_whole_trial_rows_identical(monkeypatch, same_rows):
    spec = TrialSpec(terrain="stones", difficulty=0.75, seed=2, duration=3.0, vx=0.4,
                     planner="quadsdk")  # fmt: skip
    calls = []
    compiled = SafetyGuards._native_apply

    def counted(self, *args):
        out = compiled(self, *args)
        calls.append(out is not None)
        return out

    monkeypatch.setattr(SafetyGuards, "_native_apply", counted)
    row_native = run_trial(spec)
    assert calls and all(calls)
    monkeypatch.setattr(SafetyGuards, "_native_apply", lambda self, *args: None)
    row_python = run_trial(spec)
    same_rows(row_native, row_python)


@pytest.mark.parametrize(("terrain", "planner"), [("stones", "quadsdk"), ("slopes", "raibert")])
def test_feasible_matches_python(plan_contexts, terrain, planner):
    ctxs = _contexts(plan_contexts, terrain, planner)
    nat, py = SafetyGuards("go2"), SafetyGuards("go2", native=False)
    rng = np.random.default_rng(11)
    seen = np.zeros(2, dtype=int)
    for ctx in ctxs[::4]:
        st = ctx.state
        hips = st.pos + (st.R @ ctx.hips_body.T).T
        for k, spread, tol in ((1, 0.1, 0.005), (7, 0.25, 0.0), (81, 0.3, 0.005)):
            pts = hips[:, None, :] + rng.normal(0.0, spread, (4, k, 3))
            pts[..., 2] = st.foot_pos[:, None, 2] + rng.normal(0.0, 0.15, (4, k))
            a, b = nat.feasible(ctx, pts, tol), py.feasible(ctx, pts, tol)
            assert a.dtype == b.dtype and a.shape == b.shape and (a == b).all()
            seen += (int(a.sum()), int((~a).sum()))
    assert (seen > 100).all(), seen  # both answers, many times


def test_libm_check_is_per_function():
    """The planners' compiled parts need numpy's cos, sin and hypot to be libm's, not its
    arctan (vectorised on AVX-512 CPUs, where it differs in the last bit): the check over all
    four is the conjunction of the per-function ones; an unknown name is refused."""
    each = {name: native.libm_is_numpys((name,)) for name in native.LIBM}
    assert native.libm_is_numpys() == all(each.values())
    assert native.libm_is_numpys(native.PLANNER_LIBM) == all(each[n] for n in native.PLANNER_LIBM)
    assert "arctan" not in native.PLANNER_LIBM
    with pytest.raises(ValueError, match="valid: cos, sin, hypot, arctan"):
        native.libm_is_numpys(("tan",))
