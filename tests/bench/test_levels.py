"""bench.levels on hand-made grids whose terrain levels, profiles and P(A > B) are known."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from bench import levels
from bench.report import md_table
from bench.schema import PAIR_COLUMNS


def grid(passed: dict[tuple[str, str], list[set[float]]]) -> pd.DataFrame:
    """Trials at difficulties 0.2 / 0.4 / 0.6: passed[(planner, terrain)][seed] = the
    difficulties that succeeded on that seed."""
    rows = []
    for (planner, terrain), seeds in passed.items():
        for seed, ok in enumerate(seeds):
            for d in (0.2, 0.4, 0.6):
                row = dict.fromkeys(PAIR_COLUMNS, "")
                row.update(terrain=terrain, difficulty=d, seed=seed, vx=0.5, vy=0.0)
                row.update(terrain_resolution=np.nan, yaw_rate=0.0, duration=15.0)
                row.update(planner=planner, outcome="success" if d in ok else "fall")
                rows.append(row)
    return pd.DataFrame(rows)


UP_TO_04 = {0.2, 0.4}
ROUGH = {
    ("a", "rough"): [UP_TO_04] * 4,
    ("b", "rough"): [{0.2}, {0.2}, set(), set()],
}


def test_terrain_level_is_the_highest_difficulty_passed_even_out_of_order():
    df = grid({("a", "rough"): [UP_TO_04, {0.4}, {0.2, 0.6}, set()]})
    lv = levels.terrain_levels(df).sort_values("seed")
    assert lv.level.tolist() == [0.4, 0.4, 0.6, 0.0]


def test_level_table_medians_and_interval():
    t = levels.level_table(grid(ROUGH)).set_index("planner")
    assert t.loc["a", "median"] == pytest.approx(0.4) and t.loc["a", "runs"] == 4
    assert t.loc["a", "lo"] == pytest.approx(0.4) and t.loc["a", "hi"] == pytest.approx(0.4)
    assert t.loc["b", "median"] == pytest.approx(0.1)
    assert 0.0 <= t.loc["b", "lo"] <= 0.1 <= t.loc["b", "hi"] <= 0.2


def test_probability_of_improvement_per_family_then_averaged():
    df = grid(ROUGH)
    v, lo, hi = levels.probability_of_improvement(df, "a", "b")
    assert v == 1.0 and lo == 1.0 and hi == 1.0  # every a run beats every b run
    assert levels.probability_of_improvement(df, "b", "a")[0] == 0.0
    # a second family where b beats a on every run: the average over families is 1/2
    both = grid({**ROUGH, ("a", "stairs"): [set()] * 4, ("b", "stairs"): [{0.2, 0.4, 0.6}] * 4})
    assert levels.probability_of_improvement(both, "a", "b")[0] == pytest.approx(0.5)
    # ties count a half: identical planners give exactly 1/2
    same = grid({("a", "rough"): ROUGH[("b", "rough")], ("b", "rough"): ROUGH[("b", "rough")]})
    assert levels.probability_of_improvement(same, "a", "b")[0] == pytest.approx(0.5)


def test_performance_profile_fractions():
    prof = levels.performance_profile(grid(ROUGH))
    taus = levels.TAUS
    at = {t: int(np.argmin(np.abs(taus - t))) for t in (0.1, 0.3, 0.5)}
    frac_a, lo_a, hi_a = prof["a"]
    frac_b = prof["b"][0]
    assert frac_a[at[0.3]] == 1.0 and frac_a[at[0.5]] == 0.0
    assert frac_b[at[0.1]] == 0.5 and frac_b[at[0.3]] == 0.0
    assert np.all(lo_a <= frac_a) and np.all(frac_a <= hi_a)
    assert np.all(np.diff(frac_a) <= 0)  # non-increasing in τ


def test_report_section_lists_every_planner_pair_once():
    text = levels.section(grid(ROUGH), md_table)
    assert "| rough | 0.40 [0.40, 0.40] | 0.10 [" in text
    assert "| a | b | 1.00 [1.00, 1.00] |" in text and "| b | a |" not in text
    one = grid(ROUGH)
    assert "Needs two or more difficulties" in levels.section(one[one.difficulty == 0.2], md_table)
