"""Raibert footstep heuristic (seed 000, eq. 2).

x_nom = x_hip + (T_stance / 2) v_com + k (v_com − v_d), the hip point predicted at touchdown
with the commanded motion; z from the terrain query (foot sphere centre on the surface).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planners.base import FootholdPlan, FootstepPlanner, PlanContext, predicted_hips
from sim import native as sim_native
from sim.terrain import Heightfield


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

    def __init__(self, cfg: RaibertConfig = RaibertConfig(), native: bool = True) -> None:
        self.cfg = cfg
        self.native = native
        """Compute the footholds in one compiled call where the module is built (bit for bit
        the Python path)."""
        self._native: tuple[object, Any] | None = None
        """(terrain, sim.native's `Raibert` on it)."""

    def _native_for(self, terrain: object) -> Any | None:
        """sim.native's `Raibert` on `terrain` (None where it does not apply: the module not
        built, not a heightfield, numpy's cos / sin not libm's on this CPU)."""

        def make(module: Any) -> Any:
            if not isinstance(terrain, Heightfield):
                return None
            heights = np.ascontiguousarray(terrain.heights, dtype=float)
            ox, oy = terrain.origin
            return module.Raibert(heights, float(ox), float(oy), float(terrain.resolution))

        self._native = sim_native.bound(self._native, terrain, make)
        return self._native[1]

    def nominal(self, ctx: PlanContext) -> np.ndarray:
        """Raibert footholds (4, 3), world [m] (one compiled call where it applies: sim.native's
        `Raibert.nominal`, bit for bit the numpy below)."""
        st = ctx.state
        nat = self._native_for(ctx.terrain) if self.native else None
        if nat is not None:
            cmd = ctx.command
            out = nat.nominal(
                st.pos, st.vel, float(st.rpy[2]), float(cmd.vx), float(cmd.vy),
                float(cmd.yaw_rate), np.asarray(ctx.time_to_touchdown, dtype=float),
                ctx.hips_body, float(ctx.stance_time), self.cfg.k_feedback, self.cfg.max_offset,
                float(ctx.foot_radius),
            )  # fmt: skip
            if out is not None:
                return out
        v = st.vel[0:2]
        v_d = ctx.command.world_velocity(st.rpy[2])[0:2]
        offset = 0.5 * ctx.stance_time * v + self.cfg.k_feedback * (v - v_d)
        offset = np.clip(offset, -self.cfg.max_offset, self.cfg.max_offset)
        xy = predicted_hips(ctx) + offset[None, :]
        z = np.asarray(ctx.terrain.height(xy[:, 0], xy[:, 1])) + ctx.foot_radius
        return np.column_stack([xy, z])

    def plan(self, ctx: PlanContext) -> FootholdPlan:
        return FootholdPlan(footholds=self.nominal(ctx))
