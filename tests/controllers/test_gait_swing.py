"""Gait timing and swing trajectories."""

import numpy as np
import pytest

from controllers.exceptions import ConfigError
from controllers.gait import GAITS, make_gait
from controllers.swing import SwingConfig, swing_apex, swing_reference


def test_trot_timing():
    g = make_gait("trot")
    assert g.stance_time == pytest.approx(0.15) and g.swing_time == pytest.approx(0.15)
    assert list(g.contact(0.0)) == [True, False, False, True]
    assert list(g.contact(0.16)) == [False, True, True, False]
    # Each leg is in stance exactly duty of the time.
    t = np.arange(0, 3.0, 0.001)
    frac = np.mean([g.contact(ti) for ti in t], axis=0)
    assert np.allclose(frac, 0.5, atol=0.005)
    table = g.table(0.0, 10, 0.03)
    assert table.shape == (10, 4) and (table[:, 0] == table[:, 3]).all()
    assert (table[:, 0] != table[:, 1]).all()
    # Time to touchdown: a leg in swing lands when its phase wraps.
    ttd = g.time_to_touchdown(0.2)  # FL in swing (phase 2/3), FR in stance (phase 1/6)
    assert ttd[0] == pytest.approx(0.1) and ttd[1] == pytest.approx(0.25)
    assert not g.contact(0.2 + ttd[0] - 1e-6)[0] and g.contact(0.2 + ttd[0] + 1e-6)[0]


def test_walk_has_three_feet_down_mostly_and_stand_all():
    walk = make_gait("walk")
    t = np.arange(0, 1.2, 0.002)
    n = np.array([walk.contact(ti).sum() for ti in t])
    assert n.min() >= 2 and np.mean(n == 3) > 0.9
    assert make_gait("stand").contact(0.37).all()
    assert set(GAITS) >= {"stand", "trot", "walk"}
    with pytest.raises(ConfigError, match="trot"):
        make_gait("gallop")


def test_swing_end_points_velocities_and_apex():
    p0 = np.array([[0.0, 0.0, 0.02], [0.1, -0.1, 0.10]])
    pf = np.array([[0.15, 0.02, 0.05], [0.25, -0.1, 0.0]])
    apex = swing_apex(p0[:, 2], pf[:, 2], SwingConfig(clearance=0.08))
    assert np.allclose(apex, [0.13, 0.18])
    T = 0.15
    for s, want in ((0.0, p0), (1.0, pf)):
        pos, vel, _ = swing_reference(p0, pf, apex, np.full(2, s), T)
        assert np.allclose(pos, want) and np.allclose(vel, 0.0)
    pos, vel, _ = swing_reference(p0, pf, apex, np.full(2, 0.5), T)
    assert np.allclose(pos[:, 2], apex) and np.allclose(vel[:, 2], 0.0)
    # Velocity is the derivative of position, acceleration of velocity.
    s = np.full(2, 0.3)
    h = 1e-6
    p1, v1, a1 = swing_reference(p0, pf, apex, s, T)
    p2, v2, _ = swing_reference(p0, pf, apex, s + h, T)
    assert np.allclose((p2 - p1) / (h * T), v1, atol=1e-4)
    assert np.allclose((v2 - v1) / (h * T), a1, atol=1e-2)
    # The apex clears the higher end point even when the hip limits it.
    limited = swing_apex(np.array([0.0]), np.array([0.1]), SwingConfig(), np.array([0.15]))
    assert limited[0] >= 0.1 + 0.02 - 1e-12
