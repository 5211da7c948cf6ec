"""Tests of bench.feasible (static feasible region by LP) and the static ZMP / COP check."""

from __future__ import annotations

import numpy as np
import pytest

from bench.feasible import (
    FeasibleRegionObserver,
    ProblemBuilder,
    StaticProblem,
    directions,
    feasible_margin,
    feasible_margin_lp,
    is_feasible,
    region_extent,
    region_extent_lp,
)
from bench.spec import TrialSpec
from bench.stability import MetricsConfig, StabilityObserver
from bench.trial import run_trial
from sim.terrain_families import TerrainConfig, make_terrain
from sim.world import World

WEIGHT = 15.0 * 9.81


def _rect(mu: float = 0.8, normal=(0.0, 0.0, 1.0)) -> StaticProblem:
    """Four feet on the corners of a 0.4 x 0.3 m rectangle, friction only (no torque bound)."""
    pts = np.array([[0.2, 0.15, 0.0], [0.2, -0.15, 0.0], [-0.2, 0.15, 0.0], [-0.2, -0.15, 0.0]])
    n = np.asarray(normal, dtype=float)
    return StaticProblem(
        points=pts,
        normals=np.tile(n / np.linalg.norm(n), (4, 1)),
        mu=np.full(4, mu),
        jacobians=np.tile(np.eye(3), (4, 1, 1)),
        torque_limits=np.full((4, 3), np.inf),
        weight=WEIGHT,
    )


def test_symmetric_stance_contains_its_centre_and_not_a_far_com():
    p = _rect()
    assert is_feasible(p, np.zeros(2)) is True
    assert is_feasible(p, np.array([1.0, 0.0])) is False
    inside = feasible_margin(p, np.zeros(2))
    # on flat ground with no torque bound the region is the support rectangle: the largest
    # octagon around the centre has circumradius 0.15 (the nearer edges)
    assert inside.feasible and inside.margin == pytest.approx(0.15, abs=1e-6)
    outside = feasible_margin(p, np.array([1.0, 0.0]))
    assert not outside.feasible and outside.margin == pytest.approx(-0.8, abs=1e-6)
    ext = region_extent(p, np.zeros(2), directions(4))
    assert ext == pytest.approx([0.2, 0.15, 0.2, 0.15], abs=1e-6)


def test_friction_pyramid_decides_on_a_tilted_ground():
    tilted = (np.sin(0.5), 0.0, np.cos(0.5))  # a 0.5 rad slope: needs mu >= tan(0.5) = 0.55
    assert is_feasible(_rect(0.8, tilted), np.zeros(2)) is True
    assert is_feasible(_rect(0.4, tilted), np.zeros(2)) is False


@pytest.fixture(scope="module")
def standing():
    """The Go2 standing on flat ground under a joint PD, and a problem builder for it."""
    world = World(make_terrain("flat", 0.0, 0, TerrainConfig()))
    state = world.reset()
    q0 = state.q.copy()
    for _ in range(400):
        world.step(60.0 * (q0 - state.q) - 2.0 * state.dq)
        state = world.state()
    mass = float(world.model.body_subtreemass[world.index.base_body])
    return state, ProblemBuilder(world.robot, world.terrain, 0.022, mass)


def _problem(standing, capacity=None, mu=0.8):
    state, builder = standing
    cap = np.ones(12) if capacity is None else capacity
    return builder.build(state, np.ones(4, dtype=bool), np.full(4, mu), cap)


def test_robot_stance_feasible_at_its_com_and_ray_extents_match_bisection(standing):
    state, _ = standing
    p = _problem(standing)
    c = state.com[0:2]
    assert state.foot_contact.all()
    check = feasible_margin(p, c)
    assert check.feasible and 0.1 < check.margin < 0.2
    assert is_feasible(p, c + [0.6, 0.0]) is False
    dirs = directions(6)
    ext = region_extent(p, c, dirs)
    for u, e in zip(dirs, ext, strict=True):
        lo, hi = 0.0, 1.0  # bisection on the feasibility LP along the same ray
        for _ in range(20):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if is_feasible(p, c + mid * u) else (lo, mid)
        assert e == pytest.approx(lo, abs=1e-4)
    # the margin's sign agrees with the feasibility LP at random points
    rng = np.random.default_rng(0)
    for xy in c + rng.uniform(-0.35, 0.35, size=(8, 2)):
        m = feasible_margin(p, xy)
        assert m.feasible == is_feasible(p, xy) == (m.margin >= 0)


