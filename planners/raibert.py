"""Raibert footstep heuristic (seed 000, eq. 2).

x_nom = x_hip + (T_stance / 2) v_com + k (v_com − v_d), the hip point predicted at touchdown
with the commanded motion; z from the terrain query (foot sphere centre on the surface).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.base import FootholdPlan, FootstepPlanner, PlanContext, predicted_hips


@dataclass(frozen=True)
class RaibertConfig:
    """Raibert planner gains."""

    k_feedback: float = 0.1
    """Velocity-error gain k [s] (about sqrt(h/g) / 1.6 for h = 0.28 m)."""
    max_offset: float = 0.18
    """Largest |x_nom − x_hip| per axis [m], keeps footholds reachable."""


class RaibertPlanner(FootstepPlanner):
    """Blind to terrain except for the foothold height."""

    name = "raibert"

    def __init__(self, cfg: RaibertConfig = RaibertConfig()) -> None:
        self.cfg = cfg

    def nominal(self, ctx: PlanContext) -> np.ndarray:
        """Raibert footholds (4, 3), world [m]."""
        st = ctx.state
        v = st.vel[0:2]
        v_d = ctx.command.world_velocity(st.rpy[2])[0:2]
        offset = 0.5 * ctx.stance_time * v + self.cfg.k_feedback * (v - v_d)
        offset = np.clip(offset, -self.cfg.max_offset, self.cfg.max_offset)
        xy = predicted_hips(ctx) + offset[None, :]
        z = np.asarray(ctx.terrain.height(xy[:, 0], xy[:, 1])) + ctx.foot_radius
        return np.column_stack([xy, z])

    def plan(self, ctx: PlanContext) -> FootholdPlan:
        return FootholdPlan(footholds=self.nominal(ctx))
