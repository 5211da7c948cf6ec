"""The residual planner's swing hold: every late-swing foothold, or only the moved ones."""

from types import SimpleNamespace

import numpy as np

from planners.residual import SwingHold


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
