"""Tests of bench.stability: support geometry, COP / ZMP, and the observers on a real trial."""

from __future__ import annotations

import dataclasses
import json

import mujoco
import numpy as np
import pytest

from bench.spec import TrialSpec
from bench.stability import (
    GRAVITY,
    MetricsConfig,
    PlanMetrics,
    StabilityObserver,
    convex_hull,
    cop,
    cop_ip,
    polygon_area,
    shortest_edge,
    signed_distance,
    zmp,
)
from bench.trial import TrialContext, run_trial
from controllers.stack import LocomotionStack, StackConfig
from planners.base import FootholdPlan
from sim.terrain_families import make_terrain
from sim.world import World, WorldConfig

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def test_hull_is_ccw_and_drops_interior_and_collinear_points():
    pts = np.vstack([SQUARE[::-1], [[0.5, 0.5]], [[0.5, 0.0]]])
    hull = convex_hull(pts)
    assert len(hull) == 4
    assert polygon_area(hull) == pytest.approx(1.0)  # > 0: counter-clockwise
    assert len(convex_hull(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]))) == 2


def test_signed_distance_inside_outside_segment_point():
    hull = convex_hull(SQUARE)
    assert signed_distance(np.array([0.5, 0.5]), hull) == pytest.approx(0.5)
    assert signed_distance(np.array([0.9, 0.5]), hull) == pytest.approx(0.1)
    assert signed_distance(np.array([1.3, 0.5]), hull) == pytest.approx(-0.3)
    assert signed_distance(np.array([2.0, 2.0]), hull) == pytest.approx(-np.sqrt(2))
    seg = convex_hull(np.array([[0.0, 0.0], [1.0, 1.0]]))
    assert signed_distance(np.array([1.0, 0.0]), seg) == pytest.approx(-np.sqrt(0.5))
    assert signed_distance(np.array([0.5, 0.5]), seg) == pytest.approx(0.0)
    assert signed_distance(np.array([3.0, 4.0]), np.array([[0.0, 0.0]])) == pytest.approx(-5.0)


def test_edges_and_area():
    hull = convex_hull(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]]))
    assert shortest_edge(hull) == pytest.approx(1.0)
    assert polygon_area(hull) == pytest.approx(2.0)
    assert shortest_edge(convex_hull(np.array([[0.0, 0.0], [3.0, 4.0]]))) == pytest.approx(5.0)
    assert polygon_area(convex_hull(np.array([[0.0, 0.0], [3.0, 4.0]]))) == 0.0


def test_margin_agrees_with_the_planners_guard():
    from planners import guards

    rng = np.random.default_rng(0)
    for n in (2, 3, 4):
        for _ in range(20):
            pts = rng.uniform(-0.3, 0.3, size=(n, 2))
            c = rng.uniform(-0.4, 0.4, size=2)
            ours = signed_distance(c, convex_hull(pts))
            assert ours == pytest.approx(guards.support_margin(pts, c), abs=1e-9)


def test_cop_is_force_weighted():
    pos = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [5.0, 5.0, 0.0]])
    force = np.array([[0.0, 0.0, 30.0], [0.0, 0.0, 10.0], [0.0, 0.0, 0.5]])
    assert cop(pos, force, min_force=1.0) == pytest.approx([0.25, 0.0])
    assert np.isnan(cop(pos, np.zeros((3, 3)))).all()


def test_zmp_static_case_is_the_com_projection_and_signs_follow_the_cart_table():
    com = np.array([0.1, -0.2, 0.3])
    m = 15.0
    assert zmp(com, np.zeros(3), np.zeros(3), m, 0.0) == pytest.approx([0.1, -0.2])
    a = 2.0  # forward acceleration: the ZMP moves back by h a / g (cart-table model)
    z = zmp(com, np.array([m * a, 0.0, 0.0]), np.zeros(3), m, 0.0)
    assert z == pytest.approx([0.1 - 0.3 * a / GRAVITY, -0.2])
    # REFERENCE §5: p_x = (M g x − L̇_y)/(M g + Ṗ_z), p_y = (M g y + L̇_x)/(M g + Ṗ_z)
    z = zmp(com, np.zeros(3), np.array([1.5, 2.0, 0.0]), m, 0.0)
    assert z == pytest.approx([0.1 - 2.0 / (m * GRAVITY), -0.2 + 1.5 / (m * GRAVITY)])


