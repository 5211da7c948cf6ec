"""One episode of the data path, written once: sim -> state -> plan context -> planner ->
stack -> faults -> sim, with the plan rate and the termination checks.

``bench.trial`` (a benchmark trial) and ``policies.env`` (a training episode) both drive
:class:`episode.loop.Episode`; this package sits below both and imports only sim,
controllers and planners.
"""

import sim  # noqa: F401  (first: it pins numpy's BLAS kernel, sim.blas)
from episode.course import CommandCourse, CourseConfig, wrap_angle
from episode.loop import (
    COURSE_EDGE,
    COURSE_EVERY,
    ENDINGS,
    FAILURES,
    MAX_CROSS_TRACK,
    PLAN_EVERY,
    SOLVER_FAILURE_TICKS,
    Episode,
    Limits,
    episode_start,
)

__all__ = [
    "COURSE_EDGE",
    "COURSE_EVERY",
    "ENDINGS",
    "FAILURES",
    "MAX_CROSS_TRACK",
    "PLAN_EVERY",
    "SOLVER_FAILURE_TICKS",
    "CommandCourse",
    "CourseConfig",
    "Episode",
    "Limits",
    "episode_start",
    "wrap_angle",
]
