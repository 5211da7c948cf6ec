"""bench.why: failure causes from constructed records with known answers, and one real replay."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from bench import why
from bench.compare import main as compare_main

DT = 0.002
SWING = 0.15


def _record(
    n: int = 1000,
    jump: tuple[float, float] | None = None,
    miss: float = 0.0,
    nonfoot_from: float | None = None,
) -> why.Record:
    """Two seconds of a trot's leg 0 (legs 1-3 stand on their plans): swings of 0.15 s every
    0.3 s, each planned 0.2 m ahead. ``jump`` (progress, size): in the last swing the plan
    moves that far forward at that swing progress; the last touchdown lands ``miss`` short
    of its plan. ``nonfoot_from``: a shin touches from that time on [s]."""
    t = np.arange(1, n + 1) * DT
    plan = np.zeros((n, 4, 2))
    foot = np.zeros((n, 4, 2))
    sched = np.ones((n, 4), dtype=bool)
    ttd = np.zeros((n, 4))
    phase = np.mod(t, 0.3)
    swinging = phase >= 0.15
    sched[:, 0] = ~swinging
    ttd[:, 0] = np.where(swinging, 0.3 - phase, 0.0)
    cycle = np.floor(t / 0.3)
    plan[:, 0, 0] = 0.2 * (cycle + 1)
    foot[:, 0, 0] = np.where(swinging, plan[:, 0, 0] - 0.1, 0.2 * cycle)
    last = 5  # the swing from 1.65 to 1.8 s, before the last touchdown
    in_last = swinging & (cycle == last)
    if jump is not None:
        prog, size = jump
        late = in_last & (1.0 - ttd[:, 0] / SWING >= prog)
        plan[late, 0, 0] += size
    # the touchdown after the last swing: the foot lands ``miss`` short of the plan
    td = np.flatnonzero(cycle == last + 1)
    foot[td, 0, 0] = plan[td[0] - 1, 0, 0] - miss
    plan[td, 0, 0] = plan[td[0] - 1, 0, 0]
    nonfoot = np.zeros(n, dtype=bool) if nonfoot_from is None else t >= nonfoot_from
    return why.Record(t, plan, foot, sched, ttd, nonfoot, SWING)


def test_touchdowns_measure_the_miss_and_the_switch_of_each_swing():
    rec = _record(jump=(0.6, 0.3), miss=0.12)
    tds = why.touchdowns(rec)
    assert [td.leg for td in tds] == [0] * len(tds)
    assert len(tds) == 6  # touchdowns at 0.3, 0.6, ..., 1.8 s
    assert tds[-1].t == pytest.approx(1.8, abs=DT)
    assert tds[-1].miss == pytest.approx(0.12)
    assert tds[-1].switch == pytest.approx(0.3)
    assert tds[-1].switch_progress == pytest.approx(0.6, abs=DT / SWING + 1e-9)
    assert all(td.miss < 1e-12 and td.switch < 1e-12 for td in tds[:-1])


def test_a_late_switch_that_misses_is_the_cause():
    row = why.cause(_record(jump=(0.6, 0.3), miss=0.12), "fall")
    assert row["cause"] == "late_switch"
    assert row["cause_leg"] == 0 and row["cause_t"] == pytest.approx(1.8, abs=DT)
    assert row["late_switches"] == 1 and row["late_switch_misses"] == 1 and row["misses"] == 1


def test_an_early_switch_is_not_late_and_a_miss_alone_is_a_touchdown_miss():
    row = why.cause(_record(jump=(0.2, 0.3), miss=0.12), "fall")
    assert row["cause"] == "touchdown_miss"
    assert row["late_switches"] == 0
    # a miss under the threshold is no miss: the shin contact before the end is the cause
    row = why.cause(_record(miss=0.03, nonfoot_from=1.5), "fall")
    assert row["cause"] == "body_contact" and row["cause_t"] == pytest.approx(1.5, abs=DT)


def test_contact_just_before_the_end_drift_and_balance():
    # a shin touching within lead_s of the end is the fall itself
    assert why.cause(_record(nonfoot_from=1.9), "fall")["cause"] == "balance"
    assert why.cause(_record(), "off_course")["cause"] == "drift"
    # a late switch the foot followed (no miss) is counted, not blamed
    row = why.cause(_record(jump=(0.6, 0.3)), "fall")
    assert row["cause"] == "balance" and row["late_switches"] == 1
    assert row["late_switch_misses"] == 0


def test_a_success_has_no_cause_and_counts_its_touchdowns():
    row = why.cause(_record(jump=(0.6, 0.3), miss=0.12), "success")
    assert row["cause"] == "" and row["touchdowns"] == 6 and row["late_switch_misses"] == 1


def test_bad_thresholds_are_refused():
    with pytest.raises(why.ConfigError):
        why.WhyConfig(miss_m=0.0)
    with pytest.raises(why.ConfigError):
        why.WhyConfig(late_progress=1.0)


def test_a_real_failed_trial_replays_and_gets_a_cause(tmp_path, capsys):
    out = tmp_path / "grid"
    grid = "--planners raibert --terrain stones --difficulties 0.75 --seeds 1 --first-seed 5"
    assert compare_main([*grid.split(), "--duration", "4", "--out", str(out), "--no-progress"]) == 0
    trials = pd.read_csv(out / "trials.csv")
    assert not trials.success.any()  # Raibert steps between the stones, at 2.2 s
    assert why.main([str(out), "--all"]) == 0
    rows = pd.read_csv(out / "why.csv")
    assert len(rows) == 1 and bool(rows.replay_matches.iloc[0])
    assert rows.cause.iloc[0] in why.CAUSES
    assert rows.touchdowns.iloc[0] >= 4
    assert "## raibert" in (out / "why.md").read_text()
    capsys.readouterr()
    # bad input: one line, exit 2, nothing written
    (out / "why.csv").unlink()
    assert why.main([str(out), "--planners", "nosuch"]) == 2
    assert "expected some of raibert" in capsys.readouterr().err
    assert why.main([str(tmp_path / "missing")]) == 2
    assert not (out / "why.csv").exists()
