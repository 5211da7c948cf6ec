"""The commanded course of a velocity-mode trial: re-exported from :mod:`episode.course`."""

from __future__ import annotations

from episode.course import CommandCourse, CourseConfig, wrap_angle

__all__ = ["CommandCourse", "CourseConfig", "wrap_angle"]
