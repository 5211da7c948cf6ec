"""sim.geometry: the one support-geometry implementation and its degenerate-case convention."""

import math

import numpy as np
import pytest

import bench.stability
import planners.guards
from planners.guards import GuardConfig, SafetyGuards
from sim import geometry
from sim.geometry import convex_hull, shortest_edge, signed_distance, support_geometry


def test_every_caller_uses_the_one_implementation():
    for name in ("support_geometry", "support_margin", "convex_hull", "SupportGeometry"):
        assert getattr(planners.guards, name) is getattr(geometry, name)
    for name in ("convex_hull", "signed_distance", "polygon_area", "shortest_edge", "cop", "zmp"):
        assert getattr(bench.stability, name) is getattr(geometry, name)


@pytest.mark.parametrize(
    ("points", "margin", "area", "edge"),
    [
        (np.zeros((0, 2)), math.nan, 0.0, math.nan),  # no feet: no polygon
        (np.array([[0.3, 0.4]]), -0.5, 0.0, math.nan),  # a point: no edge
        (np.array([[0.3, 0.4], [0.3, 0.4]]), -0.5, 0.0, math.nan),  # duplicates: a point
        (np.array([[-1.0, 1.0], [1.0, 1.0]]), -1.0, 0.0, 2.0),  # a segment
        (np.array([[-1.0, 1.0], [0.0, 1.0], [1.0, 1.0]]), -1.0, 0.0, 2.0),  # collinear
        (np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]), 1.0, 4.0, 2.0),
    ],
)
def test_degenerate_supports_follow_one_convention(points, margin, area, edge):
    geo = support_geometry(points, np.zeros(2))
    for got, want in ((geo.margin, margin), (geo.area, area), (geo.min_edge, edge)):
        assert (math.isnan(got) and math.isnan(want)) or got == pytest.approx(want)
    hull = convex_hull(points)
    # the array functions the metrics use agree with support_geometry on every case
    same = signed_distance(np.zeros(2), hull)
    assert (math.isnan(same) and math.isnan(margin)) or same == pytest.approx(margin)
    se = shortest_edge(hull)
    assert (math.isnan(se) and math.isnan(edge)) or se == pytest.approx(edge)


def test_support_guard_scales_to_zero_without_stance_feet():
    guards = SafetyGuards(cfg=GuardConfig(support=True))
    assert guards.support_scale(math.nan) == 0.0
    assert guards.support_scale(-math.inf) == 0.0
    assert guards.support_scale(1.0) == 1.0


def test_guard_margin_matches_the_former_numpy_implementation():
    """The guards' margin was a numpy implementation; the shared pure-Python one agrees with
    it to rounding on random non-degenerate supports (max 2.2e-16 over 20,000 draws)."""
    rng = np.random.default_rng(0)
    for _ in range(500):
        pts = rng.normal(size=(int(rng.integers(3, 5)), 2)) * 0.2
        c = rng.normal(size=2) * 0.15
        hull = convex_hull(pts)
        nxt = np.roll(hull, -1, axis=0)
        e = nxt - hull
        inward = np.column_stack([-e[:, 1], e[:, 0]]) / np.hypot(e[:, 0], e[:, 1])[:, None]
        d = np.sum(inward * (c[None, :] - hull), axis=1)
        if np.all(d >= 0):
            assert support_geometry(pts, c).margin == pytest.approx(d.min(), abs=1e-12)
        else:
            assert support_geometry(pts, c).margin < 0
