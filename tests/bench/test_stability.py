"""Tests of bench.stability: support geometry, COP / ZMP, and the observers on a real trial."""

from __future__ import annotations

import numpy as np
import pytest

from bench.spec import TrialSpec
from bench.stability import (
    GRAVITY,
    PlanMetrics,
    StabilityObserver,
    convex_hull,
    cop,
    polygon_area,
    shortest_edge,
    signed_distance,
    zmp,
)
from bench.trial import run_trial
from planners.base import FootholdPlan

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
    guards = pytest.importorskip("planners.guards")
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


class _Recording(StabilityObserver):
    """Keeps (t, com margin, cop margin, zmp margin) of every full sample."""

    def start(self, ctx, state):
        super().start(ctx, state)
        self.samples = []

    def on_step(self, ctx, state, cmd, plan, tau):
        n = (len(self._margin), len(self._cop), len(self._zmp))
        super().on_step(ctx, state, cmd, plan, tau)
        if len(self._zmp) > n[2] and len(self._cop) > n[1]:
            self.samples.append((state.t, self._margin[-1], self._cop[-1], self._zmp[-1]))


def test_observers_on_a_real_trial():
    obs = _Recording()
    row = run_trial(TrialSpec(terrain="flat", duration=0.8), observers=[obs, PlanMetrics()])
    s = np.array(obs.samples)
    assert len(s) > 50
    # the one-tick momentum difference makes the ZMP the COP of that step's contact impulse
    assert np.abs(s[:, 3] - s[:, 2]).mean() < 0.005
    # standing still (end of the stand phase): ZMP = COM projection
    quiet = s[(s[:, 0] > 0.15) & (s[:, 0] < 0.28)]
    assert len(quiet) and np.abs(quiet[:, 3] - quiet[:, 1]).max() < 0.01
    assert 0.9 < row["support_area_ratio_min"] <= 1.05
    assert 0.2 < row["support_edge_min"] < 0.5
    assert row["margin_min"] <= row["margin_p05"] <= row["margin_mean"]
    assert -0.1 < row["margin_min"] < 0.0 < row["margin_mean"]  # trot: COM near the diagonal
    assert row["stability_samples"] > 50 and row["foot_slip_m"] >= 0.0
    assert row["residual_norm_mean"] == 0.0 and row["planner_counters"] == "{}"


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
