"""Tests of bench.stats on hand-made frames with known answers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from bench import stats
from bench.schema import PAIR_COLUMNS


def frame(success_a, success_b, margins_a=None, margins_b=None, difficulty=0.5) -> pd.DataFrame:
    """Two planners on the same seeds (only the columns stats needs)."""
    rows = []
    for planner, succ, marg in (("a", success_a, margins_a), ("b", success_b, margins_b)):
        for seed, s in enumerate(succ):
            row = dict.fromkeys(PAIR_COLUMNS, "")
            row.update(
                terrain="rough",
                difficulty=difficulty,
                seed=seed,
                duration=5.0,
                vx=0.5,
                vy=0.0,
                yaw_rate=0.0,
                path_speed=0.25,
                gait="trot",
                terrain_resolution=np.nan,
            )
            m = marg[seed] if marg is not None else 0.0
            row.update(
                planner=planner,
                success=bool(s),
                outcome="success" if s else "fall",
                margin_min=m,
                trial_id=f"{planner}{seed}",
            )
            rows.append(row)
    return pd.DataFrame(rows)


def test_wilson_known_values():
    lo, hi = stats.wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = stats.wilson(5, 10)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert np.isnan(stats.wilson(0, 0)).all()


def test_mcnemar_exact():
    assert stats.mcnemar_exact(0, 6) == pytest.approx(2 * 0.5**6)
    assert stats.mcnemar_exact(3, 3) == pytest.approx(1.0)
    assert stats.mcnemar_exact(0, 0) == 1.0


def test_paired_success_counts_discordant_pairs():
    df = frame([1, 1, 1, 1, 1, 1, 0, 1], [0, 0, 0, 0, 0, 0, 0, 1])
    t = stats.paired_success(df)
    assert len(t) == 1
    r = t.iloc[0]
    assert (r.pairs, r.both, r.a_only, r.b_only, r.neither) == (8, 1, 6, 0, 1)
    assert r["diff"] == pytest.approx(0.75)
    assert r.diff_lo <= 0.75 <= r.diff_hi and r.diff_lo > 0
    assert r.p_mcnemar == pytest.approx(2 * 0.5**6)


def test_success_table():
    t = stats.success_table(frame([1, 0, 1, 1], [0, 0, 0, 1]))
    a = t[t.planner == "a"].iloc[0]
    assert (a.n, a.successes, a.rate) == (4, 3, 0.75)
    assert a.lo < 0.75 < a.hi


def test_iqm_and_stratified_bootstrap():
    x = np.array([100.0, 1, 2, 3, 4, 5, 6, -100])
    assert stats.iqm(x) == pytest.approx(3.5)
    v = np.arange(40, dtype=float)
    strata = np.repeat([0, 1], 20)
    mid, lo, hi = stats.stratified_iqm(v, strata, seed=1)
    assert lo < mid < hi and mid == pytest.approx(19.5)
    assert stats.stratified_iqm(v, strata, seed=1) == (mid, lo, hi)  # seeded: reproducible
    with_nan = np.r_[v, np.nan]
    assert stats.stratified_iqm(with_nan, np.r_[strata, 1], seed=1)[0] == mid


def test_probability_of_improvement_and_margin_table():
    df = frame([1, 1, 1], [1, 1, 1], margins_a=[0.2, 0.1, 0.0], margins_b=[0.1, 0.1, 0.1])
    p, n = stats.probability_of_improvement(df, "a", "b", "margin_min")
    assert n == 3 and p == pytest.approx((1 + 0.5 + 0) / 3)
    t = stats.margin_table(df, metrics=("margin_min",))
    assert t.set_index("planner").loc["b", "margin_min"] == pytest.approx(0.1)
