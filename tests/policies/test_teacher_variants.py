"""policies.teacher_variants: each variant swaps the one part of the teacher it names."""

import dataclasses

import numpy as np
import pytest

from planners.quadsdk import QuadSDKPlanner
from planners.raibert import RaibertPlanner
from policies import teacher_variants as tv
from policies.env import EnvConfig, ResidualFootstepEnv
from policies.teacher import TeacherPlanner


def _ctx(terrain: str, difficulty: float):
    env = ResidualFootstepEnv(EnvConfig(episode_time=1.0))
    env.reset(seed=0, options={"terrain": terrain, "difficulty": difficulty})
    env.step(np.zeros(12))  # moving: Raibert's and Quad-SDK's nominals differ
    ctx, _ = env._context_nominal()
    return env, ctx


def test_around_raibert_searches_around_the_raibert_footholds():
    env, ctx = _ctx("gaps", 0.6)
    raibert = RaibertPlanner().nominal(ctx)[:, 0:2]
    quadsdk = QuadSDKPlanner().nominal(ctx)[:, 0:2]
    assert np.abs(raibert - quadsdk).max() > 1e-3  # the swap is a change
    for cls in (tv.QuadSDKAroundRaibert, tv.QuadSDKAroundRaibertNoHysteresis):
        np.testing.assert_array_equal(cls().nominal(ctx)[:, 0:2], raibert)
    np.testing.assert_array_equal(tv.TeacherQuadSDKNominal().nominal(ctx)[:, 0:2], quadsdk)
    assert tv.QuadSDKAroundRaibertNoHysteresis().cfg.prev_weight == 0.0
    assert tv.QuadSDKAroundRaibert().cfg.prev_weight > 0.0  # Quad-SDK's
    assert tv.QuadSDKAroundRaibertGuardAll().cfg.guard_search_scope == "all"


def test_validity_variants_mark_the_cells_they_name():
    # rough ground has no hole: the teacher rejects only its step edges, Quad-SDK's
    # threshold (slope, roughness) more
    env, ctx = _ctx("rough", 0.75)
    teacher, quad = TeacherPlanner(), tv.TeacherQuadSDKValidity()
    teacher.traversability(ctx.terrain)
    quad.traversability(ctx.terrain)
    inner = (slice(teacher._pad, -teacher._pad),) * 2
    ref = QuadSDKPlanner()
    ref.traversability(ctx.terrain)
    expect = ref._trav_pad > ref.cfg.trav_threshold
    np.testing.assert_array_equal(quad._trav_pad > 0.5, expect)
    t_bad, q_bad = (teacher._trav_pad[inner] < 0.5).mean(), (~expect[inner]).mean()
    assert t_bad < q_bad < 0.9, (t_bad, q_bad)
    # a wider rim: a superset of the teacher's invalid cells around the gaps
    env, ctx = _ctx("gaps", 0.6)
    teacher, wide = TeacherPlanner(), tv.TeacherWideRim()
    teacher.traversability(ctx.terrain)
    wide.traversability(ctx.terrain)
    bad, wide_bad = teacher._trav_pad < 0.5, wide._trav_pad < 0.5
    assert np.all(wide_bad[bad]) and wide_bad.sum() > bad.sum()


@pytest.mark.parametrize("name", sorted(tv.VARIANTS))
def test_every_variant_plans_finite_footholds(name):
    env, ctx = _ctx("stones", 0.5)
    planner = tv.VARIANTS[name]()
    assert planner.name == name
    plan = planner.plan(ctx)
    assert plan.footholds.shape == (4, 3) and np.all(np.isfinite(plan.footholds))


def test_as_residual_runs_the_teacher_through_the_residual_planner():
    """The student without imitation error: the default environment's residual planner (its
    period, or every planner call for the 100Hz ones) whose action is the teacher's label."""
    from planners.residual import ResidualPlanner

    env, ctx = _ctx("gaps", 0.6)
    slow, fast = tv.TeacherAsResidual(), tv.TeacherAsResidual100Hz()
    assert isinstance(slow, ResidualPlanner) and isinstance(slow.teacher, TeacherPlanner)
    assert slow.cfg.policy_dt == env.cfg.policy_dt and fast.cfg.policy_dt == pytest.approx(0.01)
    assert slow.cfg.guard_moved_only and not slow.cfg.hazard_only
    # its first plan is the teacher's label composed with Raibert's footholds
    plan = slow.plan(ctx)
    label = env.teacher_action()  # the environment's own teacher, same state
    np.testing.assert_allclose(plan.residual[:, 0:2] != 0.0, label.reshape(4, 3)[:, 0:2] != 0.0)


def test_the_no_hysteresis_variants_drop_only_the_previous_foothold_s_pull():
    """QuadSDKNoHysteresis is Quad-SDK's planner with prev_weight 0, the rest of its
    configuration as the default's; the …AsResidual100Hz teacher keeps the pull."""
    from planners.quadsdk import QuadSDKConfig

    default = QuadSDKConfig()
    assert default.prev_weight > 0.0
    plain = tv.QuadSDKNoHysteresis()
    assert isinstance(plain, QuadSDKPlanner) and plain.cfg.prev_weight == 0.0
    assert dataclasses.replace(plain.cfg, prev_weight=default.prev_weight) == default
    fast = tv.QuadSDKAroundRaibertAsResidual100Hz()
    assert fast.cfg.policy_dt == pytest.approx(0.01)
    env = ResidualFootstepEnv(EnvConfig(episode_time=1.0))
    assert fast.make_teacher(env.cfg).cfg.prev_weight == default.prev_weight
