"""bench.predict on constructed grids whose AUCs and lead times are known."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from bench.predict import CRITERIA, fall_prediction, roc_auc, section
from bench.report import md_table


def test_roc_auc_known_values():
    assert roc_auc([3, 4, 5], [0, 1, 2]) == 1.0
    assert roc_auc([0, 1, 2], [3, 4, 5]) == 0.0
    assert roc_auc([1, 1], [1, 1]) == 0.5
    # 2 falls x 2 successes: pairs (2>1) (2<3) (4>1) (4>3): 3 of 4
    assert roc_auc([2, 4], [1, 3]) == 0.75
    assert np.isnan(roc_auc([], [1.0]))
    assert roc_auc([2.0, np.nan], [1.0]) == 1.0  # a missing value is left out


def _grid():
    """4 falls, 4 successes. margin_min separates them perfectly (falls lower); the tilt is
    uninformative (same values); the COM margin is violated 0.5 s and 1.5 s before two falls
    and in one success."""
    n = 8
    df = pd.DataFrame({c.column: np.zeros(n) for c in CRITERIA})
    df["outcome"] = ["fall"] * 4 + ["success"] * 4
    df["duration_s"] = [3.0, 4.0, 5.0, 6.0] + [15.0] * 4
    df["margin_min"] = [-0.1, -0.05, 0.01, 0.02] + [0.03, 0.04, 0.05, 0.06]
    df["cop_ip_tilt_max"] = 0.4
    violations = [{"margin": 2.5}, {"margin": 2.5}, {}, {}, {"margin": 9.0}, {}, {}, {}]
    df["stability_violations"] = [json.dumps(v) if v else "{}" for v in violations]
    df["feasible_first_fail_s"] = [2.9] + [np.nan] * 7
    return df


def test_fall_prediction_table():
    t = fall_prediction(_grid()).set_index("column")
    assert t.loc["margin_min", "auc"] == 1.0
    assert t.loc["cop_ip_tilt_max", "auc"] == 0.5
    assert t.loc["margin_min", "falls_flagged"] == 0.5
    assert t.loc["margin_min", "successes_flagged"] == 0.25
    assert t.loc["margin_min", "lead_s"] == pytest.approx(1.0)  # median of 0.5 and 1.5
    assert t.loc["feasible_margin_min", "lead_s"] == pytest.approx(0.1)
    assert t.loc["feasible_margin_min", "falls_flagged"] == 0.25
    assert np.isnan(t.loc["foot_slip_m", "lead_s"])  # no threshold
    assert (t.falls == 4).all() and (t.successes == 4).all()
    text = section(_grid(), md_table)
    assert "| COM to the support region | `margin_min` | 1.00 | 0.50 | 0.25 | 1.00 |" in text


def test_other_outcomes_are_left_out():
    df = _grid()
    df.loc[7, "outcome"] = "off_course"
    t = fall_prediction(df).set_index("column")
    assert t.loc["margin_min", "successes"] == 3


def test_a_sum_over_the_trial_is_scored_per_second():
    """Falls end early: 1 m of slip in 2 s is more than 3 m in 15 s."""
    df = _grid()
    df["foot_slip_m"] = [1.0, 1.0, 1.0, 1.0] + [3.0] * 4
    df["duration_s"] = [2.0] * 4 + [15.0] * 4
    t = fall_prediction(df).set_index("column")
    assert t.loc["foot_slip_m", "auc"] == 1.0