def test_cop_ip_of_a_tipping_pendulum():
    """A rigid pendulum pivoting on the COP: the tilt grows and the angular acceleration is
    (g / l) sin(theta), the exact answer of the pendulum's equation."""
    length, dt = 0.3, 1e-4
    theta, omega = 0.02, 0.0
    tilts, accs = [], []
    for step in range(6000):
        alpha = GRAVITY / length * np.sin(theta)
        if step % 1000 == 0:
            com = np.array([length * np.sin(theta), 0.2, length * np.cos(theta)])
            # COM acceleration of the pendulum: tangential l alpha, centripetal l omega^2
            tangent = np.array([np.cos(theta), 0.0, -np.sin(theta)])
            normal = -np.array([np.sin(theta), 0.0, np.cos(theta)])
            acc = length * alpha * tangent + length * omega**2 * normal
            tilt, angacc = cop_ip(com, np.array([0.0, 0.2, 0.0]), acc)
            assert tilt == pytest.approx(theta, abs=1e-9)
            assert angacc == pytest.approx(alpha, rel=1e-9)
            tilts.append(tilt)
            accs.append(angacc)
        omega += alpha * dt
        theta += omega * dt
    assert np.all(np.diff(tilts) > 0) and np.all(np.diff(accs) > 0)
    assert tilts[-1] > 5 * tilts[0]  # it has tipped
    # standing still above the COP: no tilt, no angular acceleration
    assert cop_ip(np.array([0.1, 0.0, 0.3]), np.array([0.1, 0.0, 0.0]), np.zeros(3)) == (0.0, 0.0)


def _observer_on_a_standing_robot():
    world = World(make_terrain("flat", 0.0, 0), WorldConfig())
    stack = LocomotionStack(world.robot, world.dt, StackConfig())
    state = world.reset()
    ctx = TrialContext(TrialSpec(), world, stack, None, None)
    obs = StabilityObserver(MetricsConfig(every=1))
    obs.start(ctx, state)
    return world, ctx, obs, state


def test_slip_counts_sliding_contact_points_and_not_pivoting_ones():
    world, ctx, obs, state = _observer_on_a_standing_robot()
    d = world.data
    # the whole robot translates at 0.3 m/s with its four feet in contact: each contact
    # point slides 0.3 m/s
    d.qvel[:] = 0.0
    d.qvel[0] = 0.3
    mujoco.mj_forward(world.model, d)
    feet = world.state().foot_pos.tolist()
    assert [obs._slip_speed(i, feet[i]) for i in range(4)] == pytest.approx([0.3] * 4)
    # the robot turns about a vertical axis through foot 0's contact point at 1 rad/s:
    # foot 0 pivots (no slip), the others slide at their distance from it
    c0 = np.array(feet[0]) - [0.0, 0.0, obs._radius]
    w = np.array([0.0, 0.0, 1.0])
    d.qvel[0:3] = np.cross(w, d.qpos[0:3] - c0)
    d.qvel[3:6] = world.data.xmat[world.index.base_body].reshape(3, 3).T @ w
    mujoco.mj_forward(world.model, d)
    speeds = [obs._slip_speed(i, feet[i]) for i in range(4)]
    assert speeds[0] == pytest.approx(0.0, abs=1e-9)
    for i in (1, 2, 3):
        assert speeds[i] == pytest.approx(np.hypot(*(np.array(feet[i][0:2]) - c0[0:2])))
    # integrated over samples at which the feet are in contact
    d.qvel[:] = 0.0
    d.qvel[0] = 0.3
    mujoco.mj_forward(world.model, d)
    s = dataclasses.replace(world.state(), foot_contact=np.ones(4, dtype=bool))
    for _ in range(10):
        obs.on_step(ctx, s, None, None, None)
    assert obs.summary(ctx, s)["foot_slip_m"] == pytest.approx(4 * 0.3 * 10 * world.dt)


