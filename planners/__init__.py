"""Footstep planners, by registry name."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from planners.base import FootholdPlan, FootstepPlanner, PlanContext
from planners.quadsdk import QuadSDKPlanner
from planners.raibert import RaibertPlanner
from sim.exceptions import ConfigError

PLANNERS: dict[str, Callable[..., FootstepPlanner]] = {
    "raibert": RaibertPlanner,
    "quadsdk": QuadSDKPlanner,
    "residual": lambda **cfg: __import__("policies.residual").residual.ResidualPlanner(**cfg),
}


def make_planner(name: str, **cfg: Any) -> FootstepPlanner:
    """Planner by registry name; unknown names list the valid ones."""
    try:
        factory = PLANNERS[name]
    except KeyError:
        raise ConfigError(
            f"unknown planner {name!r}; valid planners: {', '.join(PLANNERS)}"
        ) from None
    return factory(**cfg)


__all__ = ["PLANNERS", "FootholdPlan", "FootstepPlanner", "PlanContext", "make_planner"]
