"""The nominal foothold led by the base's velocity error: a variant of Quad-SDK's planner.

planners.quadsdk's nominal foothold puts the hips where the commanded twist takes them from
the measured position, plus its velocity term (Quad-SDK's own code takes them from its
NMPC's body plan, which starts at the measured state; README, "Why a trial failed"). When the
base runs ahead of or behind the command, the nominal drifts while the leg swings, and where
it lies in a trench the choice between the near and the far rim flips late in the swing
(bench.why: the late switches). ``velocity_lead`` moves the nominal by ``gain`` times the
planar velocity error times the time to touchdown, so that the choice is made nearer to where
the nominal will end. ``QuadSDKVelocityLead`` is quadsdk with the lead at gain 0.5 before
its search; nothing else changes. ``ResidualVelocityLead100Hz`` is residual_100hz on a
Raibert prior led the same way, and ``ResidualHazardLead100Hz`` the same with the lead only
on the legs its hazard test flags. ``QuadSDKAroundRaibertLead`` is a candidate teacher
(Quad-SDK's search and pull around the led Raibert footholds),
``QuadSDKAroundRaibertLeadAsResidual100Hz`` that teacher run as the residual.
``PlannerAsResidual100Hz`` and its subclasses run quadsdk and the led quadsdk through the
residual's channel, with and without its dead zone and guards. Measured candidates, not the
benchmark's planners (docs/planners.md; README, "Why a trial failed").

Run with ``bench.compare --planners policies.lead:QuadSDKVelocityLead`` (or
``policies.lead:ResidualVelocityLead100Hz``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from planners.base import FootstepPlanner, PlanContext
from planners.quadsdk import QuadSDKPlanner
from planners.raibert import RaibertPlanner
from planners.residual import ResidualPlanner
from planners.traversability import TraversabilityMap
from policies.env_config import EnvConfig
from policies.residual import PLAN_PERIOD, planner_every_plan
from policies.teacher_variants import AsResidual, QuadSDKAroundRaibert

LEAD_GAIN = 0.5
"""The lead's gain: the share of the velocity error assumed to last until touchdown."""


def velocity_lead(ctx: PlanContext, xy: np.ndarray, gain: float = LEAD_GAIN) -> np.ndarray:
    """``xy`` (4, 2) moved by ``gain`` (v - v_cmd) ttd per leg, world [m]: v the base's planar
    velocity, v_cmd the command's in the world, ttd each leg's time to touchdown."""
    st = ctx.state
    v_d = ctx.command.world_velocity(float(st.rpy[2]))[0:2]
    err = np.asarray(st.vel[0:2], dtype=float) - v_d
    ttd = np.asarray(ctx.time_to_touchdown, dtype=float)
    return np.asarray(xy, dtype=float) + gain * err[None, :] * ttd[:, None]


class QuadSDKVelocityLead(QuadSDKPlanner):
    """Quad-SDK's planner searching around its nominal led by the velocity error."""

    name = "quadsdk_velocity_lead"
    gain = LEAD_GAIN

    def _nominal_xy(self, ctx: PlanContext, tmap: TraversabilityMap) -> np.ndarray:
        return velocity_lead(ctx, super()._nominal_xy(ctx, tmap), self.gain)


class RaibertVelocityLead(RaibertPlanner):
    """Raibert's footholds led by the velocity error (z on the terrain under the led xy)."""

    name = "raibert_velocity_lead"
    gain = LEAD_GAIN

    def nominal(self, ctx: PlanContext) -> np.ndarray:
        return self.lead(ctx, super().nominal(ctx))

    def lead(self, ctx: PlanContext, plain: np.ndarray) -> np.ndarray:
        """Raibert's footholds ``plain`` (4, 3) led (a new array)."""
        out = np.array(plain, dtype=float, copy=True)
        out[:, 0:2] = velocity_lead(ctx, out[:, 0:2], self.gain)
        out[:, 2] = np.asarray(ctx.terrain.height(out[:, 0], out[:, 1])) + ctx.foot_radius
        return out


class ResidualVelocityLead100Hz(ResidualPlanner):
    """residual_100hz on the led Raibert prior: the policy, its hazard test and the legs it
    leaves alone all see the led footholds (so it is not Raibert where it does nothing)."""

    name = "residual_velocity_lead_100hz"

    def __init__(self) -> None:
        base = planner_every_plan()
        prior = RaibertVelocityLead(base.prior.cfg)  # type: ignore[attr-defined]
        super().__init__(prior, base.policy, base.cfg, base.hazard)


class ResidualHazardLead100Hz(ResidualVelocityLead100Hz):
    """residual_100hz whose Raibert prior is led only for the legs where the plain or the led
    prior foothold is unsafe by the policy's hazard test (a hole's rim, a step edge): away
    from hazards it is residual_100hz, foothold for foothold."""

    name = "residual_hazard_lead_100hz"

    def nominal(self, ctx: PlanContext) -> np.ndarray:
        prior = self.prior
        assert isinstance(prior, RaibertVelocityLead)
        plain = RaibertPlanner.nominal(prior, ctx)
        led = prior.lead(ctx, plain)
        assert self.hazard is not None
        unsafe = np.asarray(self.hazard(ctx, plain), dtype=bool) | np.asarray(
            self.hazard(ctx, led), dtype=bool
        )
        return np.where(unsafe[:, None], led, plain)