def test_com_outside_the_support_region_is_negative():
    world, ctx, obs, state = _observer_on_a_standing_robot()
    landed = np.ones(4, dtype=bool)
    s = dataclasses.replace(state, com=state.com + np.array([0.5, 0.0, 0.0]), foot_contact=landed)
    obs.on_step(ctx, s, None, None, None)
    obs.on_step(ctx, dataclasses.replace(state, foot_contact=landed), None, None, None)
    m = obs._values["margin"]
    feet_x = state.foot_pos[:, 0].max()
    assert m[0] == pytest.approx(-(state.com[0] + 0.5 - feet_x), abs=1e-6) and m[0] < -0.2
    assert m[1] > 0.1  # the COM of the stand pose is well inside the four feet


def test_observers_on_a_real_trot():
    """A 2 s trot on flat ground: every criterion in its normal range, none violated but the
    ones a trot violates by design (none)."""
    obs = StabilityObserver()
    row = run_trial(TrialSpec(terrain="flat", duration=2.0), observers=[obs, PlanMetrics()])
    assert row["outcome"] == "success"
    # the support region is a quadrilateral in a trot: the COM is inside it
    assert 0.05 < row["margin_min"] <= row["margin_p05"] <= row["margin_mean"] < 0.25
    assert 0.0 < row["cop_margin_min"] < row["margin_mean"]
    assert 0.0 < row["zmp_margin_min"]
    # the filtered ZMP and the COP coincide in a normal trot (seed 002, Fig. S2)
    assert row["zmp_cop_dist_mean"] < 0.02
    assert row["zmp_samples"] > 0.9 * row["stability_samples"] > 150
    assert 0.0 < row["cop_ip_tilt_max"] < 0.6 and 0.0 < row["cop_ip_angacc_max"] < 20.0
    assert json.loads(row["stability_violations"]) == {}
    assert row["stability_samples"] > 150
    assert 0.0 < row["foot_slip_m"] < 0.3
    assert 0.9 < row["support_area_ratio_min"] <= 1.05
    assert 0.2 < row["support_edge_min"] < 0.5
    assert row["residual_norm_mean"] == 0.0 and row["planner_counters"] == "{}"


def test_a_fall_is_preceded_by_violations():
    """Raibert on stepping stones falls (seed 0, d 0.6); the COP-IP angular acceleration and
    the ZMP leave their normal range before the fall."""
    obs = StabilityObserver()
    spec = TrialSpec(terrain="stones", difficulty=0.6, duration=4.0)
    row = run_trial(spec, observers=[obs])
    assert row["outcome"] == "fall"
    first = json.loads(row["stability_violations"])
    assert first["cop_ip_angacc"] < row["duration_s"] - 0.2
    assert row["cop_ip_angacc_max"] > 20.0 and row["zmp_margin_min"] < 0.01


def test_plan_metrics_count_each_plan_once():
    pm = PlanMetrics()
    pm.start(None, None)
    res = np.zeros((4, 3))
    res[0] = [0.03, 0.04, 0.0]
    a = FootholdPlan(np.zeros((4, 3)), residual=res, counters={"guard_clamps": 2, "x": 1})
    b = FootholdPlan(np.zeros((4, 3)), counters={"guard_scalings": 1, "guard_clamps": 1})
    for plan in (a, a, a, b, b):
        pm.on_step(None, None, None, plan, None)
    out = pm.summary(None, None)
    assert out["guard_clamps"] == 3 and out["guard_scalings"] == 1
    assert out["residual_norm_max"] == pytest.approx(0.05)
    assert out["residual_norm_mean"] == pytest.approx(0.025)
    assert out["planner_counters"] == '{"guard_clamps":3,"guard_scalings":1,"x":1}'
