"""sim.native/episode.cpp (`run_ticks`, the episode's ticks from a planner call up to the next
in one compiled call, the MPC's solves and the off-course tests called back) against
`Episode.step` tick by tick, bit for bit: whole trials' rows (walking, falling, a failing WBC,
a failing MPC, going off course, a path, the suite's observers on), what an observer sees of
the episode, stack, its MPC plan, detector, world and course at every tick, and which ticks it
takes."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from bench.spec import TrialSpec
from bench.stability import suite_observers
from bench.trial import run_trial
from controllers.fault_detect import DetectorConfig
from controllers.stack import StackConfig
from sim import native
from sim.state import Command

pytestmark = pytest.mark.skipif(not native.available(), reason="sim.native is not built")


class Seen:
    """An observer that keeps, every tick, what the Python objects around it hold."""

    def __init__(self) -> None:
        self.rows: list[tuple[Any, ...]] = []

    def start(self, ctx, state) -> None:
        self.ctx = ctx

    def on_step(self, ctx, state, cmd, plan, tau) -> None:
        ep, stack, world = ctx.episode, ctx.stack, ctx.world
        det, course = stack.detector, ctx.course
        sol, counters = stack._plan, stack.counters
        self.rows.append(
            (
                ep.tick, ep.state is state, state.t, stack._tick, stack._wbc_bad,
                stack.counters.fallback_ticks, tuple(stack._last_tau),
                stack._footholds is plan.footholds,
                det._t, det._have, det._feet_only, world.diverged, world.terrain_impulse,
                None if course is None else (course._x, course._y, course._yaw, course._arc,
                                             course._since_vertex, course.expected_m, course._n),
                tuple(tau), plan.footholds.tobytes(),
                None if sol is None else (sol.forces_horizon.tobytes(), sol.states_pred.tobytes()),
                stack._plan_tick, stack._mpc_bad, counters.mpc_solves, counters.mpc_fail,
                len(counters.mpc_ms),
            )
        )  # fmt: skip

    def summary(self, ctx, state) -> dict[str, Any]:
        return {}


def _both(
    spec: TrialSpec,
    stack_cfg: StackConfig | None = None,
    suite: bool = False,
    drive: Any = None,
    patch: Any = None,
):
    """(row, observed, compiled ticks) with the compiled stretches, then the same without;
    `patch(ctx)` is called on each trial's context before it runs."""
    out = []
    for compiled in (True, False):
        seen = Seen()
        ticks0 = native.module().stretch_clock()[3]

        def setup(ctx, compiled=compiled) -> None:
            ctx.episode.compiled_stretches = compiled
            ctx.world.track_terrain_load(True)  # the impulse is written back tick by tick
            if patch is not None:
                patch(ctx)

        observers = [*(suite_observers() if suite else ()), seen]
        cfg = {} if stack_cfg is None else {"stack_cfg": stack_cfg}
        row = run_trial(spec, observers=observers, setup=setup, drive=drive, **cfg)
        out.append((row, seen.rows, native.module().stretch_clock()[3] - ticks0))
    return out


@pytest.mark.parametrize(
    ("planner", "terrain", "difficulty", "seed", "duration", "outcome"),
    [
        ("raibert", "rough", 0.3, 0, 3.0, "success"),
        ("quadsdk", "stairs", 0.5, 1, 2.5, None),
        ("raibert", "stones", 0.5, 0, 3.0, "fall"),
        ("raibert", "flat", 0.5, 1, 5.0, None),  # two pushes: the ticks between them compiled
    ],
)
def test_trials_and_what_observers_see_are_the_step_loops(
    planner, terrain, difficulty, seed, duration, outcome, same_rows
):
    """A walk, a climb, a fall and a pushed walk with the suite's observers: the same rows,
    and at every tick the same episode, stack, detector, world and course; most ticks
    compiled."""
    spec = TrialSpec(
        planner=planner, terrain=terrain, difficulty=difficulty, seed=seed, duration=duration
    )
    (a, seen_a, n_a), (b, seen_b, n_b) = _both(spec, suite=True)
    same_rows(a, b)
    assert seen_a == seen_b
    ticks = len(seen_a)
    # all but the first tick and those the pushes act on (the ticks the fault detector
    # judges call the stack back from the compiled loop, as when falling over stones)
    assert n_b == 0 and n_a > 0.9 * ticks
    if outcome is not None:
        assert a["outcome"] == outcome
    if terrain == "flat":
        assert a["faults_occurred"] == 0 and "push2" in (a["disturbance_desc"] or "")


