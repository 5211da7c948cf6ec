"""Footstep planners, by registry name."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from planners.base import FootholdPlan, FootstepPlanner, PlanContext
from planners.quadsdk import QuadSDKPlanner
from planners.raibert import RaibertPlanner
from sim.exceptions import ConfigError


def _residual(**cfg: Any) -> FootstepPlanner:
    """The residual PPO planner; imported lazily (planners do not depend on policies)."""
    from policies.residual import ResidualPlanner

    return ResidualPlanner(**cfg)


PLANNERS: dict[str, Callable[..., FootstepPlanner]] = {
    "raibert": RaibertPlanner,
    "quadsdk": QuadSDKPlanner,
    "residual": _residual,
}
LEARNED_PLANNERS = ("residual",)
"""Planners that take a `checkpoint=` argument."""


def make_planner(name: str, **cfg: Any) -> FootstepPlanner:
    """Planner by registry name; unknown names list the valid ones."""
    try:
        factory = PLANNERS[name]
    except KeyError:
        raise ConfigError(
            f"unknown planner {name!r}; valid planners: {', '.join(PLANNERS)}"
        ) from None
    return factory(**cfg)


__all__ = [
    "LEARNED_PLANNERS",
    "PLANNERS",
    "FootholdPlan",
    "FootstepPlanner",
    "PlanContext",
    "make_planner",
]
