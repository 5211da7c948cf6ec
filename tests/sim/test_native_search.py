"""The compiled spiral search (sim.native's `Spiral`) is Quad-SDK's numpy search bit for bit."""

import numpy as np
import pytest

import sim.native as native
from bench.spec import TrialSpec
from bench.trial import run_trial
from planners.guards import SafetyGuards
from planners.quadsdk import QuadSDKConfig, QuadSDKPlanner
from policies.teacher import TeacherPlanner
from sim.terrain_families import make_terrain

pytestmark = pytest.mark.skipif(not native.available(), reason="sim.native not built")


def _python(planner, monkeypatch):
    """`planner`'s search and hazard test on the numpy path."""
    monkeypatch.setattr(planner, "_native_spiral", lambda: None)
    return planner


@pytest.mark.parametrize("make", [QuadSDKPlanner, lambda: TeacherPlanner(grid=None)])
@pytest.mark.parametrize("family", ["stones", "gaps", "stairs"])
def test_search_and_hazard_are_the_numpy_paths(make, family, monkeypatch):
    """Random footholds over the map, inside and beyond its edges (the indices clamp), with
    previous footholds near and far and some NaN (a leg without one), the cost's ties."""
    terrain = make_terrain(family, 0.75, np.random.default_rng(5))
    compiled, python = make(), make()
    for p in (compiled, python):
        p.traversability(terrain)
    assert compiled._native_spiral() is not None
    _python(python, monkeypatch)
    rng = np.random.default_rng(6)
    xmin, xmax, ymin, ymax = terrain.extent
    for n in range(600):
        xs, ys = rng.uniform(xmin - 1, xmax + 1, 4), rng.uniform(ymin - 1, ymax + 1, 4)
        p_nom = np.column_stack([xs, ys])
        if n % 3 == 0:  # on the grid's vertices (ties in the spiral's cost)
            res = compiled._map.resolution
            p_nom = np.round(p_nom / res) * res
        p_prev = p_nom + rng.normal(0.0, 0.05 if n % 2 else 0.3, (4, 2))
        if n % 7 == 0:
            p_prev[rng.integers(4)] = np.nan
        assert np.array_equal(compiled.hazard_near(p_nom), python.hazard_near(p_nom))
        a, b = compiled.search(p_nom, p_prev), python.search(p_nom, p_prev)
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y, equal_nan=True)


def test_a_quadsdk_trial_is_the_same_row(monkeypatch, same_rows):
    """A whole quadsdk trial on stones (guard-aware searches among the plans) gives the same
    row with the compiled search as with numpy's."""
    spec = TrialSpec(planner="quadsdk", terrain="stones", difficulty=0.5, seed=2, duration=4.0)
    compiled = run_trial(spec)
    monkeypatch.setattr(QuadSDKPlanner, "_native_spiral", lambda self: None)
    monkeypatch.setattr(SafetyGuards, "_native_for", lambda self, terrain: None)
    python = run_trial(spec)
    same_rows(compiled, python)
    assert compiled["outcome"] == python["outcome"]


def test_the_guard_aware_search_is_the_numpy_path(plan_contexts, monkeypatch):
    """search(p_nom, p_prev, ctx) with its guard-aware step on every leg (the compiled
    candidates and guard test) against numpy's, on the contexts of a stones trial with
    footholds around the hips, where the guards reject some cells of many disks."""
    caps = plan_contexts(
        TrialSpec(planner="quadsdk", terrain="stones", difficulty=0.75, seed=3, duration=1.5,
                  vx=0.5)
    )  # fmt: skip
    cfg = QuadSDKConfig(guard_search_scope="all")  # the guard test on every leg
    compiled, python = QuadSDKPlanner(cfg), QuadSDKPlanner(cfg)
    compiled.guards, python.guards = SafetyGuards("go2"), SafetyGuards("go2", native=False)
    _python(python, monkeypatch)
    rng = np.random.default_rng(8)
    masked = 0
    tests = []
    feasible = compiled.guards.feasible
    compiled.guards.feasible = lambda *a: tests.append(1) or feasible(*a)
    for ctx in caps[40::2]:
        for p in (compiled, python):
            p.traversability(ctx.terrain)
        st = ctx.state
        hips = (st.pos + (st.R @ ctx.hips_body.T).T)[:, 0:2]
        p_nom = hips + rng.normal(0.0, 0.2, (4, 2))
        p_prev = p_nom + rng.normal(0.0, 0.05, (4, 2))
        a, b = compiled.search(p_nom, p_prev, ctx), python.search(p_nom, p_prev, ctx)
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y, equal_nan=True)
        masked += int(a[2].sum())
    assert compiled._native_spiral() is not None
    assert len(tests) > 20 and masked > 5, (len(tests), masked)  # guard tests changed choices