def test_a_failing_wbc_is_finished_by_the_python_path(same_rows):
    """A WBC whose normal-force bounds cross fails inside a compiled stretch: the fallback
    (held torques, then damping), its counts and the solver_failure that ends the trial are
    the step loop's."""
    base = StackConfig()
    cfg = dataclasses.replace(base, wbc=dataclasses.replace(base.wbc, fz_min=160.0))
    spec = TrialSpec(planner="raibert", terrain="flat", seed=0, duration=2.0)
    (a, seen_a, _), (b, seen_b, _) = _both(spec, cfg)
    same_rows(a, b)
    assert seen_a == seen_b
    assert a["outcome"] == "solver_failure" and a["wbc_fail"] > 0


def test_failing_mpc_solves_inside_a_stretch_are_the_step_loops(same_rows):
    """Every third MPC solve reported failed (the stack keeps its last plan, counts the
    fallback ticks, then splits the weight statically): the same counts, plans and rows."""

    def patch(ctx) -> None:
        stack = ctx.stack
        solve, calls = stack.mpc.solve, [0]

        def failing(*args):
            sol = solve(*args)
            calls[0] += 1
            return dataclasses.replace(sol, ok=False) if calls[0] % 3 == 0 else sol

        stack.mpc.solve = failing

    cfg = StackConfig(mpc_hold=1)
    spec = TrialSpec(planner="raibert", terrain="rough", difficulty=0.2, seed=1, duration=2.5)
    (a, seen_a, n_a), (b, seen_b, _) = _both(spec, cfg, patch=patch)
    same_rows(a, b)
    assert seen_a == seen_b and n_a > 0.9 * len(seen_a)
    assert a["mpc_fail"] > 5 and a["fallback_ticks"] > 0


def test_a_fault_the_detector_finds_inside_a_stretch_is_the_step_loops(same_rows):
    """A detector made jumpy (a 0.5 N m residual, two ticks) finds a fault on a healthy walk
    while judging a tick of a compiled stretch: the three-legged mode starts on the same tick
    and the Python path takes over from the next, as in the step loop."""
    cfg = StackConfig(detector=DetectorConfig(r_min=0.5, max_capacity=10.0, persist=2))
    spec = TrialSpec(planner="raibert", terrain="rough", difficulty=0.3, seed=1, duration=3.0)
    stacks: list[Any] = []
    (a, seen_a, n_a), (b, seen_b, _) = _both(spec, cfg, patch=lambda ctx: stacks.append(ctx.stack))
    same_rows(a, b)
    assert seen_a == seen_b
    compiled, stepped = stacks
    assert compiled.detector.detected == stepped.detector.detected is not None
    assert compiled.three is not None and stepped.three is not None
    t_found = compiled.counters.fault_detected_t
    assert t_found == stepped.counters.fault_detected_t
    assert 0.5 * len(seen_a) < n_a < len(seen_a) - 50  # up to the fault, then the Python path


def test_going_off_course_is_the_step_loops(same_rows):
    """Driven sideways under a forward command: the off-course test (called back after every
    fifth tick) ends both the same way on the same tick."""
    spec = TrialSpec(terrain="flat", duration=4.0, vx=0.5)
    (a, seen_a, n_a), (b, seen_b, _) = _both(spec, drive=lambda c: Command(0.0, 0.5, 0.0))
    same_rows(a, b)
    assert seen_a == seen_b and n_a > 0.9 * len(seen_a)
    assert a["outcome"] == "off_course"


def test_a_path_trial_is_the_step_loops(same_rows):
    """A path trial (the follower's command between planner calls, no commanded course)."""
    spec = TrialSpec(planner="raibert", terrain="flat", seed=3, duration=3.0, path="square")
    (a, seen_a, n_a), (b, seen_b, _) = _both(spec)
    same_rows(a, b)
    assert seen_a == seen_b and n_a > 0


def test_advance_is_step_called_n_times():
    """Episode.advance(n) stops after n ticks (a policy step's 25), as n calls of step do."""
    from bench.trial import terrain_for
    from episode.loop import Episode
    from planners import make_planner

    spec = TrialSpec(terrain="rough", difficulty=0.3, seed=0, duration=1.0)
    eps = [
        Episode(terrain_for(spec), make_planner("raibert"), seed=0, duration=1.0,
                command=Command(0.4, 0.0, 0.0))
        for _ in range(2)
    ]  # fmt: skip
    a, b = eps
    for _ in range(8):
        a.advance(25)
        for _ in range(25):
            b.step()
        assert a.tick == b.tick
        np.testing.assert_array_equal(a.state.q_pin, b.state.q_pin)
        np.testing.assert_array_equal(a.state.v_pin, b.state.v_pin)
    assert a.advance(1000) == b.run() == "time_limit"
    assert a.tick == b.tick == a.n_ticks
