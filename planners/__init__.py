"""Footstep planners, by registry name (planners.registry).

This package imports sim and controllers' types only; the residual planner's checkpoint
loader lives in policies and is resolved by name on first use (planners.registry.PLANNERS).
"""

from __future__ import annotations

import sim  # noqa: F401  (first: it pins numpy's BLAS kernel, sim.blas)
from planners.base import FootholdPlan, FootstepPlanner, PlanContext
from planners.registry import (
    ENTRY_POINT_GROUP,
    LEARNED_PLANNERS,
    PLANNERS,
    make_planner,
    planner_factory,
    planner_names,
)

__all__ = [
    "ENTRY_POINT_GROUP",
    "LEARNED_PLANNERS",
    "PLANNERS",
    "FootholdPlan",
    "FootstepPlanner",
    "PlanContext",
    "make_planner",
    "planner_factory",
    "planner_names",
]
