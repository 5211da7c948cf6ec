"""Tests of bench.schema: typed rows, deterministic CSV, validation on write and read."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import bench.trial
from bench.schema import (
    DUE_COLUMNS,
    NAMES,
    OUTCOMES,
    TIMING_COLUMNS,
    CsvAppender,
    SchemaError,
    complete_row,
    failure_row,
    format_row,
    nan_violations,
    read_csv,
    read_lines,
    spec_from_row,
    validate_frame,
    validate_row,
    write_csv,
)
from bench.spec import TrialSpec


def make_row(spec: TrialSpec | None = None, outcome: str = "success", **values) -> dict:
    """A complete, valid row with made-up metrics."""
    spec = spec or TrialSpec(terrain="rough", difficulty=0.25, seed=3, duration=5.0)
    row = {"trial_id": spec.trial_id, **spec.to_dict(), "outcome": outcome}
    for name in DUE_COLUMNS:
        row[name] = 0.1
    for name in ("stability_samples", "guard_clamps", "guard_scalings", "mpc_fail", "wbc_fail"):
        row[name] = 1
    row.update(fallback_ticks=0, planner_counters="{}", vel_err_mean=0.05)
    row.update(yaw_rate_err_mean=float("nan"), cross_track_rms=float("nan"))
    for name in TIMING_COLUMNS:
        row[name] = 1.5
    row["duration_s"] = 5.0 if outcome == "success" else 2.5
    row.update(values)
    return complete_row(row)


def test_every_way_an_episode_fails_is_an_outcome():
    from episode.loop import FAILURES

    assert set(FAILURES) <= set(OUTCOMES)
    assert {"success", "no_progress", "planner_error", "crashed", "timeout"} <= set(OUTCOMES)
    assert bench.trial.OUTCOMES is OUTCOMES


def test_complete_row_derives_time_to_failure():
    assert make_row()["time_to_failure_s"] is None
    failed = make_row(outcome="fall")
    assert failed["time_to_failure_s"] == 2.5 and failed["success"] is False


def test_round_trip_is_typed_and_byte_stable(tmp_path):
    rows = [make_row(), make_row(TrialSpec(seed=4, faults=("calf:FL",)), outcome="fall")]
    rows.append(failure_row(TrialSpec(seed=5), "crashed", "worker killed by SIGSEGV\nline 2"))
    path = tmp_path / "t.csv"
    write_csv(path, rows)
    df = read_csv(path)
    assert list(df.columns) == list(NAMES)
    assert df.seed.dtype == "Int64" and df.success.dtype == bool
    assert df.margin_min.dtype == float and math.isnan(df.margin_min[2])
    assert df.error[2] == "worker killed by SIGSEGV | line 2"
    assert df.faults[1] == "calf:FL" and df.path[0] == ""
    text = path.read_text()
    write_csv(tmp_path / "u.csv", rows)
    assert (tmp_path / "u.csv").read_text() == text
    assert format_row({**rows[0], "margin_min": np.float64(0.1)}) == format_row(rows[0])
    for _, r in df.iterrows():
        assert spec_from_row(r.to_dict()).trial_id == r.trial_id
    assert spec_from_row(df.iloc[1].to_dict()).faults == ("calf:FL",)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"outcome": "exploded"}, "outcome"),
        ({"margin_min": "0.1"}, "wants a float"),
        ({"seed": 1.5}, "wants an int"),
        ({"success": 1}, "wants a bool"),
        ({"planner": None}, "required"),
        ({"extra": 1.0}, "extra"),
    ],
)
def test_validate_row_rejects(change, message):
    row = {**make_row(), **change}
    with pytest.raises(SchemaError, match=message):
        validate_row(row)


def test_missing_column_and_inconsistent_success_rejected():
    row = make_row()
    del row["margin_min"]
    with pytest.raises(SchemaError, match="missing"):
        validate_row(row)
    with pytest.raises(SchemaError, match="success"):
        validate_row({**make_row(), "success": False})


def test_read_rejects_a_bad_file(tmp_path):
    path = tmp_path / "t.csv"
    write_csv(path, [make_row()])
    text = path.read_text()
    path.write_text(text.replace(",0.1,", ",abc,", 1))
    with pytest.raises(SchemaError, match="wants a number"):
        read_csv(path)
    path.write_text(text.replace("margin_min", "margin_lowest"))
    with pytest.raises(SchemaError, match="missing columns"):
        read_csv(path)
    path.write_text(text + text.splitlines(keepends=True)[1])
    with pytest.raises(SchemaError, match="duplicate"):
        read_csv(path)


def test_partial_last_line_is_ignored_then_repaired(tmp_path):
    path = tmp_path / "t.csv"
    with CsvAppender(path) as app:
        app.append(make_row())
    good = path.read_text()
    second = format_row(make_row(TrialSpec(seed=9)))
    path.write_text(good + second[:40])  # killed in the middle of a write
    assert len(read_lines(path)) == 1
    with CsvAppender(path) as app:
        app.append(make_row(TrialSpec(seed=9)))
    assert path.read_text() == good + second
    assert len(read_csv(path)) == 2


def test_nan_violations():
    rows = [make_row(), make_row(TrialSpec(seed=1), margin_min=float("nan"))]
    rows.append(failure_row(TrialSpec(seed=2), "timeout", "too slow"))
    df = validate_frame(pd.DataFrame([validate_row(r) for r in rows]))
    bad = nan_violations(df)
    assert len(bad) == 1 and "margin_min" in bad[0] and "s1" in bad[0]
