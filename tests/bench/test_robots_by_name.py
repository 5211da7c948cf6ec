"""Robots by name: --robot on bench.trial and bench.compare, go2 ids unchanged, the manifest
and the rows record the robot, old files read as go2."""

import json
from pathlib import Path

import pytest

from bench import compare, trial
from bench.grid import GridConfig
from bench.manifest import read_manifest
from bench.schema import read_csv, spec_from_row
from bench.spec import TrialSpec
from sim.exceptions import ConfigError


def test_go2_trial_ids_do_not_change():
    # ids of the committed results (results/reference), written before TrialSpec.robot
    assert TrialSpec().trial_id == "raibert-flat-d0.00-s0-v+0.50+0.00w+0.00-e7be1624"
    assert TrialSpec(robot="go2").trial_id == TrialSpec().trial_id
    go1 = TrialSpec(robot="go1").trial_id
    assert go1.startswith("raibert-go1-flat-") and go1 != TrialSpec().trial_id
    assert "robot" not in GridConfig().to_dict()  # go2 grids keep their --resume key
    assert GridConfig(robot="a1").to_dict()["robot"] == "a1"


def test_unknown_robot_is_a_config_error():
    with pytest.raises(ConfigError, match="valid robots: go2, go1, a1"):
        TrialSpec(robot="spot").validate()


def test_robot_through_bench_trial(capsys):
    assert trial.main(["--robot", "a1", "--duration", "0.3"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["robot"] == "a1" and row["trial_id"].startswith("raibert-a1-flat-")


def test_robot_through_bench_compare_and_its_manifest(tmp_path):
    out = tmp_path / "go1"
    argv = [
        "--robot", "go1", "--terrain", "flat", "--difficulties", "0", "--seeds", "1",
        "--duration", "0.3", "--planners", "raibert", "--out", str(out), "--workers", "1",
        "--no-progress", "--no-report",
    ]  # fmt: skip
    assert compare.main(argv) == 0
    df = read_csv(out / "trials.csv")
    assert list(df["robot"]) == ["go1"]
    assert spec_from_row(df.iloc[0]).robot == "go1"
    assert read_manifest(out)["robot"] == "go1"


def test_files_written_before_the_robot_column_read_as_go2(tmp_path):
    src = read_csv(Path(__file__).resolve().parents[2] / "results" / "reference" / "trials.csv")
    assert set(src["robot"]) == {"go2"}
    for _, row in src.iterrows():
        assert spec_from_row(row).robot == "go2"


def test_quadsdk_guards_use_the_trial_robot_s_kinematics():
    """No planner carries a robot: the guards follow PlanContext.robot (go1's legs are
    shorter than go2's, so its workspace is smaller)."""
    from planners.quadsdk import QuadSDKPlanner

    spans = {}
    for robot in ("go2", "go1"):
        planner = QuadSDKPlanner()
        trial.run_trial(
            TrialSpec(planner="quadsdk", robot=robot, duration=0.2),
            planner_factory=lambda s, p=planner: p,
        )
        assert planner.guards is not None and planner.guards.robot == robot
        spans[robot] = planner.guards.workspace.r_max
    assert (spans["go1"] < spans["go2"]).all()
