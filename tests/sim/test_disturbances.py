"""The flat family's difficulty-graded push train (sim.disturbances)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.spec import TrialSpec
from sim.disturbances import PushTrain, disturbances_for
from sim.exceptions import ConfigError
from sim.faults import FaultInjector, Push


def test_no_push_at_difficulty_zero_and_none_off_flat() -> None:
    spec = TrialSpec(terrain="flat", difficulty=0.0, seed=3)
    assert disturbances_for("flat", 0.0, spec.rng, 15.0) == ()
    assert disturbances_for("rough", 1.0, spec.rng, 15.0) == ()


def test_train_impulse_times_and_directions() -> None:
    train = PushTrain()
    pushes = train.draw(0.5, np.random.default_rng(7), 15.0)
    # first push in [2, 2.5] s, one every 2 s: 7 before 15 s
    assert len(pushes) == 7
    times = np.array([p.time for p in pushes])
    assert np.all((times - train.first) % train.period <= train.jitter + 1e-12)
    for p in pushes:
        assert np.linalg.norm(p.impulse(0.002)) == pytest.approx(0.5 * train.max_impulse)
        off_side = abs(abs(math.atan2(p.force[1], p.force[0])) - 0.5 * math.pi)
        assert off_side <= math.radians(train.spread_deg) + 1e-12
        assert p.force[2] == 0.0
    sides = {math.copysign(1.0, p.force[1]) for p in pushes}
    assert sides == {-1.0, 1.0}
    assert pushes == train.draw(0.5, np.random.default_rng(7), 15.0)


def test_bad_train_config() -> None:
    with pytest.raises(ConfigError, match="period > duration"):
        PushTrain(period=0.05)
    with pytest.raises(ConfigError, match="jitter"):
        PushTrain(jitter=5.0)


def test_disturbances_are_not_counted_as_faults() -> None:
    push = Push("push1", (0.0, 100.0, 0.0), 0.0, 0.1)
    inj = FaultInjector((), 0.002, (push,))
    inj.onsets["push1"] = 0.0
    row = inj.summary(5.0, False)
    assert row["fault_desc"] is None and row["faults_occurred"] == 0
    assert row["time_to_failure_after_fault_s"] is None
    assert row["disturbance_desc"].startswith("push1: 100 N toward 90 deg")


def test_pushes_move_the_real_robot_sideways() -> None:
    """The real stack on flat ground, 4.5 s (one push at ~2.3 s, seed 500): 15 N s at
    difficulty 0.5 throws the base off its line by more than 10 cm, where difficulty 0 leaves
    it within a few centimetres."""
    from bench.trial import run_trial

    rows = [
        run_trial(
            TrialSpec(planner="raibert", terrain="flat", difficulty=d, seed=500, duration=4.5)
        )
        for d in (0.0, 0.5)
    ]
    assert rows[0]["disturbance_desc"] is None and rows[0]["cross_track_max"] < 0.05
    assert "15.0 N s" in rows[1]["disturbance_desc"]
    assert rows[1]["cross_track_max"] > 0.10
    assert rows[1]["fault_desc"] is None
