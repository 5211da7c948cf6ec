"""Success means what a reader assumes: the real stack driven forward, sideways, backwards and
slowly under the same forward command, each scored by bench.trial's rules."""

from __future__ import annotations

import numpy as np
import pytest

from bench.grid import GridConfig, build_grid
from bench.spec import TrialSpec
from bench.trial import MAX_CROSS_TRACK, SUCCESS_PROGRESS, run_trial
from episode.course import CommandCourse
from episode.loop import episode_start
from sim.state import Command

FORWARD = TrialSpec(terrain="flat", duration=4.0, vx=0.5)


@pytest.mark.parametrize(
    ("drive", "outcome"),
    [
        (None, "success"),
        (Command(0.0, 0.5, 0.0), "off_course"),  # sideways at the commanded speed
        (Command(-0.5, 0.0, 0.0), "off_course"),  # backwards past the start
        (Command(0.14, 0.0, 0.0), "no_progress"),  # creeping forward
    ],
)
def test_outcome_of_what_the_robot_does_under_a_forward_command(drive, outcome):
    row = run_trial(FORWARD, drive=None if drive is None else (lambda c, d=drive: d))
    assert row["outcome"] == outcome
    assert row["success"] == (outcome == "success")
    if outcome == "success":
        assert row["duration_s"] == pytest.approx(4.0)
        assert SUCCESS_PROGRESS < row["progress"] <= 1.0
        assert row["cross_track_max"] < 0.05 and abs(row["heading_drift_rad"]) < 0.05
        assert 0.0 < row["vel_err_mean"] < row["vel_err_rms"] < 0.1
    elif drive.vy:
        # ended as soon as it was MAX_CROSS_TRACK to the side: ~0.5 m at 0.5 m/s + stand
        assert row["duration_s"] < 2.5 and abs(row["progress"]) < 0.1
        assert row["cross_track_max"] > MAX_CROSS_TRACK
    elif drive.vx < 0:
        assert row["duration_s"] < 2.5 and row["progress"] < -0.5
        assert row["distance_m"] == pytest.approx(-MAX_CROSS_TRACK, abs=0.02)
    else:
        assert row["duration_s"] == pytest.approx(4.0)
        assert 0.15 < row["progress"] < 0.4  # 0.14 of the commanded 0.5 m/s, after the start


def test_course_projects_on_the_commanded_line_and_arc():
    c = CommandCourse(np.zeros(2), np.pi / 2, 0.5, 0.0, 0.0, start_time=0.0)
    for _ in range(1000):  # 2 s at 0.5 m/s along +y (heading pi/2)
        c.advance(1.0, 0.002)
    assert c.expected_m == pytest.approx(1.0)
    along, cross = c.measure(0.2, 0.8)  # 0.2 m to the right of the line
    assert along == pytest.approx(0.8) and cross == pytest.approx(-0.2)
    assert c.measure(0.0, -0.3) == pytest.approx((-0.3, 0.0))  # behind the start
    # a turning command: the course is an arc of radius v / w
    arc = CommandCourse(np.zeros(2), 0.0, 0.5, 0.0, 0.5, start_time=0.0)
    for _ in range(1000):
        arc.advance(1.0, 0.002)
    angle = 1.0  # rad turned in 2 s
    x, y = np.sin(angle), 1.0 - np.cos(angle)  # on the circle of radius 1 about (0, 1)
    along, cross = arc.measure(x, y)
    assert along == pytest.approx(1.0, abs=0.01) and abs(cross) < 0.01
    along, cross = arc.measure(1.1 * x, 1.0 - 1.1 * np.cos(angle))  # 0.1 m outside the arc
    assert cross == pytest.approx(-0.1, abs=0.01)
    assert arc.heading_error(1.2) == pytest.approx(0.2)


def test_every_seed_of_a_family_is_a_different_trial():
    poses = {episode_start(s) for s in range(10)}
    assert len(poses) == 10
    (x, y), yaw = episode_start(3)
    assert x == 0.0 and 0 < abs(y) <= 0.1 and 0 < abs(yaw) <= 0.1
    # the same pose for every planner of a seed
    assert episode_start(3, "square") == ((0.0, 0.0), 0.0)  # path trials start on the path
    rows = [run_trial(TrialSpec(terrain="flat", duration=1.0, seed=s)) for s in (0, 1)]
    assert rows[0]["distance_m"] != rows[1]["distance_m"]


def test_a_terrain_file_has_no_difficulty_axis(tmp_path):
    path = tmp_path / "h.npy"
    np.save(path, np.zeros((50, 300)))
    cfg = GridConfig(
        planners=("raibert",),
        terrain_file=str(path),
        terrain_resolution=0.04,
        difficulties=(0.2, 0.4, 0.6),
        seeds=3,
    )
    specs = build_grid(cfg)
    assert [(s.difficulty, s.seed) for s in specs] == [(0.0, 0), (0.0, 1), (0.0, 2)]