def test_torque_limits_and_a_lost_joint_shrink_the_region(standing):
    state, _ = standing
    c = state.com[0:2]
    assert is_feasible(_problem(standing, capacity=np.full(12, 0.01)), c) is False
    lost = np.ones(12)
    lost[8] = 0.0  # RL calf gives no torque
    dirs = directions(8)
    healthy = region_extent(_problem(standing), c + [0.05, -0.05], dirs)
    faulty = region_extent(_problem(standing, capacity=lost), c + [0.05, -0.05], dirs)
    toward_rl = 3  # 135 deg: toward the rear-left foot
    assert faulty[toward_rl] < healthy[toward_rl] - 0.05
    locked = lost.copy()
    locked[8] = np.inf  # a locked calf holds any torque: no smaller than healthy
    assert region_extent(_problem(standing, capacity=locked), c, dirs) == pytest.approx(
        region_extent(_problem(standing), c, dirs), abs=1e-6
    )


def test_zmp_and_cop_equal_the_com_projection_when_standing_still():
    stab = StabilityObserver(MetricsConfig(trace_every=5))
    feas = FeasibleRegionObserver()
    row = run_trial(
        TrialSpec(terrain="flat", duration=1.0, vx=0.0, gait="stand"), observers=[stab, feas]
    )
    assert row["outcome"] == "success"
    tr = np.array(stab.trace)
    quiet = tr[tr[:, 0] > 0.5]
    assert len(quiet) > 40
    com, cop, zmp = quiet[:, 4:6], quiet[:, 6:8], quiet[:, 8:10]
    assert np.abs(zmp - com).max() < 0.003  # ZMP sign convention: static ZMP = COM
    assert np.abs(cop - com).max() < 0.003
    assert row["feasible_checks"] >= 8 and row["feasible_fraction"] == 1.0
    assert row["feasible_margin_min"] > 0.1 and row["feasible_lp_fail"] == 0


def test_the_qp_feasibility_check_agrees_with_the_lp():
    """is_feasible (min-norm QP, quadprog) and is_feasible_lp (HiGHS) on the states of a real
    trot with the COM moved around: the same answer everywhere, both answers present."""
    from bench.feasible import FeasibleRegionObserver, is_feasible_lp

    problems = []

    class Keep(FeasibleRegionObserver):
        def on_step(self, ctx, state, cmd, plan, tau):
            super().on_step(ctx, state, cmd, plan, tau)
            if self._k % 50 == 1 and self._settled:
                legs = np.ones(4, dtype=bool)
                problems.append(
                    (self._builder.build(state, legs, np.full(4, 0.8), np.ones(12)), state.com)
                )

    run_trial(TrialSpec(terrain="rough", difficulty=0.5, duration=1.5), observers=[Keep()])
    rng = np.random.default_rng(0)
    answers = []
    for p, com in problems:
        for shift in rng.normal(0.0, 0.15, size=(6, 2)):
            c = com[0:2] + shift
            qp, lp = is_feasible(p, c), is_feasible_lp(p, c)
            assert qp == lp
            answers.append(qp)
    assert True in answers and False in answers


# -- the fast margin (DAQP on the decomposed ray LPs) against the linprog reference ----------
def _trial_problems(spec: TrialSpec, every: int = 25, observer=None):
    """(problems with the COM of the states they were built from, the row) of a short trial."""
    problems = []

    class Keep(FeasibleRegionObserver):
        def on_step(self, ctx, state, cmd, plan, tau):
            super().on_step(ctx, state, cmd, plan, tau)
            if self._k % every == 1 and self._settled:
                legs = np.ones(4, dtype=bool)
                p = self._builder.build(state, legs, np.full(4, 0.8), np.ones(12))
                problems.append((p, state.com[0:2].copy()))

    obs = observer if observer is not None else Keep()
    if observer is not None:  # keep the observer's class: wrap its on_step instead
        inner = obs.on_step

        def on_step(ctx, state, cmd, plan, tau):
            inner(ctx, state, cmd, plan, tau)
            if obs._k % every == 1 and obs._settled:
                legs = np.ones(4, dtype=bool)
                p = obs._builder.build(state, legs, np.full(4, 0.8), np.ones(12))
                problems.append((p, state.com[0:2].copy()))

        obs.on_step = on_step
    row = run_trial(spec, observers=[obs])
    return problems, row


STAIRS = TrialSpec(terrain="stairs", difficulty=0.5, seed=1, duration=1.5)
FEASIBLE_COLUMNS = (
    "feasible_checks",
    "feasible_fraction",
    "feasible_margin_min",
    "feasible_margin_mean",
    "feasible_first_fail_s",
    "feasible_lp_fail",
)


