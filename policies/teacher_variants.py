"""Candidate teachers for the residual policy: the teacher's and Quad-SDK's parts recombined.

The residual policy learns its teacher's rule (policies.decisions: residual_v6 differs from
it on 0.23 % of its leg decisions), so the student can only beat Quad-SDK with a teacher that
does. The teacher (policies.teacher) and Quad-SDK's planner (planners.quadsdk) differ in three
parts; each variant here swaps one, so that a grid of them (README, "Teacher variants")
measures which part, if any, makes a teacher better where Quad-SDK fails:

=============================  ============  ===========================  =====================
variant                        nominal       valid cells                  search
=============================  ============  ===========================  =====================
quadsdk (planners.quadsdk)     Quad-SDK's    Quad-SDK's map (threshold)   spiral, hysteresis
teacher (policies.teacher)     Raibert       holes + rim, step edges      heading cells
``QuadSDKAroundRaibert``       Raibert       Quad-SDK's map               spiral, hysteresis
``…NoHysteresis``              Raibert       Quad-SDK's map               spiral
``QuadSDKNoHysteresis``        Quad-SDK's    Quad-SDK's map (threshold)   spiral
``…GuardAll``                  Raibert       Quad-SDK's map               spiral, every leg's
                                                                          cells guard-checked
``TeacherQuadSDKNominal``      Quad-SDK's    holes + rim, step edges      heading cells
``TeacherQuadSDKValidity``     Raibert       Quad-SDK's map               heading cells
``TeacherWideRim``             Raibert       holes + 2-vertex rim, steps  heading cells
=============================  ============  ===========================  =====================

Each is a FootstepPlanner; ``VARIANTS`` lists them by name for ``bench.compare --planners
policies.teacher_variants:ClassName``. A planner alone is not what a student of it deploys:
the residual planner composes the action with Raibert's footholds through its own guards, dead
zone and swing hold. ``AsResidual`` subclasses run a teacher exactly so, its label as the
policy (the training environment's label, ``policies.teacher.teacher_action``, asked every
policy period, or at every planner call for the ``…100Hz`` ones): the student that imitates
it without error.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from planners.base import FootholdPlan, FootstepPlanner, PlanContext
from planners.quadsdk import QuadSDKConfig, QuadSDKPlanner
from planners.raibert import RaibertConfig, RaibertPlanner
from planners.residual import ResidualPlanner
from planners.traversability import TraversabilityMap
from policies.env_config import EnvConfig
from policies.residual import PLAN_PERIOD
from policies.teacher import TeacherPlanner, teacher_action


class QuadSDKAroundRaibert(QuadSDKPlanner):
    """Quad-SDK's planner (its map, spiral search and hysteresis) around the Raibert
    footholds instead of its own nominal."""

    name = "quadsdk_around_raibert"

    def __init__(self, cfg: QuadSDKConfig | None = None, prior: RaibertConfig | None = None):
        super().__init__(cfg or QuadSDKConfig())
        self.prior = RaibertPlanner(prior or RaibertConfig())

    def _nominal_xy(self, ctx: PlanContext, tmap: TraversabilityMap) -> np.ndarray:
        return self.prior.nominal(ctx)[:, 0:2]


class QuadSDKAroundRaibertNoHysteresis(QuadSDKAroundRaibert):
    """As QuadSDKAroundRaibert without the previous foothold's pull (prev_weight 0: the
    choice is then a function of the state, as a label must be)."""

    name = "quadsdk_around_raibert_no_hysteresis"

    def __init__(self) -> None:
        super().__init__(QuadSDKConfig(prev_weight=0.0))


class QuadSDKNoHysteresis(QuadSDKPlanner):
    """Quad-SDK's planner without the previous foothold's pull (prev_weight 0): what the
    pull is worth to Quad-SDK itself."""

    name = "quadsdk_no_hysteresis"

    def __init__(self) -> None:
        super().__init__(QuadSDKConfig(prev_weight=0.0))


class QuadSDKAroundRaibertGuardAll(QuadSDKAroundRaibert):
    """As QuadSDKAroundRaibert with the guard-aware search on every leg (the teacher's
    scope), not only on those whose nominal is invalid."""

    name = "quadsdk_around_raibert_guard_all"

    def __init__(self) -> None:
        super().__init__(QuadSDKConfig(guard_search_scope="all"))


class TeacherQuadSDKNominal(TeacherPlanner):
    """The teacher's cells and validity around Quad-SDK's nominal footholds."""

    name = "teacher_quadsdk_nominal"

    def _nominal_xy(self, ctx: PlanContext, tmap: TraversabilityMap) -> np.ndarray:
        return QuadSDKPlanner._nominal_xy(self, ctx, tmap)


class TeacherQuadSDKValidity(TeacherPlanner):
    """The teacher's heading cells around Raibert, safe where Quad-SDK's map is above its
    threshold (slope, roughness and holes count) instead of off holes and step edges."""

    name = "teacher_quadsdk_validity"

    def traversability(self, terrain) -> TraversabilityMap:
        fresh = terrain is not self._terrain or self._map is None
        tmap = super().traversability(terrain)
        if fresh:
            valid = tmap.padded_trav(self._pad) > self.cfg.trav_threshold
            self._trav_pad = valid.astype(np.float64)
        return tmap


class TeacherWideRim(TeacherPlanner):
    """The teacher with two vertices (8 cm) of a hole's rim invalid instead of one."""

    name = "teacher_wide_rim"
    rim_cells = 2


