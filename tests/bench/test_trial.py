"""One trial end to end: a short trot on flat ground, a stand, and bad input."""

import json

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
    assert main(["--duration", "0.5", "--vx", "0.2"]) == 0
    row = json.loads(capsys.readouterr().out)
    for key in (
        "outcome",
        "success",
        "duration_s",
        "distance_m",
        "vel_err_mean",
        "yaw_rate_err_mean",
        "cross_track_rms",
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
        assert key in row
