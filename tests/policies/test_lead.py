"""policies.lead: Quad-SDK's nominal led by the velocity error."""

import numpy as np

from planners.quadsdk import QuadSDKPlanner
from policies.env import EnvConfig, ResidualFootstepEnv
from policies.features import to_heading
from policies.lead import QuadSDKVelocityLead, velocity_lead
from sim.state import Command


def test_the_lead_is_half_the_velocity_error_over_the_time_to_touchdown():
    from types import SimpleNamespace

    yaw = 0.5
    st = SimpleNamespace(rpy=np.array([0.0, 0.0, yaw]), vel=np.array([0.7, 0.1, 0.0]))
    cmd = Command(0.5, 0.0, 0.0)
    ttd = np.array([0.0, 0.1, 0.2, 0.3])
    ctx = SimpleNamespace(state=st, command=cmd, time_to_touchdown=ttd)
    xy = np.arange(8.0).reshape(4, 2)
    err = np.array([0.7 - 0.5 * np.cos(yaw), 0.1 - 0.5 * np.sin(yaw)])
    np.testing.assert_allclose(velocity_lead(ctx, xy), xy + 0.5 * ttd[:, None] * err)
    np.testing.assert_array_equal(velocity_lead(ctx, xy, 0.0), xy)
    # tracking the command exactly: no lead
    on = SimpleNamespace(
        state=SimpleNamespace(rpy=st.rpy, vel=cmd.world_velocity(yaw)), command=cmd,
        time_to_touchdown=ttd,
    )  # fmt: skip
    np.testing.assert_allclose(velocity_lead(on, xy), xy, atol=1e-15)


def test_the_planner_searches_around_quadsdk_s_nominal_led():
    env = ResidualFootstepEnv(EnvConfig(episode_time=1.0))
    env.reset(seed=0, options={"terrain": "gaps", "difficulty": 0.6})
    for _ in range(4):
        env.step(np.zeros(12))
    ctx, _ = env._context_nominal()
    base, led = QuadSDKPlanner(), QuadSDKVelocityLead()
    tmap = base.traversability(ctx.terrain)
    led.traversability(ctx.terrain)
    want = velocity_lead(ctx, base._nominal_xy(ctx, tmap))
    np.testing.assert_array_equal(led._nominal_xy(ctx, tmap), want)
    assert np.abs(want - base._nominal_xy(ctx, tmap)).max() > 1e-4  # the base is off command
    assert led.plan(ctx).footholds.shape == (4, 3)


def test_the_residual_variant_runs_residual_100hz_on_the_led_prior():
    from policies.lead import RaibertVelocityLead, ResidualVelocityLead100Hz
    from policies.residual import planner_every_plan

    planner, base = ResidualVelocityLead100Hz(), planner_every_plan()
    assert isinstance(planner.prior, RaibertVelocityLead)
    assert planner.cfg == base.cfg and planner.hazard is not None
    env = ResidualFootstepEnv(EnvConfig(episode_time=1.0))
    env.reset(seed=0, options={"terrain": "gaps", "difficulty": 0.6})
    for _ in range(4):
        env.step(np.zeros(12))
    ctx, nominal = env._context_nominal()
    led = planner.prior.nominal(ctx)
    np.testing.assert_array_equal(led[:, 0:2], velocity_lead(ctx, nominal[:, 0:2]))


def _gaps_context():
    env = ResidualFootstepEnv(EnvConfig(episode_time=1.0))
    env.reset(seed=0, options={"terrain": "gaps", "difficulty": 0.6})
    for _ in range(4):
        env.step(np.zeros(12))
    return env._context_nominal()


def test_the_hazard_lead_leads_only_the_legs_a_hazard_test_flags():
    from policies.lead import ResidualHazardLead100Hz

    planner = ResidualHazardLead100Hz()
    ctx, plain = _gaps_context()
    led = planner.prior.nominal(ctx)
    for flags in (np.zeros(4, dtype=bool), np.array([True, False, False, True])):
        planner.hazard = lambda c, n, f=flags: f  # noqa: E731
        got = planner.nominal(ctx)
        want = np.where(flags[:, None], led, plain)
        np.testing.assert_array_equal(got, want)
    assert np.abs(led[:, 0:2] - plain[:, 0:2]).max() > 1e-4  # so the two cases differ


def test_the_led_teacher_searches_around_the_led_raibert_footholds():
    from policies.lead import QuadSDKAroundRaibertLead, QuadSDKAroundRaibertLeadAsResidual100Hz
    from policies.residual import PLAN_PERIOD

    ctx, plain = _gaps_context()
    teacher = QuadSDKAroundRaibertLead()
    tmap = teacher.traversability(ctx.terrain)
    got = teacher._nominal_xy(ctx, tmap)
    np.testing.assert_allclose(got, velocity_lead(ctx, teacher.prior.nominal(ctx)[:, 0:2]))
    planner = QuadSDKAroundRaibertLeadAsResidual100Hz()
    assert isinstance(planner.teacher, QuadSDKAroundRaibertLead)
    assert planner.cfg.policy_dt == PLAN_PERIOD
    assert planner.plan(ctx).footholds.shape == (4, 3)


def test_a_planner_through_the_residual_channel_is_that_planner_without_dead_zone_or_guards():
    import copy

    from policies.lead import (
        QuadSDKAsResidual100Hz,
        QuadSDKVelocityLeadAsResidual100Hz,
        QuadSDKVelocityLeadAsResidualNoDeadbandNoGuards100Hz,
    )

    base = QuadSDKAsResidual100Hz()
    assert type(base.teacher) is QuadSDKPlanner and base.cfg.action.deadband == 0.08
    assert base.cfg.guards.workspace and base.cfg.guards.side
    bare = QuadSDKVelocityLeadAsResidualNoDeadbandNoGuards100Hz()
    assert bare.cfg.action.deadband == 0.0
    assert not (bare.cfg.guards.workspace or bare.cfg.guards.side or bare.cfg.guards.clearance)
    ctx, nominal = _gaps_context()
    for planner in (bare, QuadSDKVelocityLeadAsResidual100Hz()):
        planner.reset(0)
        want = copy.deepcopy(planner.teacher).plan(ctx).footholds
        got = planner.plan(ctx).footholds
        moved = np.abs(want[:, 0:2] - nominal[:, 0:2]).max(axis=1)
        assert (moved > 1e-3).any() and (moved < 0.25).all()
        if planner is bare:  # no dead zone, no guard: the planner's own footholds
            np.testing.assert_allclose(got[:, 0:2], want[:, 0:2], atol=1e-9)
        else:  # the dead zone drops the shifts below 2 cm per heading axis, keeps the rest
            yaw = float(ctx.state.rpy[2])
            w_h = to_heading(want[:, 0:2] - nominal[:, 0:2], yaw)
            g_h = to_heading(got[:, 0:2] - nominal[:, 0:2], yaw)
            small = np.abs(w_h) < 0.019
            assert small.any() and (~small).any()
            np.testing.assert_allclose(g_h[small], 0.0, atol=1e-9)
            np.testing.assert_allclose(g_h[~small], w_h[~small], atol=1e-3)