class AsResidual(ResidualPlanner):
    """A teacher run as the residual of the default training environment (EnvConfig():
    residual_v6's prior, action box and dead zone, guards and swing hold, with its deployed
    guard_moved_only), the teacher's label its policy. Subclasses name the teacher."""

    name = "as_residual"
    query_period: float | None = None
    """Ask the teacher this often [s] instead of once per the environment's policy period
    (policies.residual.planner_every_plan: ``PLAN_PERIOD``, every planner call)."""

    def make_teacher(self, env: EnvConfig) -> FootstepPlanner:
        """The teacher (the training environment's own for the default)."""
        return TeacherPlanner(prior=env.prior, grid=env.obs.cell_grid())

    def env_config(self) -> EnvConfig:
        """The environment whose prior, action and guards the channel uses (the default)."""
        return EnvConfig()

    def __init__(self) -> None:
        env = self.env_config()
        self.teacher = self.make_teacher(env)
        self._action = env.action
        cfg = dataclasses.replace(env.residual(), guard_moved_only=True)
        if self.query_period is not None:
            cfg = dataclasses.replace(cfg, policy_dt=self.query_period)
        super().__init__(RaibertPlanner(env.prior), self._label, cfg)

    def reset(self, seed: int = 0) -> None:
        super().reset(seed)
        self.teacher.reset(seed)

    def _label(self, ctx: PlanContext, nominal: np.ndarray) -> np.ndarray:
        plan: FootholdPlan = self.teacher.plan(ctx)
        return teacher_action(plan.footholds, nominal, float(ctx.state.rpy[2]), self._action)


class TeacherAsResidual(AsResidual):
    """The training environment's teacher as the residual."""

    name = "teacher_as_residual"


class QuadSDKAroundRaibertAsResidual(AsResidual):
    """QuadSDKAroundRaibert as the residual."""

    name = "quadsdk_around_raibert_as_residual"

    def make_teacher(self, env: EnvConfig) -> FootstepPlanner:
        return QuadSDKAroundRaibert(prior=env.prior)


class QuadSDKAroundRaibertNoHysteresisAsResidual(AsResidual):
    """QuadSDKAroundRaibertNoHysteresis as the residual."""

    name = "quadsdk_around_raibert_no_hysteresis_as_residual"

    def make_teacher(self, env: EnvConfig) -> FootstepPlanner:
        return QuadSDKAroundRaibert(QuadSDKConfig(prev_weight=0.0), prior=env.prior)


class QuadSDKAroundRaibertAsResidual100Hz(QuadSDKAroundRaibertAsResidual):
    """QuadSDKAroundRaibertAsResidual (with the previous foothold's pull) asked at every
    planner call."""

    name = "quadsdk_around_raibert_as_residual_100hz"
    query_period = PLAN_PERIOD


class TeacherAsResidual100Hz(TeacherAsResidual):
    """TeacherAsResidual asked at every planner call."""

    name = "teacher_as_residual_100hz"
    query_period = PLAN_PERIOD


class QuadSDKAroundRaibertNoHysteresisAsResidual100Hz(QuadSDKAroundRaibertNoHysteresisAsResidual):
    """QuadSDKAroundRaibertNoHysteresisAsResidual asked at every planner call."""

    name = "quadsdk_around_raibert_no_hysteresis_as_residual_100hz"
    query_period = PLAN_PERIOD


class TeacherQuadSDKValidityAsResidual100Hz(AsResidual):
    """TeacherQuadSDKValidity (the teacher's cells on Quad-SDK's map: the rule a cell student
    of it starts from) as the residual, asked at every planner call."""

    name = "teacher_quadsdk_validity_as_residual_100hz"
    query_period = PLAN_PERIOD

    def make_teacher(self, env: EnvConfig) -> FootstepPlanner:
        return TeacherQuadSDKValidity(prior=env.prior, grid=env.obs.cell_grid())


VARIANTS: dict[str, type] = {
    cls.name: cls
    for cls in (
        QuadSDKAroundRaibert,
        QuadSDKAroundRaibertNoHysteresis,
        QuadSDKAroundRaibertGuardAll,
        QuadSDKNoHysteresis,
        TeacherQuadSDKNominal,
        TeacherQuadSDKValidity,
        TeacherWideRim,
        TeacherAsResidual,
        QuadSDKAroundRaibertAsResidual,
        QuadSDKAroundRaibertNoHysteresisAsResidual,
        TeacherAsResidual100Hz,
        QuadSDKAroundRaibertAsResidual100Hz,
        QuadSDKAroundRaibertNoHysteresisAsResidual100Hz,
        TeacherQuadSDKValidityAsResidual100Hz,
    )
}
"""The variants by name."""

__all__ = [
    "VARIANTS",
    "AsResidual",
    "QuadSDKAroundRaibertAsResidual",
    "QuadSDKAroundRaibertAsResidual100Hz",
    "QuadSDKAroundRaibertNoHysteresisAsResidual",
    "QuadSDKAroundRaibertNoHysteresisAsResidual100Hz",
    "TeacherAsResidual",
    "TeacherAsResidual100Hz",
    "QuadSDKAroundRaibert",
    "QuadSDKAroundRaibertGuardAll",
    "QuadSDKAroundRaibertNoHysteresis",
    "QuadSDKNoHysteresis",
    "TeacherQuadSDKNominal",
    "TeacherQuadSDKValidity",
    "TeacherQuadSDKValidityAsResidual100Hz",
    "TeacherWideRim",
]
