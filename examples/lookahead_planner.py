"""A complete footstep planner from outside the package: Raibert footholds, moved to the
flattest nearby spot of the terrain ahead.

Run it on the benchmark without touching the registry::

    python -m bench.trial --planner examples/lookahead_planner.py:LookaheadPlanner \
        --terrain stones --difficulty 0.4
    python -m bench.compare --planners raibert,examples/lookahead_planner.py:LookaheadPlanner \
        --terrain stones --difficulties 0.4 --seeds 3 --duration 8 --out results/lookahead

docs/add_a_planner.md walks through it. Everything a planner may use arrives in the
PlanContext (robot state, terrain height queries, gait timing, command, nominal hip points,
foot radius); it returns a FootholdPlan with one (x, y, z) touchdown point per leg (FL, FR,
RL, RR), world frame [m].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.base import FootholdPlan, FootstepPlanner, PlanContext, predicted_hips


@dataclass(frozen=True)
class LookaheadConfig:
    """Gains and search pattern of the lookahead planner."""

    k_feedback: float = 0.1
    """Raibert velocity-error gain [s]."""
    max_offset: float = 0.18
    """Largest Raibert offset from the hip point per axis [m]."""
    radius: float = 0.08
    """Search radius around the Raibert foothold [m]."""
    rings: int = 2
    """Candidate rings inside the radius (8 candidates per ring, plus the centre)."""
    probe: float = 0.03
    """Half-size of the square whose corner heights measure a candidate's roughness [m]."""
    w_rough: float = 1.0
    """Cost per metre of height spread under a candidate."""
    w_move: float = 0.05
    """Cost per metre of distance from the Raibert foothold (prefer not to move)."""


class LookaheadPlanner(FootstepPlanner):
    """Raibert's foothold per leg, then the candidate within ``radius`` whose ground is the
    flattest (smallest spread of five height samples), ties broken by distance."""

    name = "lookahead"

    def __init__(self, cfg: LookaheadConfig = LookaheadConfig()) -> None:
        self.cfg = cfg
        # candidate offsets (n, 2): the centre and `rings` rings of 8 points
        offsets = [np.zeros(2)]
        for k in range(1, cfg.rings + 1):
            r = cfg.radius * k / cfg.rings
            for a in np.linspace(0.0, 2 * np.pi, 8, endpoint=False):
                offsets.append(r * np.array([np.cos(a), np.sin(a)]))
        self._offsets = np.array(offsets)
        p = cfg.probe
        self._probe = np.array([[0.0, 0.0], [p, p], [p, -p], [-p, p], [-p, -p]])

    def reset(self, seed: int = 0) -> None:
        """No per-trial state."""

    def raibert(self, ctx: PlanContext) -> np.ndarray:
        """Raibert footholds xy (4, 2): hip at touchdown + T_stance/2 v + k (v - v_d)."""
        st = ctx.state
        v = st.vel[0:2]
        v_d = ctx.command.world_velocity(st.rpy[2])[0:2]
        offset = 0.5 * ctx.stance_time * v + self.cfg.k_feedback * (v - v_d)
        offset = np.clip(offset, -self.cfg.max_offset, self.cfg.max_offset)
        return predicted_hips(ctx) + offset[None, :]

    def plan(self, ctx: PlanContext) -> FootholdPlan:
        nominal = self.raibert(ctx)  # (4, 2)
        cand = nominal[:, None, :] + self._offsets[None, :, :]  # (4, n, 2)
        probes = cand[:, :, None, :] + self._probe[None, None, :, :]  # (4, n, 5, 2)
        h = np.asarray(ctx.terrain.height(probes[..., 0].ravel(), probes[..., 1].ravel()))
        h = h.reshape(probes.shape[:3])
        rough = h.max(axis=2) - h.min(axis=2)  # (4, n) [m]
        move = np.linalg.norm(self._offsets, axis=1)[None, :]  # (1, n) [m]
        best = np.argmin(self.cfg.w_rough * rough + self.cfg.w_move * move, axis=1)
        xy = cand[np.arange(4), best]
        z = np.asarray(ctx.terrain.height(xy[:, 0], xy[:, 1])) + ctx.foot_radius
        moved = int(np.count_nonzero(best))
        return FootholdPlan(footholds=np.column_stack([xy, z]), counters={"moved": moved})
