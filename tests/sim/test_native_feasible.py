"""sim.native's `Feasible` (sim/native/feasible.cpp) against bench.feasible's Python path, bit
for bit: the min-norm QP's answer and the ray LPs' margin on states of a real trial, with the
COM moved around the support (inside, on the edge, far outside), friction and torque
capacities varied (lost and locked joints), and whole trials' feasibility columns."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.feasible import (
    FeasibleConfig,
    FeasibleRegionObserver,
    ProblemBuilder,
    feasible_margin,
    is_feasible,
    native_checker,
)
from bench.spec import TrialSpec
from bench.trial import run_trial
from sim import native

pytestmark = pytest.mark.skipif(not native.available(), reason="sim.native is not built")

_ALL = np.ones(4, dtype=bool)


class _Compare:
    """Every 25th tick: the native check and the Python path on perturbed copies of the
    state's question; counts agreements by kind, collects mismatches."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.kinds: dict[str, int] = {}
        self.mismatches: list[tuple] = []

    def start(self, ctx, state) -> None:
        world = ctx.world
        mass = float(world.model.body_subtreemass[world.index.base_body])
        self.builder = ProblemBuilder(world.robot, world.terrain, ctx.stack.foot_radius, mass)
        self.native = native_checker(self.builder, 8)
        assert self.native is not None
        self.k = 0

    def on_step(self, ctx, state, cmd, plan, tau) -> None:
        self.k += 1
        if self.k % 25:
            return
        rng = self.rng
        for trial in range(6):
            com = state.com.copy()
            com[0:2] += rng.normal(0.0, (0.0, 0.05, 0.15, 0.4, 0.02, 0.1)[trial], 2)
            mu = np.full(4, 1.0) if trial < 3 else rng.uniform(0.05, 1.0, 4)
            cap = np.ones(12)
            if trial >= 4:
                cap[rng.integers(0, 12, 2)] = 0.0  # lost joints
                cap[rng.integers(0, 12)] = np.inf  # a locked one
            self._one(state, com, mu, cap)

    def _one(self, state, com, mu, cap) -> None:
        problem = self.builder.build(state, _ALL, mu, cap, True)
        for with_margin in (False, True):
            code, feas, margin = self.native.check(
                state.q_pin, state.foot_pos, state.foot_contact, com, mu, cap, with_margin
            )
            if code == 2:
                kind = "python"
            elif with_margin:
                ref = feasible_margin(problem, com[0:2], 8)
                kind = "margin"
                ok = code == 0 and ref.ok and ref.feasible and feas
                if not ok or np.float64(ref.margin).tobytes() != np.float64(margin).tobytes():
                    self.mismatches.append((with_margin, code, feas, margin, ref))
            else:
                ref = is_feasible(problem, com[0:2])
                kind = "feasible" if ref else "infeasible" if ref is False else "failed"
                want = 0 if ref is not None else 1
                if code != want or (ref is not None and feas != ref) or not math.isnan(margin):
                    self.mismatches.append((with_margin, code, feas, margin, ref))
            self.kinds[kind] = self.kinds.get(kind, 0) + 1

    def summary(self, ctx, state) -> dict:
        return {}


@pytest.mark.parametrize(
    ("terrain", "planner", "difficulty"),
    [("rough", "raibert", 0.5), ("stones", "quadsdk", 0.75)],
)
def test_check_matches_python_on_perturbed_states(terrain, planner, difficulty):
    cmp = _Compare(seed=7)
    spec = TrialSpec(terrain=terrain, difficulty=difficulty, seed=1, duration=2.0, vx=0.4,
                     planner=planner)  # fmt: skip
    run_trial(spec, observers=[cmp])
    assert not cmp.mismatches, cmp.mismatches[:3]
    # every answer occurs: feasible, infeasible, a margin, and the hand-back to Python
    assert cmp.kinds.get("feasible", 0) >= 20, cmp.kinds
    assert cmp.kinds.get("infeasible", 0) >= 10, cmp.kinds
    assert cmp.kinds.get("margin", 0) >= 20, cmp.kinds
    assert cmp.kinds.get("python", 0) >= 5, cmp.kinds


def test_non_finite_input_goes_to_python():
    cmp = _Compare(seed=0)
    spec = TrialSpec(terrain="flat", difficulty=0.0, seed=0, duration=0.06, vx=0.0)
    states = []

    class Keep:
        def start(self, ctx, state):
            cmp.start(ctx, state)

        def on_step(self, ctx, state, cmd, plan, tau):
            states.append(state)

        def summary(self, ctx, state):
            return {}

    run_trial(spec, observers=[Keep()])
    s = states[-1]
    feet = s.foot_pos.copy()
    feet[1, 0] = np.nan
    out = cmp.native.check(s.q_pin, feet, s.foot_contact, s.com, np.ones(4), np.ones(12), True)
    assert out[0] == 2


def _columns(native_on: bool, spec: TrialSpec) -> tuple[dict, list]:
    obs = FeasibleRegionObserver(FeasibleConfig(native=native_on))
    row = run_trial(spec, observers=[obs])
    lists = [obs.times, obs.feasible, obs.margin_times, obs.margins, obs.failures]
    return {k: v for k, v in row.items() if k.startswith("feasible")}, lists


def test_whole_trial_columns_identical():
    spec = TrialSpec(terrain="gaps", difficulty=0.75, seed=2, duration=3.0, vx=0.4,
                     planner="quadsdk")  # fmt: skip
    (a, la), (b, lb) = _columns(False, spec), _columns(True, spec)
    assert a.keys() == b.keys()
    for k in a:
        assert a[k] == b[k] or (math.isnan(a[k]) and math.isnan(b[k])), k
    assert np.asarray(la[3]).tobytes() == np.asarray(lb[3]).tobytes()
    assert la[:3] == lb[:3] and la[4] == lb[4]
    assert len(la[3]) > 10
