"""bench.calibrate on hand-made grids whose calibration verdicts are known."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from bench import calibrate
from bench.axes import axes
from bench.schema import complete_row, write_csv
from bench.spec import TrialSpec


def grid(rates: dict[tuple[str, str], list[float]], seeds: int = 10, first: int = 500):
    """Trials at difficulties 0, 0.5, 1: rates[(planner, terrain)] = success rate per
    difficulty (the first round(rate * seeds) seeds succeed)."""
    rows = []
    for (planner, terrain), rs in rates.items():
        for d, r in zip((0.0, 0.5, 1.0), rs, strict=True):
            for s in range(seeds):
                ok = s < round(r * seeds)
                rows.append(
                    dict(planner=planner, terrain=terrain, difficulty=d, seed=first + s,
                         outcome="success" if ok else "fall")
                )  # fmt: skip
    return pd.DataFrame(rows)


def test_half_point_interpolates_the_first_crossing():
    assert calibrate.half_point([0.0, 0.5, 1.0], [1.0, 0.6, 0.2]) == pytest.approx(0.625)
    assert calibrate.half_point([0.0, 0.5, 1.0], [0.4, 0.2, 0.0]) == 0.0
    assert math.isnan(calibrate.half_point([0.0, 0.5, 1.0], [1.0, 0.9, 0.7]))
    # non-monotone: the first fall to 0.5 counts
    assert calibrate.half_point([0.0, 0.5, 1.0], [1.0, 0.5, 0.8]) == pytest.approx(0.5)


def test_a_calibrated_family_and_the_three_ways_to_fail():
    df = grid(
        {
            ("a", "good"): [1.0, 0.6, 0.1],  # best; 50 % at 0.583
            ("b", "good"): [0.9, 0.2, 0.0],
            ("a", "too_easy"): [1.0, 1.0, 0.9],
            ("b", "too_easy"): [1.0, 0.8, 0.5],
            ("a", "hard_start"): [0.7, 0.3, 0.0],
            ("b", "hard_start"): [1.0, 0.4, 0.1],
        }
    )
    t = calibrate.calibration_table(df).set_index("terrain")
    assert t.loc["good", "calibrated"] and t.loc["good", "best"] == "a"
    assert t.loc["good", "half_point"] == pytest.approx(0.5 + 0.1 / 0.5 * 0.5)
    assert not t.loc["too_easy", "hard_ok"] and not t.loc["too_easy", "mid_ok"]
    assert t.loc["too_easy", "easy_ok"]
    assert not t.loc["hard_start", "easy_ok"] and t.loc["hard_start", "easy_worst"] == "a"
    assert t.loc["hard_start", "best"] == "b" and not t.loc["hard_start", "calibrated"]
    text = calibrate.render(df)
    assert "| good |  | b 90% ok | a 10% ok | 0.60 ok | yes |" in text  # no axis: unknown family


def _write(path, df: pd.DataFrame) -> None:
    """df's trials as a full-schema trials.csv."""
    rows = []
    for r in df.itertuples():
        spec = TrialSpec(planner=r.planner, terrain="rough", difficulty=r.difficulty, seed=r.seed)
        row = {"trial_id": spec.trial_id, **spec.to_dict(), "outcome": r.outcome}
        row.update(mpc_fail=0, wbc_fail=0, fallback_ticks=0, planner_counters="{}")
        rows.append(complete_row(row))
    write_csv(path, rows)


def test_cli_refuses_reference_seeds_and_writes_nothing(tmp_path, capsys):
    _write(tmp_path / "trials.csv", grid({("raibert", "rough"): [1.0, 0.5, 0.0]}, first=0))
    assert calibrate.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "validation seeds only (500-599)" in err
    assert not (tmp_path / calibrate.REPORT).exists()
    assert calibrate.main([str(tmp_path / "missing")]) == 2


def test_cli_writes_the_report_for_validation_seeds(tmp_path, capsys):
    _write(tmp_path / "trials.csv", grid({("raibert", "rough"): [1.0, 0.5, 0.0]}))
    assert calibrate.main([str(tmp_path)]) == 0
    text = (tmp_path / calibrate.REPORT).read_text()
    axis = axes()["rough"]
    assert f"| rough | {axis} | raibert 100% ok | raibert 0% ok | 0.50 ok | yes |" in text
    assert text in capsys.readouterr().out
