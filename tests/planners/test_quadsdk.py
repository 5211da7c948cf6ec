"""Quad-SDK-style planner: traversability map, nominal foothold, search, swing apex."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from planners import PLANNERS, make_planner
from planners.base import PlanContext
from planners.quadsdk import (
    QuadSDKConfig,
    QuadSDKPlanner,
    hips_under_twist,
    min_enclosing_circle,
    swing_apex_quadsdk,
)
from planners.traversability import compute_traversability, traversability_map
from sim.exceptions import ConfigError
from sim.robot import hip_positions_body, load_pinocchio
from sim.state import Command, RobotState, rpy_to_rot
from sim.terrain import Heightfield

RES = 0.04
FOOT_R = 0.022


def _field(heights: np.ndarray) -> Heightfield:
    """Field with vertex (0, 0) at world (-2, -1) [m]."""
    return Heightfield(heights, RES, (-2.0, -1.0))


def _flat(nx: int = 101, ny: int = 51) -> np.ndarray:
    return np.zeros((ny, nx))


def _ctx(
    terrain: Heightfield,
    *,
    pos=(0.0, 0.0, 0.29),
    yaw: float = 0.0,
    vel=(0.0, 0.0, 0.0),
    cmd: Command | None = None,
    t: float = 1.0,
    contact=(False, True, True, False),
    ttd=(0.1, 0.25, 0.25, 0.1),
) -> PlanContext:
    rpy = np.array([0.0, 0.0, yaw])
    R = rpy_to_rot(rpy)
    hips = hip_positions_body(load_pinocchio("go2"))
    hips[:, 2] = 0.0
    p = np.asarray(pos, dtype=float)
    feet = p[None, :] + hips @ R.T
    feet[:, 2] = FOOT_R
    state = RobotState(
        t=t, pos=p, quat=np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]), R=R,
        rpy=rpy, vel=np.asarray(vel, dtype=float), omega=np.zeros(3), q=np.zeros(12),
        dq=np.zeros(12), q_pin=np.zeros(19), v_pin=np.zeros(18), foot_pos=feet,
        foot_contact=np.asarray(contact, dtype=bool), foot_force=np.zeros((4, 3)),
        com=p - np.array([0.0, 0.0, 0.0176]), nonfoot_contact=False, trunk_contact=False,
    )  # fmt: skip
    return PlanContext(
        state=state, terrain=terrain, command=cmd or Command(),
        contact=np.asarray(contact, dtype=bool), time_to_touchdown=np.asarray(ttd, dtype=float),
        stance_time=0.15, swing_time=0.15, hips_body=hips, body_height=0.27, foot_radius=FOOT_R,
    )  # fmt: skip


# ----------------------------------------------------------------------------- map
def test_map_flat_is_fully_traversable_and_cached():
    hf = _field(_flat())
    tmap = traversability_map(hf)
    assert np.allclose(tmap.trav, 1.0)
    assert not tmap.hole.any() and not tmap.edge.any()
    same = _field(_flat())  # a different object with the same heights: same sha256
    assert traversability_map(same) is tmap


def test_map_marks_trench_as_hole_and_inpaints_it():
    h = _flat()
    cols = slice(50, 55)  # 5 vertices = 0.2 m wide, 0.3 m deep
    h[:, cols] = -0.3
    tmap = compute_traversability(_field(h))
    assert tmap.hole[:, cols].all()
    assert not tmap.hole[:, :49].any() and not tmap.hole[:, 56:].any()
    assert np.abs(tmap.z_inp[:, cols]).max() < 1e-9  # filled from the 0 m ground around it
    assert (tmap.trav[:, cols] == 0.0).all()
    # the rim vertices next to the walls are the edge band, further in is traversable
    assert (tmap.trav[:, [49, 55]] == 0.0).all()
    assert (tmap.trav[:, [47, 57]] > 0.9).all()


def test_map_slope_and_roughness_terms():
    hf = _field(np.tile(np.tan(0.2) * RES * np.arange(101), (51, 1)))  # 0.2 rad ramp
    tmap = compute_traversability(hf)
    inner = tmap.slope[10:-10, 10:-10]
    assert np.allclose(inner, 0.2, atol=1e-9)
    assert np.allclose(tmap.trav[10:-10, 10:-10], 0.5 + 0.5 * (1 - 0.2 / 0.5), atol=1e-6)


# ----------------------------------------------------------------------------- planner
def test_flat_returns_the_nominal_foothold():
    hf = _field(_flat())
    planner = QuadSDKPlanner()
    ctx = _ctx(hf, vel=(0.3, 0.0, 0.0), cmd=Command(0.4))
    nominal = planner.nominal(ctx)
    plan = planner.plan(ctx)
    np.testing.assert_allclose(plan.footholds, nominal, atol=1e-12)
    assert plan.counters["search_failures"] == 0 and plan.counters["guard_clamps"] == 0
    # nominal = hip at mid-stance (commanded motion) + sqrt(h/g)(v - v_ref)
    hips = ctx.hips_body
    t_mid = ctx.time_to_touchdown + 0.5 * ctx.stance_time
    k = math.sqrt((0.29 - 0.0) / 9.81)
    expect_x = hips[:, 0] + 0.4 * t_mid + k * (0.3 - 0.4)
    np.testing.assert_allclose(nominal[:, 0], expect_x, atol=1e-12)
    np.testing.assert_allclose(nominal[:, 1], hips[:, 1], atol=1e-12)
    np.testing.assert_allclose(nominal[:, 2], FOOT_R)


def _rot(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


@pytest.mark.parametrize("yaw_rate", [1.5, -2.0, 25.0])
def test_yaw_rate_nominal_is_centre_of_min_enclosing_circle(yaw_rate):
    """Under a constant twist (vx, vy, w) every hip turns about the instantaneous centre of
    rotation c = p + R(yaw) [-vy, vx] / w, by w t. Over a stance of T s a hip sweeps an arc of
    angle |w| T about c: up to a half turn the smallest circle around that arc has its chord
    as diameter (centre: the chord's midpoint); beyond a half turn it is the arc's own circle
    (centre: c). The nominal foothold is that centre plus the centrifugal and velocity terms."""
    hf = _field(_flat())
    cmd = Command(0.4, 0.1, yaw_rate)
    yaw = 0.3
    ctx = _ctx(hf, vel=(0.4, 0.1, 0.0), cmd=cmd, yaw=yaw)
    nominal = QuadSDKPlanner(QuadSDKConfig(guards=False)).nominal(ctx)
    p0 = ctx.state.pos[0:2]
    c = p0 + _rot(yaw) @ np.array([-cmd.vy, cmd.vx]) / yaw_rate
    T = ctx.stance_time
    for leg in range(4):
        hip0 = p0 + _rot(yaw) @ ctx.hips_body[leg, 0:2]  # where the hip is now
        t0 = float(ctx.time_to_touchdown[leg])
        start = c + _rot(yaw_rate * t0) @ (hip0 - c)
        end = c + _rot(yaw_rate * (t0 + T)) @ (hip0 - c)
        centre = 0.5 * (start + end) if abs(yaw_rate) * T <= math.pi else c
        # the arc itself lies in the circle about `centre` through its ends
        arc = [c + _rot(yaw_rate * t) @ (hip0 - c) for t in np.linspace(t0, t0 + T, 50)]
        radius = np.linalg.norm(start - centre)
        assert max(np.linalg.norm(q - centre) for q in arc) <= radius + 1e-9
        v, h, g = ctx.state.vel, 0.29, 9.81
        v_ref = _rot(yaw) @ np.array([cmd.vx, cmd.vy])
        centrifugal = (h / g) * yaw_rate * np.array([v[1], -v[0]])  # (h/g) v x w
        expected = centre + centrifugal + math.sqrt(h / g) * (v[0:2] - v_ref)
        np.testing.assert_allclose(nominal[leg, 0:2], expected, atol=1e-6)


def test_gap_under_nominal_picks_the_nearest_traversable_cell():
    h = _flat()
    hf0 = _field(h)
    planner = QuadSDKPlanner()
    ctx0 = _ctx(hf0)
    fl = planner.nominal(ctx0)[0]
    i_nom = int(round((fl[0] - hf0.origin[0]) / RES))
    h[:, i_nom - 2 : i_nom + 5] = -0.3  # 0.28 m trench, nominal 2 cells from its back wall
    hf = _field(h)
    ctx = _ctx(hf)
    plan = QuadSDKPlanner().plan(ctx)
    p = plan.footholds[0]
    tmap = traversability_map(hf)
    assert plan.counters["search_failures"] == 0
    assert float(tmap.traversability(p[0], p[1])) > QuadSDKConfig().trav_threshold
    assert abs(hf.height(p[0], p[1])) < 1e-9  # on the ground, not in the trench
    assert p[2] == pytest.approx(FOOT_R)
    # nearest: no valid vertex (with the nominal's sub-cell offset) is closer to the nominal
    xs, ys = np.meshgrid(hf.xs(), hf.ys())
    off = fl[0:2] - np.array([hf.xs()[i_nom], hf.ys()[round((fl[1] - hf.origin[1]) / RES)]])
    cx, cy = xs + off[0], ys + off[1]
    d = np.hypot(cx - fl[0], cy - fl[1])
    ok = (tmap.trav > QuadSDKConfig().trav_threshold) & (d <= 0.25 + 1e-9)
    assert np.linalg.norm(p[0:2] - fl[0:2]) == pytest.approx(d[ok].min(), abs=1e-9)
    assert p[0] < hf.xs()[i_nom - 2] - RES  # the back bank is nearer: stepped short, off the rim


def test_step_edge_foothold_avoids_the_edge_band():
    h = _flat()
    hf0 = _field(h)
    fl = QuadSDKPlanner().nominal(_ctx(hf0))[0]
    i_nom = int(round((fl[0] - hf0.origin[0]) / RES))
    h[:, i_nom:] = 0.12  # riser right under the nominal foothold
    hf = _field(h)
    plan = QuadSDKPlanner().plan(_ctx(hf))
    p = plan.footholds[0]
    tmap = traversability_map(hf)
    i, j = tmap.index(p[0], p[1])
    assert tmap.edge[:, i_nom - 1 : i_nom + 1].all()  # the band: both sides of the riser
    assert not tmap.edge[j, i] and tmap.trav[j, i] > QuadSDKConfig().trav_threshold
    x_riser = hf.xs()[i_nom]
    assert abs(p[0] - x_riser) >= RES - 1e-9
    assert p[2] == pytest.approx(hf.height(p[0], p[1]) + FOOT_R)


def test_no_valid_cell_keeps_nominal_and_counts_failures():
    rng = np.random.default_rng(0)
    hf = _field(rng.uniform(-0.15, 0.15, (51, 101)))  # 0.3 m noise per cell: nothing valid
    planner = QuadSDKPlanner(QuadSDKConfig(guards=False))
    ctx = _ctx(hf)
    plan = planner.plan(ctx)
    assert plan.counters["search_failures"] == 4
    np.testing.assert_allclose(plan.footholds[:, 0:2], planner.nominal(ctx)[:, 0:2])
    assert planner.totals["search_failures"] == 4


def test_previous_foothold_term_and_late_swing_hold():
    h = _flat()
    xs = -2.0 + RES * np.arange(h.shape[1])
    h[:, (xs > 0.35) & (xs < 0.45)] = -0.3  # a trench in the front feet's search disks
    hf = _field(h)
    planner = QuadSDKPlanner(QuadSDKConfig(replan_period=0.0))
    first = planner.plan(_ctx(hf, t=1.0, ttd=(0.1, 0.25, 0.25, 0.1))).footholds
    # FL, in swing past half its swing (0.04 s of 0.15 left) next to the trench, is held
    # even though the base jumped 0.1 m; RR swings on clean ground and the stance legs'
    # targets move with the base.
    later = planner.plan(
        _ctx(hf, t=1.06, pos=(0.1, 0.0, 0.29), ttd=(0.04, 0.19, 0.19, 0.04))
    ).footholds
    np.testing.assert_allclose(later[0], first[0])
    assert later[3, 0] == pytest.approx(first[3, 0] + 0.1)
    assert later[1, 0] == pytest.approx(first[1, 0] + 0.1)


def test_replan_cache_returns_last_plan_until_a_touchdown():
    hf = _field(_flat())
    planner = QuadSDKPlanner()  # replan_period = 0.01 s
    a = planner.plan(_ctx(hf, t=1.0, ttd=(0.14, 0.29, 0.29, 0.14)))
    b = planner.plan(_ctx(hf, t=1.002, pos=(0.05, 0, 0.29), ttd=(0.138, 0.288, 0.288, 0.138)))
    np.testing.assert_allclose(b.footholds, a.footholds)
    assert all(n == 0 for n in b.counters.values())
    # FL touched down: its next touchdown is a period later, so the planner replans now
    c = planner.plan(_ctx(hf, t=1.004, pos=(0.05, 0, 0.29), ttd=(0.296, 0.286, 0.286, 0.136)))
    assert c.footholds[1, 0] == pytest.approx(a.footholds[1, 0] + 0.05, abs=1e-9)


def test_swing_apex_quadsdk():
    # clearance above the higher end point, minus the toe radius
    assert swing_apex_quadsdk(0.0, 0.1, 0.4) == pytest.approx(0.07 - 0.022 + 0.1)
    # hip clearance caps it
    assert swing_apex_quadsdk(0.0, 0.1, 0.2) == pytest.approx(0.1)
    # never more than max_extension below the hip
    assert swing_apex_quadsdk(-0.5, -0.5, 0.3) == pytest.approx(0.3 - 0.35)
    out = swing_apex_quadsdk(np.zeros(3), np.array([0.0, 0.1, 0.2]), np.full(3, 0.3))
    np.testing.assert_allclose(out, [0.048, 0.148, 0.2])


def test_min_enclosing_circle_and_twist_arc():
    c, r = min_enclosing_circle(np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0], [0.5, 0.5]]))
    np.testing.assert_allclose(c, [1.0, 1.0])
    assert r == pytest.approx(math.sqrt(2))
    c, r = min_enclosing_circle(np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.1]]))
    np.testing.assert_allclose(c, [0.5, 0.0])
    assert r == pytest.approx(0.5)
    # a point under a constant twist runs on a circle about the instantaneous centre
    hips = np.array([[0.2, 0.1, 0.0]] * 4)
    t = np.linspace(0.0, 2.0, 9)[:, None].repeat(4, axis=1)
    pts = hips_under_twist(np.array([1.0, 2.0]), 0.4, 0.5, 0.0, 1.0, hips, t)[:, 0]
    icr = np.array([1.0, 2.0]) + 0.5 * np.array([-math.sin(0.4), math.cos(0.4)])
    radii = np.linalg.norm(pts - icr, axis=1)
    np.testing.assert_allclose(radii, radii[0], atol=1e-12)


def test_registry_and_trial_cli(capsys):
    assert "quadsdk" in PLANNERS
    assert isinstance(make_planner("quadsdk"), QuadSDKPlanner)
    from bench.trial import main

    # flat ground, 3 s at 0.4 m/s: measured 1.00 m along +x, 4 mm sideways, no solver failure
    args = "--planner quadsdk --terrain flat --seed 0 --duration 3 --vx 0.4"
    assert main(args.split()) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["planner"] == "quadsdk" and row["terrain"] == "flat"
    assert row["outcome"] == "success" and row["success"] is True, row
    assert row["duration_s"] == pytest.approx(3.0, abs=1e-6)
    assert 0.85 < row["distance_m"] < 1.15 and row["progress"] > 0.85
    assert row["mpc_fail"] == 0 and row["wbc_fail"] == 0 and row["fallback_ticks"] == 0


@pytest.mark.parametrize("degrees, walkable", [(10.0, True), (25.0, True), (30.0, False)])
def test_a_clean_ramp_is_valid_up_to_28_6_degrees(degrees, walkable):
    """trav = 0.5 + 0.5 (1 - slope / 0.5) on a clean ramp: above the 0.5 threshold up to
    0.5 rad (28.6 deg); Quad-SDK's slope scale 0.4 would stop at 22.9 deg."""
    xs = np.arange(101) * RES
    hf = _field(np.tile(np.tan(np.radians(degrees)) * xs, (51, 1)))
    plan = QuadSDKPlanner().plan(
        _ctx(hf, pos=(0.0, 0.0, 0.29 + 2.0 * math.tan(math.radians(degrees))))
    )
    tmap = traversability_map(hf)
    slope_term = 0.5 * (1.0 - math.radians(degrees) / 0.5)
    assert np.median(tmap.trav[10:-10, 10:-10]) == pytest.approx(0.5 + slope_term, abs=0.01)
    assert (plan.counters["search_failures"] == 0) is walkable


@pytest.mark.parametrize("trench", [False, True])
def test_late_swing_foothold_is_held_only_near_a_hazard(trench):
    """A push in the second half of a swing (the base suddenly at 0.5 m/s sideways): on
    clean ground the planner replans the swinging feet as Quad-SDK does (the capture term
    moves them ~8 cm sideways); with a trench in their search disks it holds them."""
    h = _flat()
    if trench:
        xs = -2.0 + RES * np.arange(h.shape[1])
        h[:, (xs > 0.35) & (xs < 0.45)] = -0.3  # ahead of the front feet, inside their disks
    hf = _field(h)
    planner = QuadSDKPlanner(QuadSDKConfig(guards=False))
    ttd = np.array([0.05, 0.25, 0.25, 0.05])  # legs 0 and 3 swing, 2/3 of the way
    first = planner.plan(_ctx(hf, t=1.0, ttd=ttd)).footholds.copy()
    pushed = planner.plan(_ctx(hf, t=1.02, ttd=ttd - 0.02, vel=(0.0, 0.5, 0.0))).footholds
    near = planner.hazard_near(first[:, 0:2])
    assert near[0] == trench and not near[3]
    moved = np.abs(pushed[:, 1] - first[:, 1])
    assert moved[3] > 0.05  # the rear swing foot answers the push either way
    if trench:
        np.testing.assert_array_equal(pushed[0], first[0])
    else:
        assert moved[0] > 0.05


class _AheadOnly:
    """Guards whose feasible cells lie ahead of world x = ``x_min`` (a constructed workspace
    limit that rejects the nominal footholds)."""

    def __init__(self, x_min: np.ndarray) -> None:
        self.x_min = x_min

    def feasible(self, ctx, cand: np.ndarray) -> np.ndarray:
        return cand[..., 0] >= self.x_min[:, None]


@pytest.mark.parametrize("scope", ["all", "invalid_nominal"])
def test_guard_search_scope(scope):
    """A valid nominal cell the guards reject: "all" moves it to the nearest guard-feasible
    cell (3 cells ahead), "invalid_nominal" keeps Quad-SDK's choice (the nominal). A trench
    under the nominal: both take the nearest cell that is valid and guard-feasible."""
    h = _flat()
    hf0 = _field(h)
    nom = QuadSDKPlanner().nominal(_ctx(hf0))[:, 0:2]
    i0 = int(np.rint((nom[0, 0] - hf0.origin[0]) / RES))
    j0 = int(np.rint((nom[0, 1] - hf0.origin[1]) / RES))
    h[j0 - 1 : j0 + 2, i0 - 1 : i0 + 2] = -0.3  # a 3 x 3-cell hole under leg 0's nominal only
    hf = _field(h)
    planner = QuadSDKPlanner(QuadSDKConfig(guard_search_scope=scope))
    ctx = _ctx(hf)
    planner.traversability(hf)
    planner.guards = _AheadOnly(nom[:, 0] + 2.5 * RES)  # type: ignore[assignment]
    best, found, masked = planner.search(nom, nom, ctx)
    assert found.all()
    tmap = planner._map
    assert tmap is not None
    # leg 0: nominal in the trench; the search must move it, guard-aware in both scopes
    assert best[0, 0] >= nom[0, 0] + 2.5 * RES and masked[0]
    assert float(tmap.traversability(best[0, 0], best[0, 1])) > planner.cfg.trav_threshold
    # legs 1-3: a valid nominal the guards reject
    if scope == "all":
        np.testing.assert_allclose(best[1:, 0], nom[1:, 0] + 3 * RES, atol=1e-9)
        np.testing.assert_allclose(best[1:, 1], nom[1:, 1], atol=1e-9)
        assert masked[1:].all()
    else:
        np.testing.assert_array_equal(best[1:], nom[1:])
        assert not masked[1:].any()


def test_guard_search_scope_is_validated():
    with pytest.raises(ConfigError, match="all, invalid_nominal"):
        QuadSDKConfig(guard_search_scope="some")