@pytest.fixture(scope="module")
def stairs_run():
    """A short stairs trial whose observer first ran another trial (any state it kept would
    carry over), with the problems of its states."""
    obs = FeasibleRegionObserver()
    run_trial(TrialSpec(terrain="rough", difficulty=0.5, seed=3, duration=0.8), observers=[obs])
    return _trial_problems(STAIRS, observer=obs)


def _same_check(fast, ref):
    assert fast.ok and ref.ok
    assert fast.feasible == ref.feasible
    assert fast.margin == pytest.approx(ref.margin, abs=1e-7)


def test_the_inside_radius_decomposes_into_ray_extents(standing, stairs_run):
    """The joint LP (one force set per direction, sharing r) equals the smallest of the
    per-direction ray LPs wherever com is feasible: the force sets are independent."""
    from bench import lp

    state, _ = standing
    cases = [
        (_rect(), np.zeros(2)),
        (_rect(), np.array([0.1, -0.05])),
        (_problem(standing), state.com[0:2]),
    ]
    cases += [(p, c) for p, c in stairs_run[0][::3]]
    dirs = directions(8)
    for p, c in cases:
        status, joint = lp.inside_reference(p, c, dirs)
        assert status == 0
        assert np.min(region_extent_lp(p, c, dirs)) == pytest.approx(joint, abs=1e-9)
        assert np.min(region_extent(p, c, dirs)) == pytest.approx(joint, abs=1e-9)


def test_fast_margin_equals_the_linprog_margin_on_trial_states(stairs_run):
    problems, _ = stairs_run
    assert len(problems) >= 8
    rng = np.random.default_rng(1)
    inside = outside = 0
    for p, com in problems:
        for shift in [np.zeros(2), *rng.normal(0.0, 0.15, size=(3, 2))]:
            fast, ref = feasible_margin(p, com + shift), feasible_margin_lp(p, com + shift)
            _same_check(fast, ref)
            inside, outside = inside + fast.feasible, outside + (not fast.feasible)
    assert inside > 10 and outside > 10


def test_fast_margin_on_constructed_cases(standing):
    state, _ = standing
    c = state.com[0:2]
    infeasible = _problem(standing, capacity=np.full(12, 0.01))  # no static solution at all
    lost = np.ones(12)
    lost[8] = 0.0
    cases = [
        (_rect(), np.zeros(2)),
        (_rect(), np.array([0.2, 0.15])),  # a corner: on the boundary
        (_rect(), np.array([1.0, 0.0])),
        (_rect(), np.array([0.3, -0.4])),
        (_rect(0.4, (np.sin(0.5), 0.0, np.cos(0.5))), np.zeros(2)),  # friction too low
        (_problem(standing), c),
        (_problem(standing), c + [0.6, 0.0]),
        (_problem(standing, capacity=lost), c + [-0.1, 0.1]),
        (infeasible, c),
    ]
    for n_dirs in (8, 6):
        for p, xy in cases:
            _same_check(feasible_margin(p, xy, n_dirs), feasible_margin_lp(p, xy, n_dirs))
    assert feasible_margin(infeasible, c).margin == -2.0
    for p, xy in cases:  # rays from outside may still cross the region
        fast, ref = region_extent(p, xy, directions(8)), region_extent_lp(p, xy, directions(8))
        assert np.array_equal(np.isnan(fast), np.isnan(ref))
        assert fast[~np.isnan(fast)] == pytest.approx(ref[~np.isnan(ref)], abs=1e-9)


def test_uncertified_daqp_answers_fall_back_to_highs(standing, monkeypatch):
    """With a certificate that never holds every LP goes to linprog: the same results."""
    from bench import lp

    state, _ = standing
    p, c = _problem(standing), state.com[0:2]
    expected = [feasible_margin(p, c + s) for s in ([0.0, 0.0], [0.5, 0.1])]
    monkeypatch.setattr(lp, "TOL", -1.0)
    for s, e in zip(([0.0, 0.0], [0.5, 0.1]), expected, strict=True):
        _same_check(feasible_margin(p, c + s), e)


def test_observer_state_does_not_leak_between_trials(stairs_run):
    """The same rows from an observer that ran another trial before and from a fresh one."""
    _, reused = stairs_run
    _, fresh = _trial_problems(STAIRS, every=10**9)
    for key in FEASIBLE_COLUMNS:
        assert reused[key] == pytest.approx(fresh[key], abs=1e-12, nan_ok=True), key
