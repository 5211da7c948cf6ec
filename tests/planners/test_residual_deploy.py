"""The residual planner's deploy switches: the residual acts only where the prior's foothold
is unsafe (``hazard_only``), and the legs it leaves alone keep the prior's own foothold,
unguarded (``guard_moved_only``); the guards' ``legs`` mask behind the second."""

from __future__ import annotations

import numpy as np
import pytest

from planners.guards import GuardConfig, SafetyGuards
from planners.residual import ResidualConfig, ResidualPlanner, zero_policy
from sim.exceptions import ConfigError
from tests.planners.test_guards import _ctx, _stand_footholds


class _Prior:
    """A prior whose footholds are fixed: the stand footholds with FL pushed far forward
    (out of the workspace, so the guards clamp it)."""

    name = "fixed"

    def __init__(self, far: float = 0.6) -> None:
        self.f = _stand_footholds()
        self.f[0, 0] += far

    def reset(self, seed: int = 0) -> None:
        pass

    def nominal(self, ctx):
        return self.f.copy()


def _push_x(ctx, nominal):
    """Every leg +0.2 of the box along heading x (5 cm at the 0.25 m box)."""
    a = np.zeros((4, 3))
    a[:, 0] = 0.2
    return a.ravel()


def test_by_default_the_guards_clamp_the_prior_even_without_a_residual():
    plan = ResidualPlanner(_Prior(), zero_policy, ResidualConfig()).plan(_ctx())
    assert plan.counters["guard_workspace"] >= 1
    assert plan.footholds[0, 0] < _Prior().f[0, 0] - 0.1  # pulled back into reach


def test_guard_moved_only_with_no_residual_is_the_prior_exactly():
    cfg = ResidualConfig(guard_moved_only=True)
    plan = ResidualPlanner(_Prior(), zero_policy, cfg).plan(_ctx())
    np.testing.assert_array_equal(plan.footholds, _Prior().f)
    assert plan.counters["guard_clamps"] == 0


def test_guard_moved_only_guards_the_moved_legs():
    moved_fl = lambda ctx, nominal: np.r_[0.2, 0.0, 0.0, np.zeros(9)]  # noqa: E731
    cfg = ResidualConfig(guard_moved_only=True)
    plan = ResidualPlanner(_Prior(), moved_fl, cfg).plan(_ctx())
    prior = _Prior().f
    assert plan.footholds[0, 0] < prior[0, 0] - 0.1  # FL moved, so clamped
    np.testing.assert_array_equal(plan.footholds[1:], prior[1:])  # the others untouched


def test_hazard_only_zeroes_the_action_of_the_safe_legs():
    ctx = _ctx()
    unsafe = np.array([False, True, False, True])
    cfg = ResidualConfig(hazard_only=True, guard_moved_only=True)
    planner = ResidualPlanner(_Prior(0.0), _push_x, cfg, hazard=lambda c, n: unsafe)
    plan = planner.plan(ctx)
    prior = _Prior(0.0).f
    np.testing.assert_array_equal(plan.footholds[~unsafe], prior[~unsafe])
    np.testing.assert_allclose(plan.footholds[unsafe, 0] - prior[unsafe, 0], 0.05, atol=1e-3)
    np.testing.assert_array_equal(plan.residual[~unsafe], 0.0)


def test_hazard_only_needs_a_hazard_test():
    with pytest.raises(ConfigError, match="hazard"):
        ResidualPlanner(_Prior(), zero_policy, ResidualConfig(hazard_only=True))


def test_the_legs_mask_of_the_guards():
    ctx = _ctx()
    guards = SafetyGuards(cfg=GuardConfig(support=False))
    f = _Prior().f
    everyone = guards.apply(ctx, f)
    np.testing.assert_array_equal(guards.apply(ctx, f, legs=np.ones(4, bool)).footholds,
                                  everyone.footholds)  # fmt: skip
    none = guards.apply(ctx, f, legs=np.zeros(4, bool))
    np.testing.assert_array_equal(none.footholds, f)
    assert none.clamps == 0
    # clearance alone: two footholds 2 cm apart; only the guarded one moves, by the whole 6 cm
    guards = SafetyGuards(cfg=GuardConfig(workspace=False, side=False, support=False))
    g = _stand_footholds()
    g[1, 0:2] = g[0, 0:2] + np.array([0.0, -0.02])
    both = guards.apply(ctx, g, legs=np.array([True, True, False, False]))
    one = guards.apply(ctx, g, legs=np.array([True, False, False, False]))
    d_both = np.linalg.norm(both.footholds[0, 0:2] - both.footholds[1, 0:2])
    assert d_both == pytest.approx(0.08)
    np.testing.assert_array_equal(one.footholds[1], g[1])
    assert np.linalg.norm(one.footholds[0, 0:2] - g[1, 0:2]) == pytest.approx(0.08)
