"""The per-trial fault columns (bench.fault_metrics, bench.stability's *_after_fault) on real
short trials with a lost calf, and their absence without a fault."""

from __future__ import annotations

import pandas as pd
import pytest

from bench import three_leg
from bench.fault_metrics import recovery_time
from bench.schema import FAULT_COLUMNS, complete_row, read_csv, validate_row, write_csv
from bench.spec import TrialSpec
from bench.stability import suite_observers
from bench.trial import run_trial
from sim.faults import Course, draw_faults

COURSE = Course((0.0, 0.0), (-1.5, 12.5, -2.0, 2.0))
LOST_RL = TrialSpec(terrain="flat", seed=57, duration=6.8, vx=0.5, faults=("calf_loss",))
"""Seed 57 draws the RL calf at 4.08 s: the base dips below the three-legged band (to about
0.19 m), the stack stands up on three legs and walks on."""


def _row(spec: TrialSpec) -> dict:
    row = complete_row(run_trial(spec, observers=suite_observers()))
    validate_row(row)
    return row


@pytest.fixture(scope="module")
def lost_rl() -> dict:
    return _row(LOST_RL)


def test_a_lost_calf_is_detected_within_tens_of_ms(lost_rl):
    (ev,) = draw_faults(LOST_RL.faults, LOST_RL.rng, COURSE)
    assert ev.leg == "RL" and lost_rl["fault_time_s"] == pytest.approx(ev.time, abs=0.0021)
    lat = lost_rl["detection_latency_s"]
    assert 0.0 < lat < 0.05
    assert lost_rl["detection_time_s"] == pytest.approx(lost_rl["fault_time_s"] + lat)


def test_the_robot_stands_again_on_three_legs_and_walks_on(lost_rl):
    assert lost_rl["outcome"] != "fall"
    # it left the band first (a recovery of 0 would mean it never did), then held it
    assert 0.15 < lost_rl["recovery_time_s"] < 1.0
    assert 0.1 < lost_rl["distance_after_fault_m"] < lost_rl["distance_m"]


def test_the_stability_criteria_after_the_fault_are_its_worst(lost_rl):
    calm = _row(TrialSpec(**{**LOST_RL.to_dict(), "faults": ()}))
    assert all(calm[c] is None for c in FAULT_COLUMNS)
    tilt = lost_rl["cop_ip_tilt_max_after_fault"]
    assert tilt <= lost_rl["cop_ip_tilt_max"]
    assert tilt > 2.0 * calm["cop_ip_tilt_max"]  # 0.80 against 0.18 rad: the pendulum tips over
    assert 0.0 < lost_rl["zmp_cop_dist_max_after_fault"] <= lost_rl["zmp_cop_dist_max"]


def test_a_fall_after_the_fault_is_detected_but_not_recovered():
    spec = TrialSpec(terrain="flat", seed=20, duration=6.8, vx=0.5, faults=("calf_loss",))
    row = run_trial(spec)  # seed 20: the FL calf at 4.36 s
    assert row["outcome"] == "fall"
    assert 0.0 < row["detection_latency_s"] < 0.05
    assert row["recovery_time_s"] is None
    assert row["distance_after_fault_m"] < row["distance_m"]


def test_a_trial_ending_before_its_fault_has_no_fault_columns():
    row = _row(TrialSpec(terrain="flat", seed=57, duration=1.0, vx=0.5, faults=("calf_loss",)))
    assert row["fault_time_s"] is None
    assert all(row[c] is None for c in FAULT_COLUMNS)


def test_three_leg_figures_and_trial_rows_share_one_recovery_definition():
    assert three_leg.recovery_time is recovery_time


def test_files_written_before_the_fault_columns_read_them_empty(tmp_path, lost_rl):
    path = tmp_path / "trials.csv"
    write_csv(path, [lost_rl])
    old = pd.read_csv(path, dtype=str, keep_default_na=False).drop(columns=list(FAULT_COLUMNS))
    old.to_csv(path, index=False)
    df = read_csv(path)
    assert df[list(FAULT_COLUMNS)].isna().all().all()
    assert df.fault_time_s.iloc[0] == lost_rl["fault_time_s"]


def test_a_false_alarm_in_a_fault_free_trial_keeps_its_time():
    """A detector made hair-trigger (any residual above 0.01 N m for one tick, on a joint that
    kept up to 99 % of its torque) declares a fault in a fault-free trot: the row keeps that
    time with no fault_time_s (a false alarm); the other fault columns stay empty."""
    from controllers.fault_detect import DetectorConfig
    from controllers.stack import StackConfig

    cfg = StackConfig(detector=DetectorConfig(r_min=0.01, max_capacity=0.99, persist=1))
    row = run_trial(TrialSpec(terrain="flat", seed=3, duration=1.5, vx=0.5), stack_cfg=cfg)
    assert row["fault_time_s"] is None and row["detection_time_s"] is not None
    assert 0.0 < row["detection_time_s"] < 1.5
    from bench.fault_metrics import COLUMNS

    assert all(row[c] is None for c in COLUMNS if c != "detection_time_s")


def test_a_push_before_the_calf_loss_does_not_start_the_clock():
    """results/faults, seed 1: a push at 5.53 s, the RL calf lost at 7.57 s. The detection
    latency is the calf's (10 ms), not 2 s from the push; fault_time_s stays the push's."""
    spec = TrialSpec(terrain="flat", seed=1, duration=8.5, vx=0.5, faults=("calf_loss", "push"))
    row = run_trial(spec)
    assert row["fault_time_s"] == pytest.approx(5.53, abs=0.01)
    assert "RL calf zero torque at 7.57 s" in row["fault_desc"]
    assert 0.0 < row["detection_latency_s"] < 0.05
    assert row["detection_time_s"] == pytest.approx(7.57 + row["detection_latency_s"], abs=0.01)