class QuadSDKAroundRaibertLead(QuadSDKAroundRaibert):
    """Quad-SDK's search (its map, spiral and pull) around the Raibert footholds led by the
    velocity error: a candidate teacher for the residual."""

    name = "quadsdk_around_raibert_lead"
    gain = LEAD_GAIN

    def _nominal_xy(self, ctx: PlanContext, tmap: TraversabilityMap) -> np.ndarray:
        return velocity_lead(ctx, super()._nominal_xy(ctx, tmap), self.gain)


class QuadSDKAroundRaibertLeadAsResidual100Hz(AsResidual):
    """QuadSDKAroundRaibertLead run as the residual (its label the policy), asked at every
    planner call: what a student that learned it exactly would do."""

    name = "quadsdk_around_raibert_lead_as_residual_100hz"
    query_period = PLAN_PERIOD

    def make_teacher(self, env: EnvConfig) -> FootstepPlanner:
        return QuadSDKAroundRaibertLead(prior=env.prior)


class PlannerAsResidual100Hz(AsResidual):
    """A planner's footholds run through the residual channel (the Raibert prior, the action
    box and its dead zone, the guards on moved legs, the swing hold), asked at every planner
    call: what a student that copied the planner exactly would do. ``deadband`` and
    ``guards_off`` switch the channel's dead zone and its workspace, side and clearance guards
    (the support guard is off in the training environment already). The label of a
    continuous planner is not a cell: a dead zone zeroes its shifts below 2 cm per axis."""

    name = "planner_as_residual_100hz"
    query_period = PLAN_PERIOD
    deadband: float | None = None
    """The action's dead zone (None: the training environment's, 0.08)."""
    guards_off: tuple[str, ...] = ()
    """The channel's guards switched off (planners.guards.GuardConfig fields)."""

    def make_teacher(self, env: EnvConfig) -> FootstepPlanner:
        return QuadSDKPlanner()

    def env_config(self) -> EnvConfig:
        env = EnvConfig()
        if self.deadband is not None:
            env = dataclasses.replace(
                env, action=dataclasses.replace(env.action, deadband=self.deadband)
            )
        if self.guards_off:
            flags: dict[str, Any] = dict.fromkeys(self.guards_off, False)
            env = dataclasses.replace(env, guards=dataclasses.replace(env.guards, **flags))
        return env


class QuadSDKAsResidual100Hz(PlannerAsResidual100Hz):
    """quadsdk through the residual channel."""

    name = "quadsdk_as_residual_100hz"


class QuadSDKVelocityLeadAsResidual100Hz(PlannerAsResidual100Hz):
    """QuadSDKVelocityLead through the residual channel."""

    name = "quadsdk_velocity_lead_as_residual_100hz"

    def make_teacher(self, env: EnvConfig) -> FootstepPlanner:
        return QuadSDKVelocityLead()


class QuadSDKVelocityLeadAsResidualNoDeadband100Hz(QuadSDKVelocityLeadAsResidual100Hz):
    """The same with no dead zone."""

    name = "quadsdk_velocity_lead_as_residual_no_deadband_100hz"
    deadband = 0.0


class QuadSDKVelocityLeadAsResidualNoDeadbandNoGuards100Hz(
    QuadSDKVelocityLeadAsResidualNoDeadband100Hz
):
    """The same with no dead zone and no workspace, side or clearance guard."""

    name = "quadsdk_velocity_lead_as_residual_no_deadband_no_guards_100hz"
    guards_off = ("workspace", "side", "clearance")


class QuadSDKVelocityLeadAsResidualNoDeadbandNoWorkspace100Hz(
    QuadSDKVelocityLeadAsResidualNoDeadband100Hz
):
    """No dead zone, no workspace guard."""

    name = "quadsdk_velocity_lead_as_residual_no_deadband_no_workspace_100hz"
    guards_off = ("workspace",)


class QuadSDKVelocityLeadAsResidualNoDeadbandNoSide100Hz(
    QuadSDKVelocityLeadAsResidualNoDeadband100Hz
):
    """No dead zone, no side guard."""

    name = "quadsdk_velocity_lead_as_residual_no_deadband_no_side_100hz"
    guards_off = ("side",)


class QuadSDKVelocityLeadAsResidualNoDeadbandNoClearance100Hz(
    QuadSDKVelocityLeadAsResidualNoDeadband100Hz
):
    """No dead zone, no clearance guard."""

    name = "quadsdk_velocity_lead_as_residual_no_deadband_no_clearance_100hz"
    guards_off = ("clearance",)


__all__ = [
    "LEAD_GAIN",
    "PlannerAsResidual100Hz",
    "QuadSDKAsResidual100Hz",
    "QuadSDKVelocityLeadAsResidual100Hz",
    "QuadSDKVelocityLeadAsResidualNoDeadband100Hz",
    "QuadSDKVelocityLeadAsResidualNoDeadbandNoClearance100Hz",
    "QuadSDKVelocityLeadAsResidualNoDeadbandNoGuards100Hz",
    "QuadSDKVelocityLeadAsResidualNoDeadbandNoSide100Hz",
    "QuadSDKVelocityLeadAsResidualNoDeadbandNoWorkspace100Hz",
    "QuadSDKAroundRaibertLead",
    "QuadSDKAroundRaibertLeadAsResidual100Hz",
    "ResidualHazardLead100Hz",
    "QuadSDKVelocityLead",
    "RaibertVelocityLead",
    "ResidualVelocityLead100Hz",
    "velocity_lead",
]
