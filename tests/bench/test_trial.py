"""One trial end to end: a short trot on flat ground, a stand, and bad input."""

import json
import math

import pytest

from bench.spec import TrialSpec
from bench.trial import main, run_trial


def test_short_trot_on_flat_walks_without_falling():
    row = run_trial(TrialSpec(terrain="flat", duration=3.0, vx=0.4))
    assert row["outcome"] == "success", row
    assert row["duration_s"] == pytest.approx(3.0, abs=0.01)
    # 0.3 s stand + ramp at 1 m/s^2, then 0.4 m/s: about 0.9 m in 3 s.
    assert 0.7 < row["distance_m"] < 1.1
    assert row["vel_err_mean"] < 0.05
    assert row["mpc_fail"] == 0 and row["wbc_fail"] == 0 and row["fallback_ticks"] == 0


def test_stand_in_place_keeps_position():
    row = run_trial(TrialSpec(terrain="flat", duration=1.5, vx=0.0, gait="stand"))
    assert row["outcome"] == "success" and row["distance_m"] < 0.01


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--terrain", "lava"], "valid terrains: flat"),
        (["--planner", "magic"], "valid planners: raibert"),
        (["--difficulty", "1.5"], "difficulty"),
        (["--seed", "-1"], "seed"),
        (["--duration", "0"], "duration"),
        (["--path", "spiral"], "valid paths: square"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


def test_cli_prints_one_json_object(capsys):
    # a short flat trot that succeeds (as test_short_trot_on_flat_walks_without_falling)
    assert main(["--duration", "3", "--vx", "0.4"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1  # one JSON object on one line
    row = json.loads(out)
    assert row["planner"] == "raibert" and row["terrain"] == "flat" and row["vx"] == 0.4
    assert row["outcome"] == "success", row
    assert row["success"] is (row["outcome"] == "success")
    assert row["duration_s"] == pytest.approx(3.0, abs=1e-6)  # ran the whole duration
    for key in (
        "duration_s",
        "distance_m",
        "vel_err_mean",
        "yaw_rate_err_mean",
        "mpc_ms_p50",
        "mpc_ms_p99",
        "wbc_us_p50",
        "wbc_us_p99",
        "mpc_fail",
        "wbc_fail",
        "fallback_ticks",
        "rtf",
        "wall_s",
    ):
        v = row[key]
        assert isinstance(v, int | float) and not isinstance(v, bool), (key, v)
        assert math.isfinite(v) and v >= 0, (key, v)
    # velocity mode: the path cross-track column may be empty (null), never NaN
    assert row["cross_track_rms"] is None or math.isfinite(row["cross_track_rms"])
    assert 0.7 < row["distance_m"] < 1.1
    assert row["mpc_fail"] == row["wbc_fail"] == row["fallback_ticks"] == 0
    assert 0 < row["mpc_ms_p50"] <= row["mpc_ms_p99"]
    assert 0 < row["wbc_us_p50"] <= row["wbc_us_p99"]
    assert row["rtf"] == pytest.approx(row["duration_s"] / row["wall_s"])
