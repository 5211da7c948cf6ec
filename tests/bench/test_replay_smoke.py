"""Tests of bench.replay (deterministic re-simulation, headless video) and bench.smoke."""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from bench import replay, smoke
from bench.schema import read_csv

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def smoke_dir(tmp_path_factory) -> Path:
    """The smoke grid at 0.5 s per trial (8 trials, report and plots)."""
    out = tmp_path_factory.mktemp("smoke") / "smoke"
    assert smoke.main(["--out", str(out), "--duration", "0.5", "--no-progress"]) == 0
    return out


def test_smoke_invariants_hold_and_violations_are_caught(smoke_dir, tmp_path):
    specs = smoke.build_grid(smoke.smoke_grid(0.5))
    assert smoke.check_invariants(smoke_dir, specs) == []
    bad = tmp_path / "bad"
    shutil.copytree(smoke_dir, bad)
    lines = (bad / "trials.csv").read_text().splitlines(keepends=True)
    cols = lines[0].rstrip("\n").split(",")
    row = lines[1].rstrip("\n").split(",")
    row[cols.index("margin_min")] = ""
    (bad / "trials.csv").write_text(lines[0] + ",".join(row) + "\n" + "".join(lines[3:]))
    (bad / "plots" / "margins.png").unlink()
    found = "\n".join(smoke.check_invariants(bad, specs))
    assert "rows: 7 rows for 8 trials" in found
    assert "margin_min is not a finite number" in found
    assert "plots/margins.png missing" in found


def test_replay_reproduces_the_recorded_row(smoke_dir, capsys):
    df = read_csv(smoke_dir / "trials.csv")
    tid = df.trial_id.iloc[-1]
    assert replay.main([str(smoke_dir), tid]) == 0
    out = capsys.readouterr().out
    assert f"recorded outcome: {df.outcome.iloc[-1]}" in out
    assert f"replayed outcome: {df.outcome.iloc[-1]}" in out
    assert "differs" not in out


def test_replay_exit_1_when_the_outcome_differs(smoke_dir, tmp_path, capsys):
    d = tmp_path / "edited"
    shutil.copytree(smoke_dir, d)
    with open(d / "trials.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    row = rows[0]
    wrong = "fall" if row["outcome"] != "fall" else "no_progress"
    row.update(outcome=wrong, success="false", time_to_failure_s=row["duration_s"])
    with open(d / "trials.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(row), lineterminator="\n")
        w.writeheader()
        w.writerow(row)
    assert replay.main([str(d), row["trial_id"]]) == 1
    assert f"recorded outcome: {wrong}" in capsys.readouterr().out


def test_replay_unknown_trial_is_exit_2(smoke_dir, capsys):
    assert replay.main([str(smoke_dir), "nope"]) == 2
    assert "no trial 'nope'" in capsys.readouterr().err


def test_replay_video_headless(smoke_dir, tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    tid = read_csv(smoke_dir / "trials.csv").trial_id.iloc[0]
    video = tmp_path / "v.mp4"
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(REPO)}
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "bench.replay",
            str(smoke_dir),
            tid,
            "--video",
            str(video),
            "--width",
            "160",
            "--height",
            "120",
            "--fps",
            "10",
        ],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    if res.returncode != 0 and "egl" in res.stderr.lower():
        pytest.skip(f"no EGL here: {res.stderr.strip().splitlines()[-1]}")
    assert res.returncode == 0, res.stderr
    shapes = [frame.shape for frame in imageio.get_reader(str(video))]  # len() is inf
    assert len(shapes) >= 4 and shapes[0] == (120, 160, 3)


@pytest.mark.slow
def test_full_smoke_benchmark(tmp_path):
    """`python -m bench.compare --smoke` as make bench-smoke runs it (5 s trials)."""
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "bench.compare",
            "--smoke",
            "--out",
            str(tmp_path / "s"),
            "--no-progress",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert "smoke: OK" in res.stdout
