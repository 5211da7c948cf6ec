"""Tests of bench.replay (deterministic re-simulation, headless video) and bench.smoke."""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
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
    """The video and the PNG strip: height-shaded terrain, foothold markers, text overlay."""
    imageio = pytest.importorskip("imageio.v2")
    from PIL import Image

    from bench.render import LEG_COLOURS

    tid = read_csv(smoke_dir / "trials.csv").trial_id.iloc[0]
    video, strip = tmp_path / "v.mp4", tmp_path / "strip.png"
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(REPO)}
    args = ["--video", str(video), "--frames-png", str(strip), "--frames", "4"]
    args += ["--width", "320", "--height", "240", "--fps", "10"]
    res = subprocess.run(
        [sys.executable, "-m", "bench.replay", str(smoke_dir), tid, *args],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    if res.returncode != 0 and "egl" in res.stderr.lower():
        pytest.skip(f"no EGL here: {res.stderr.strip().splitlines()[-1]}")
    assert res.returncode == 0, res.stderr
    frames = [frame for frame in imageio.get_reader(str(video))]  # noqa: C416 - len() is inf
    assert len(frames) >= 4 + 10 and frames[0].shape == (240, 320, 3)  # + 1.5 s held at 10 fps
    f = frames[2].astype(float)
    ground = f[150:, :]  # the lower part of the frame is terrain
    chroma = ground.max(axis=2) - ground.min(axis=2)
    assert np.median(chroma) > 15  # coloured, not grey
    assert ground.mean(axis=2).std() > 6  # the checker / height shading varies
    box = f[:40, :120].mean(axis=2)  # the text box: dark with white letters
    assert (box < 40).mean() > 0.3 and (box > 200).sum() > 30
    assert strip.stat().st_size < 300_000
    png = np.asarray(Image.open(strip).convert("RGB")).astype(int)
    assert png.shape[1] == 2 * 320 + 2  # four 320 px frames, two per row
    for leg in ("FR", "RR"):  # the right legs face the camera
        near = np.abs(png - 255 * np.asarray(LEG_COLOURS[leg])).max(axis=2) < 40
        assert near.sum() > 5, f"no {leg} foothold pixels in the strip"
    bottom = png[-30:, 322:].astype(float)  # the last frame's outcome banner
    assert (bottom.mean(axis=2) < 40).mean() > 0.5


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
