"""Quad-SDK's pull towards the previous foothold, added to a cell actor's deployed choice.

Quad-SDK's search minimises |c - p_nom| + prev_weight |c - p_prev| over the valid cells c,
p_prev being its previous plan's foothold for the same touchdown (planners.quadsdk). On
stairs at 0.75 that pull is what the learned residual lacks (docs/training.md: 59 of 60
validation trials for Quad-SDK's map and search around the Raibert footholds, 46 without the
pull; residual_100hz 50). residual_v6's teacher dropped the term because a label must be a
function of the observation, which holds no previous foothold.

Here the pull is added where the choice is made, at deployment, with no training: the cell
actor (policies.cellnet) scores every candidate cell and its deployed action is each leg's
best cell. ``PulledPolicy`` subtracts ``weight * dist_cost`` per cell of distance between a
cell and the leg's previous foothold for the same touchdown (``dist_cost`` is the actor's own
learned score per cell of distance from the nominal, so ``weight`` is prev_weight's
counterpart: 0.5 is Quad-SDK's). As in Quad-SDK's search, where only valid cells compete,
the pull re-ranks only the cells that the observation's masks mark safe and feasible, and
only for a leg whose own best cell is one (a first version pulled over every cell, so that
the pull outweighed the masks' gains and dragged feet into holes: 48 of 240 validation
trials on the hole families at weight 1 against residual_100hz's 95, in a scratch run of the
command below; docs/training.md). The previous foothold is the one this policy's last call
gave the leg: the nominal for a leg the hazard test left alone, the chosen cell otherwise.
Two calls aim at the same touchdown when their touchdown times differ by less than 0.02 s
(Quad-SDK's tolerance). With ``weight`` 0 the choice is residual_100hz's.

Run with ``bench.compare --planners policies.pull:ResidualPull100Hz`` (and the weight
variants below): the default checkpoint asked at every planner call, as residual_100hz.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from planners.base import PlanContext
from planners.residual import ResidualPlanner
from policies.features import observe
from policies.residual import ResidualPolicy, planner_every_plan
from sim.exceptions import ConfigError

SAME_TOUCHDOWN_TOL = 0.02
"""Two calls aim at the same touchdown when their touchdown times differ less [s]."""


class PulledPolicy:
    """A cell-actor ResidualPolicy whose best cell is pulled towards the previous foothold."""

    def __init__(self, policy: ResidualPolicy, weight: float) -> None:
        if not weight >= 0.0:
            raise ConfigError(f"PulledPolicy: weight must be >= 0, got {weight}")
        extractor = policy.model.policy.mlp_extractor
        if not hasattr(extractor, "cell_act") or policy.cells is None:
            raise ConfigError(f"{policy.directory}: the pull needs a cell actor")
        self.policy = policy
        self.weight = float(weight)
        self.extractor: Any = extractor
        self.res = policy.env_cfg.obs.cell_grid().cfg.res
        ex = extractor
        self._cx = ex.cx.numpy().astype(float) * self.res  # (K,) heading x of each cell [m]
        self._cy = ex.cy.numpy().astype(float) * self.res
        self._cell_act = ex.cell_act.numpy().astype(float)  # (K, 2)
        self._action = policy.env_cfg.action
        self.reset()

    def reset(self) -> None:
        self._unsafe: tuple[PlanContext, np.ndarray] | None = None
        self.prev = np.full((4, 2), np.nan)
        """Each leg's foothold xy of the last call, world [m]."""
        self.prev_td = np.full(4, -np.inf)
        """The touchdown times [s] they were for."""

    def unsafe(self, ctx: PlanContext, nominal: np.ndarray) -> np.ndarray:
        """The policy's hazard test (the planner's), kept for this call's ``ctx``: the
        planner asks it just before the policy, with the same context and footholds."""
        if self._unsafe is None or self._unsafe[0] is not ctx:
            self._unsafe = (ctx, self.policy.unsafe(ctx, nominal))
        return self._unsafe[1]

    def scores(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cell scores (4, K), z actions (4,) and the cells that are safe and feasible in
        the observation's masks, inside the search disk (4, K), of one observation."""
        import torch

        pol, ex = self.policy, self.extractor
        x = pol.vecnorm.normalize_obs(np.asarray(obs, dtype=np.float32)[None, :])
        with torch.inference_mode():
            s, leg = ex.scores(torch.as_tensor(x))
            z = ex.z_head(leg)
        maps = x[0, ex.n_common :].reshape(4, ex.n_channels, -1)
        ok = (maps[:, 1] > 0.5) & (maps[:, 2] > 0.5) & ~ex.outside.numpy()[None, :]
        return s[0].numpy().astype(float), z[0, :, 0].numpy().astype(float), ok

    def __call__(self, ctx: PlanContext, nominal: np.ndarray) -> np.ndarray:
        pol = self.policy
        nominal = np.asarray(nominal, dtype=float)
        s, z, ok = self.scores(observe(ctx, nominal, pol.env_cfg.obs, pol.cells))
        t = float(ctx.state.t)
        td = t + np.asarray(ctx.time_to_touchdown, dtype=float)
        same = (np.abs(td - self.prev_td) < SAME_TOUCHDOWN_TOL) & np.isfinite(self.prev[:, 0])
        yaw = float(ctx.state.rpy[2])
        c, si = math.cos(yaw), math.sin(yaw)
        k = np.argmax(s, axis=1)
        # as Quad-SDK's search, the pull ranks the valid cells only: a leg whose best cell is
        # safe and feasible takes the best such cell with the pull; another keeps its choice
        legs = same & ok[np.arange(4), k]
        if self.weight > 0.0 and legs.any():
            d = self.prev - nominal[:, 0:2]  # world
            hx = c * d[:, 0] + si * d[:, 1]
            hy = -si * d[:, 0] + c * d[:, 1]
            cells = np.hypot(self._cx[None, :] - hx[:, None], self._cy[None, :] - hy[:, None])
            cost = float(self.extractor.dist_cost.detach()) * cells / self.res
            pulled = np.where(ok, s - self.weight * cost, -np.inf)
            k = np.where(legs, np.argmax(pulled, axis=1), k)
        a = np.column_stack([self._cell_act[k], z]).reshape(12)
        action = np.clip(a, -1.0, 1.0)
        unsafe = self.unsafe(ctx, nominal)  # the planner's hazard test: who takes the action
        moved = self._action.residual(action, yaw)[:, 0:2]
        self.prev = nominal[:, 0:2] + np.where(unsafe[:, None], moved, 0.0)
        self.prev_td = td
        return action


class ResidualPull100Hz(ResidualPlanner):
    """residual_100hz (the default checkpoint asked at every planner call) with Quad-SDK's
    pull (``weight`` 0.5, its prev_weight) on the deployed cell choice."""

    name = "residual_pull_100hz"
    weight = 0.5

    def __init__(self) -> None:
        base = planner_every_plan()
        if not isinstance(base.policy, ResidualPolicy):
            raise ConfigError("residual_100hz's policy is not a ResidualPolicy")
        self.pulled = PulledPolicy(base.policy, self.weight)
        hazard = self.pulled.unsafe if base.hazard is not None else None
        super().__init__(base.prior, self.pulled, base.cfg, hazard)

    def reset(self, seed: int = 0) -> None:
        super().reset(seed)
        self.pulled.reset()


class ResidualPull0100Hz(ResidualPull100Hz):
    """Weight 0: the choice of residual_100hz, by this module's path (a check)."""

    name = "residual_pull0_100hz"
    weight = 0.0


class ResidualPull025100Hz(ResidualPull100Hz):
    """Half Quad-SDK's weight."""

    name = "residual_pull025_100hz"
    weight = 0.25


class ResidualPull1100Hz(ResidualPull100Hz):
    """Twice Quad-SDK's weight."""

    name = "residual_pull1_100hz"
    weight = 1.0


__all__ = [
    "SAME_TOUCHDOWN_TOL",
    "PulledPolicy",
    "ResidualPull0100Hz",
    "ResidualPull025100Hz",
    "ResidualPull1100Hz",
    "ResidualPull100Hz",
]
