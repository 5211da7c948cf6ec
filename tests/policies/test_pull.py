"""policies.pull: the previous foothold's pull on the cell actor's deployed choice."""

import dataclasses
import math

import numpy as np
import pytest

from policies.env import EnvConfig, ResidualFootstepEnv
from policies.pull import PulledPolicy, ResidualPull100Hz
from policies.residual import load_policy
from sim.exceptions import ConfigError


def _case(terrain: str):
    env = ResidualFootstepEnv(EnvConfig(episode_time=1.0))
    env.reset(seed=0, options={"terrain": terrain, "difficulty": 0.6})
    env.step(np.zeros(12))
    ctx, nominal = env._context_nominal()
    return load_policy(), ctx, nominal


@pytest.fixture(scope="module")
def case():
    return _case("gaps")


def _turned(ctx, yaw: float):
    """The context with the base turned to ``yaw`` (the heading frame turns with it)."""
    rpy = np.array(ctx.state.rpy, dtype=float)
    rpy[2] = yaw
    return dataclasses.replace(ctx, state=dataclasses.replace(ctx.state, rpy=rpy))


def test_weight_zero_is_the_deployed_best_cell(case):
    policy, ctx, nominal = case
    np.testing.assert_array_equal(PulledPolicy(policy, 0.0)(ctx, nominal), policy(ctx, nominal))


@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_a_strong_pull_takes_the_cell_under_the_previous_foothold(case, yaw):
    policy, ctx, nominal = case
    ctx = _turned(ctx, yaw)
    pulled = PulledPolicy(policy, 100.0)  # 100 x 50 per cell: beyond every other score
    free = pulled(ctx, nominal).reshape(4, 3)
    res = pulled.res
    # leg 0's previous foothold: 3 cells ahead and 2 to the left of its nominal, heading frame
    hx, hy = 3 * res, 2 * res
    c, s = math.cos(yaw), math.sin(yaw)
    pulled.prev = nominal[:, 0:2].copy()
    pulled.prev[0] += [c * hx - s * hy, s * hx + c * hy]
    pulled.prev[1:] = np.nan
    pulled.prev_td = float(ctx.state.t) + np.asarray(ctx.time_to_touchdown)
    a = pulled(ctx, nominal).reshape(4, 3)
    k = int(np.argmin(np.hypot(pulled._cx - hx, pulled._cy - hy)))
    np.testing.assert_allclose(a[0, 0:2], pulled._cell_act[k])
    assert not np.allclose(a[0, 0:2], free[0, 0:2])
    np.testing.assert_array_equal(a[1:], free[1:])  # no previous foothold: no pull
    # another touchdown: no pull either
    pulled.prev[0] = nominal[0, 0:2] + [c * hx - s * hy, s * hx + c * hy]
    pulled.prev_td = pulled.prev_td + 0.1
    np.testing.assert_array_equal(pulled(ctx, nominal), free.reshape(12))


def test_the_pull_remembers_the_foothold_the_planner_will_use():
    policy, ctx, nominal = _case("stones")
    pulled = PulledPolicy(policy, 0.5)
    a = pulled(ctx, nominal)
    unsafe = policy.unsafe(ctx, nominal)
    assert unsafe.any() and not unsafe.all()  # FL, FR off the stones: the policy moves them
    moved = policy.env_cfg.action.residual(a, float(ctx.state.rpy[2]))[:, 0:2]
    np.testing.assert_allclose(pulled.prev[~unsafe], nominal[~unsafe, 0:2])
    np.testing.assert_allclose(pulled.prev[unsafe], nominal[unsafe, 0:2] + moved[unsafe])
    assert np.abs(moved[unsafe]).max() > 0.02
    with pytest.raises(ConfigError, match="weight"):
        PulledPolicy(policy, -1.0)
    planner = ResidualPull100Hz()
    assert planner.pulled.weight == 0.5 and planner.cfg.hazard_only
