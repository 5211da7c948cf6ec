"""policies.keep_safe: residual_100hz with keep_safe on, the rest unchanged."""

from planners.residual import ResidualPlanner
from policies.keep_safe import ResidualKeepSafe100Hz
from policies.residual import PLAN_PERIOD, planner_every_plan


def test_it_is_residual_100hz_with_keep_safe():
    planner = ResidualKeepSafe100Hz()
    base = planner_every_plan()
    assert isinstance(planner, ResidualPlanner)
    assert planner.cfg.keep_safe and not base.cfg.keep_safe
    assert planner.cfg.policy_dt == PLAN_PERIOD and planner.keep is not None
    assert planner.hazard is not None
    assert {k: v for k, v in vars(planner.cfg).items() if k != "keep_safe"} == {
        k: v for k, v in vars(base.cfg).items() if k != "keep_safe"
    }
