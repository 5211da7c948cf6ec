"""The residual planner's swing hold: every late-swing foothold, or only the moved ones."""

from types import SimpleNamespace

import numpy as np

from planners.residual import SafeKeep, SwingHold


def _ctx(t: float, ttd: float) -> SimpleNamespace:
    """All four legs in a 0.2 s swing, touching down at ``t + ttd``."""
    return SimpleNamespace(
        state=SimpleNamespace(t=t),
        contact=np.zeros(4, dtype=bool),
        time_to_touchdown=np.full(4, ttd),
        swing_time=0.2,
    )


def _run(hold: SwingHold, moves: list[np.ndarray]) -> np.ndarray:
    """Plan a swing's ticks (touchdown at 0.2 s) with the prior drifting 1 cm per tick and
    the residual ``moves[k]`` (4, 3) at tick k; returns the last tick's footholds."""
    out = None
    for k, res in enumerate(moves):
        t = 0.02 * k
        nominal = np.column_stack([np.full(4, 0.01 * k), np.zeros(4), np.zeros(4)])
        out, _ = hold.apply(_ctx(t, 0.2 - t), nominal + res, nominal, res)
    assert out is not None
    return out


def test_every_late_foothold_is_held_by_default():
    moves = [np.zeros((4, 3)) for _ in range(9)]
    out = _run(SwingHold(0.5), moves)
    # held at the last foothold before progress 0.5 (tick 4, 4 cm) while the prior moved on
    np.testing.assert_allclose(out[:, 0], 0.04)


def test_moved_only_holds_the_moved_legs_and_lets_the_others_follow_the_prior():
    moves = [np.zeros((4, 3)) for _ in range(9)]
    for k in range(2, 4):  # the residual moves leg 1 early in the swing, leg 2 never
        moves[k][1, 0] = 0.1
    moves[6][3, 1] = 0.05  # and leg 3 late, once
    hold = SwingHold(0.5, moved_only=True)
    out = _run(hold, moves)
    np.testing.assert_allclose(out[[0, 2], 0], 0.08)  # followed the prior to the last tick
    np.testing.assert_allclose(out[1, 0], 0.04)  # held from progress 0.5 (its residual then 0)
    np.testing.assert_allclose(out[3, 0:2], [0.06, 0.05])  # its late move kept, then held
    late = hold.holding(_ctx(0.16, 0.04))
    assert list(late) == [False, True, False, True]
    # a new swing (another touchdown target) releases every leg
    nominal = np.zeros((4, 3))
    out, _ = hold.apply(_ctx(0.3, 0.05), nominal, nominal, np.zeros((4, 3)))
    assert not hold.holding(_ctx(0.3, 0.05)).any() and np.all(out == 0.0)


def _gap_hazard(ctx, footholds: np.ndarray) -> np.ndarray:
    """Unsafe: x in the gap (0.10, 0.30) m."""
    x = np.asarray(footholds)[:, 0]
    return (x > 0.10) & (x < 0.30)


def test_safe_keep_keeps_a_swinging_leg_off_a_gap_it_would_switch_into():
    keep = SafeKeep()
    nominal = np.zeros((4, 3))
    ctx = _ctx(0.0, 0.2)
    first = np.array([[0.05, 0, 0], [0.32, 0, 0], [0.2, 0, 0], [0.05, 0, 0]])
    out, res, n = keep.apply(ctx, first, nominal, first, _gap_hazard)
    assert n == 0 and np.array_equal(out, first)  # nothing sent before: nothing to keep
    # next call, same touchdown: leg 0 switches into the gap (kept), leg 1 moves on safe
    # ground (followed), leg 2 stays in the gap it was in (no safe one to keep), leg 3 is in
    # stance (plans the next touchdown: followed)
    ctx2 = _ctx(0.01, 0.19)
    ctx2.contact = np.array([False, False, False, True])
    second = np.array([[0.2, 0, 0], [0.35, 0, 0], [0.25, 0, 0], [0.2, 0, 0]])
    out, res, n = keep.apply(ctx2, second, nominal, second, _gap_hazard)
    assert n == 1 and keep.kept == 1
    np.testing.assert_allclose(out[:, 0], [0.05, 0.35, 0.25, 0.2])
    np.testing.assert_allclose(res[0], [0.05, 0, 0])  # the kept foothold's offset
    # and it keeps keeping it while the new ones stay unsafe; a new touchdown releases it
    out, _, n = keep.apply(_ctx(0.02, 0.18), second, nominal, second, _gap_hazard)
    assert n == 1 and out[0, 0] == 0.05
    out, _, n = keep.apply(_ctx(0.3, 0.2), second, nominal, second, _gap_hazard)
    assert n == 0 and out[0, 0] == 0.2


def test_the_residual_planner_refuses_keep_safe_without_a_hazard_test():
    import pytest

    from planners.residual import ResidualConfig, ResidualPlanner
    from sim.exceptions import ConfigError

    with pytest.raises(ConfigError, match="hazard test"):
        ResidualPlanner(cfg=ResidualConfig(keep_safe=True))
