"""Exceptions of the ``planners`` package."""

from __future__ import annotations

from sim.exceptions import ConfigError, StepbenchError


class PlannerError(StepbenchError):
    """A planner raised, or returned something that is not a FootholdPlan with finite (4, 3)
    footholds. A benchmark trial ends there with outcome ``planner_error`` and this message in
    its ``error`` column."""


__all__ = ["ConfigError", "PlannerError", "StepbenchError"]
