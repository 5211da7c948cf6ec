"""episode.Episode: the one loop that bench.trial and the training env both drive."""

import numpy as np
import pytest

import bench.trial
import policies.env
from bench.spec import TrialSpec
from bench.trial import run_trial
from episode import PLAN_EVERY, SOLVER_FAILURE_TICKS, Episode, Limits
from planners.base import FootholdPlan, FootstepPlanner
from planners.exceptions import PlannerError
from planners.guards import GuardConfig
from planners.raibert import RaibertPlanner
from policies.env import EnvConfig, ResidualFootstepEnv
from sim.terrain_families import TerrainConfig, make_terrain

NO_GUARDS = GuardConfig(workspace=False, side=False, clearance=False, support=False)


def test_the_loop_constants_are_defined_once():
    assert bench.trial.PLAN_EVERY is PLAN_EVERY and policies.env.PLAN_EVERY is PLAN_EVERY
    assert bench.trial.SOLVER_FAILURE_TICKS is SOLVER_FAILURE_TICKS
    tc = policies.env.TerminationConfig()
    lim = Limits()
    assert tc.solver_failure_ticks == lim.solver_failure_ticks
    assert tc.field_edge == lim.course_edge
    assert (tc.min_base_clearance, tc.max_tilt) == (lim.min_base_clearance, lim.max_tilt)


def test_env_with_a_zero_residual_runs_the_benchmark_trial_tick_for_tick():
    """The env (residual planner, zero action, guards and swing hold off, the benchmark's
    field) and bench.trial with the raibert planner: the same torques and footholds at every
    tick, bit for bit, and the same final state."""
    cfg = EnvConfig(terrain=TerrainConfig(), guards=NO_GUARDS, freeze_after=1.0, episode_time=1.0)
    env = ResidualFootstepEnv(cfg)
    opts = {"terrain": "rough", "difficulty": 0.4, "terrain_seed": 5, "command": (0.4, 0.0, 0.0)}
    env.reset(seed=0, options=opts)
    env_ticks: list[tuple[np.ndarray, np.ndarray]] = []
    env.episode_loop.on_step = lambda st, cmd, plan, tau: env_ticks.append(
        (tau.copy(), plan.footholds.copy())
    )
    term = trunc = False
    while not (term or trunc):
        _, _, term, trunc, info = env.step(np.zeros(12))
    assert info["termination"] == "time_limit"

    trial_ticks: list[tuple[np.ndarray, np.ndarray]] = []
    final = {}

    class Record:
        def start(self, ctx, state):
            pass

        def on_step(self, ctx, state, cmd, plan, tau):
            trial_ticks.append((tau.copy(), plan.footholds.copy()))

        def summary(self, ctx, state):
            final["state"] = state
            return {}

    spec = TrialSpec(planner="raibert", terrain="rough", difficulty=0.4, seed=5, vx=0.4)
    spec = TrialSpec(**{**spec.to_dict(), "duration": 1.0, "faults": ()})
    row = run_trial(spec, observers=[Record()])
    assert row["duration_s"] == pytest.approx(1.0)
    assert len(trial_ticks) == len(env_ticks) == 500
    for (tau_t, fh_t), (tau_e, fh_e) in zip(trial_ticks, env_ticks, strict=True):
        np.testing.assert_array_equal(fh_t, fh_e)
        np.testing.assert_array_equal(tau_t, tau_e)
    np.testing.assert_array_equal(final["state"].pos, env.state.pos)
    np.testing.assert_array_equal(final["state"].vel, env.state.vel)


class _Bad(FootstepPlanner):
    name = "bad"

    def __init__(self, what: str) -> None:
        self.what = what
        self.prior = RaibertPlanner()

    def plan(self, ctx):
        if self.what == "raise":
            raise RuntimeError("boom")
        fh = self.prior.plan(ctx).footholds
        if self.what == "nan":
            fh = fh.copy()
            fh[1, 0] = np.nan
            return FootholdPlan(fh)
        if self.what == "shape":
            return FootholdPlan(fh[:3])
        return fh  # a bare array, not a FootholdPlan


@pytest.mark.parametrize(
    ("what", "match"),
    [
        ("raise", "raised RuntimeError"),
        ("nan", "non-finite"),
        ("shape", r"\(3, 3\)"),
        ("array", "not a planners.base.FootholdPlan"),
    ],
)
def test_an_invalid_plan_is_a_planner_error(what, match):
    ep = Episode(make_terrain("flat", 0.0, 0), _Bad(what), seed=0, duration=0.1)
    with pytest.raises(PlannerError, match=match):
        ep.step()
