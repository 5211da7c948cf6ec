"""The residual footstep planner: a prior planner's footholds + a policy's correction, through
the safety guards, with each late swing's foothold held until touchdown.

Any prior (a FootstepPlanner; Raibert's by default) and any policy: a callable that maps what
the planner sees, ``(ctx, nominal)`` (the PlanContext and the prior's (4, 3) footholds), to an
action in [-1, 1]^12 (FL FR RL RR, (x, y, z) each, heading frame). The policy is queried every
``policy_dt`` of simulated time and its residual held in between; the footholds are
recomposed at every planner call (100 Hz) from the prior's current footholds:

    footholds = SwingHold(guards(prior(ctx) + ActionConfig.residual(action, yaw)))

Two optional restrictions (``ResidualConfig``), off by default: ``hazard_only`` ignores a
leg's action unless a ``hazard`` test (given to the planner) finds the prior's foothold
unsafe, and ``guard_moved_only`` gives a leg the residual leaves alone the prior's own
foothold, unguarded. With both, a residual that does nothing IS its prior.

``policies.residual.load_policy`` returns such a callable for a trained checkpoint (its
observation features are policies.features), and ``policies.residual.planner_from_checkpoint``
builds this planner with the checkpoint's configuration. This module knows nothing of
training.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from planners.base import FootholdPlan, FootstepPlanner, PlanContext, late_swing
from planners.guards import GuardConfig, GuardResult, SafetyGuards, guards_for
from planners.raibert import RaibertPlanner
from sim.exceptions import ConfigError

Policy = Callable[[PlanContext, np.ndarray], np.ndarray]
"""(ctx, prior footholds (4, 3) [m]) -> action (12,) in [-1, 1]."""
Hazard = Callable[[PlanContext, np.ndarray], np.ndarray]
"""(ctx, prior footholds (4, 3) [m]) -> (4,) bool: the legs whose prior foothold is unsafe."""
_TIME_TOL = 1e-6


@dataclass(frozen=True)
class ActionConfig:
    """Scaling of the 12-D action in [-1, 1] to a foothold residual."""

    scale_xy: float = 0.25
    """Largest residual along heading x and y [m]: Quad-SDK's foothold search radius, so the
    teacher (policies.teacher) can be imitated everywhere. A ±0.12 m box held the teacher's
    gaps crossings to difficulty 0.4 (0/3 at 0.6, 3/3 with ±0.25 m); the residual penalty and
    the teacher's zero residual on safe ground keep the mean small."""
    scale_z: float = 0.02
    """Largest residual along z [m]."""
    deadband: float = 0.0
    """Dead zone of the action: each entry's |a| up to ``deadband`` gives no residual, and
    [deadband, 1] maps linearly onto [0, scale]. An imitated policy's output is never
    exactly 0 where the teacher's is (residual_v3 moved flat-ground footholds by 1.2 cm per
    entry on average, 4.0 cm in 12-D, all of it imitation error); the dead zone keeps that
    error out of the footholds. 0 for checkpoints trained without it; new trainings use
    ``policies.env.EnvConfig``'s default."""

    def __post_init__(self) -> None:
        if not (self.scale_xy > 0.0 and self.scale_z >= 0.0 and 0.0 <= self.deadband < 1.0):
            raise ConfigError("ActionConfig: scale_xy > 0, scale_z >= 0, 0 <= deadband < 1")

    def _shrink(self, a: np.ndarray) -> np.ndarray:
        if self.deadband <= 0.0:
            return a
        return np.sign(a) * np.maximum(np.abs(a) - self.deadband, 0.0) / (1.0 - self.deadband)

    def residual(self, action: np.ndarray, yaw: float) -> np.ndarray:
        """World-frame residual (4, 3) [m] of ``action`` (12,) given in the heading frame."""
        a = self._shrink(np.clip(np.asarray(action, dtype=float).reshape(4, 3), -1.0, 1.0))
        c, s = math.cos(yaw), math.sin(yaw)
        hx, hy = a[:, 0] * self.scale_xy, a[:, 1] * self.scale_xy
        return np.column_stack([c * hx - s * hy, s * hx + c * hy, a[:, 2] * self.scale_z])

    def action(self, heading_xy: np.ndarray) -> np.ndarray:
        """Action (12,) whose residual is ``heading_xy`` (4, 2) [m, heading frame] with z 0,
        clipped to the box; with a dead zone, shifts below ``deadband * scale_xy`` give 0
        (the inverse of ``residual`` elsewhere)."""
        u = np.clip(np.asarray(heading_xy, dtype=float) / self.scale_xy, -1.0, 1.0)
        if self.deadband > 0.0:
            big = np.abs(u) >= self.deadband
            u = np.where(big, np.sign(u) * (self.deadband + (1.0 - self.deadband) * np.abs(u)), 0.0)
        return np.column_stack([u, np.zeros(len(u))]).ravel()


def compose(
    ctx: PlanContext,
    nominal: np.ndarray,
    residual: np.ndarray,
    guards: SafetyGuards,
    legs: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, GuardResult]:
    """Footholds (4, 3) = guards(nominal + residual), the residual actually applied (after
    the support guard's scaling) and the guard result. z = terrain under the shifted xy +
    foot radius + residual z. ``legs``: the legs guarded (None: all; SafetyGuards.apply)."""

    def add(res: np.ndarray) -> np.ndarray:
        p = np.array(nominal, dtype=float, copy=True)
        p[:, 0:2] += res[:, 0:2]
        ground = np.asarray(ctx.terrain.height(p[:, 0], p[:, 1]), dtype=float)
        p[:, 2] = ground + ctx.foot_radius + res[:, 2]
        return p

    g = guards.apply(ctx, add(residual), residual, legs)
    applied = residual if g.residual is None else g.residual
    if g.residual_scale < 1.0:
        g2 = guards.apply(ctx, add(applied), legs=legs)
        g = GuardResult(
            footholds=g2.footholds,
            residual_scale=g.residual_scale,
            clamps=g2.clamps,
            scalings=g.scalings,
            residual=applied,
            margin=g.margin,
            workspace_clamps=g2.workspace_clamps,
            side_clamps=g2.side_clamps,
            clearance_pushes=g2.clearance_pushes,
        )
    return g.footholds, applied, g


class SwingHold:
    """Holds each swinging leg's foothold from swing progress ``freeze_after`` on until its
    touchdown (a new touchdown target, more than ``tol`` [s] from the last one, releases it).
    With ``moved_only``, only the legs whose foothold the residual has moved during this
    swing: the others follow the prior to touchdown, as Raibert alone does (held everywhere,
    the footholds stop answering pushes: residual_v4 walked 6 of 20 flat trials with pushes
    at difficulty 0.5-0.75, validation seeds 500-509, and 11 of 20 with the hold for moved
    legs only)."""

    def __init__(self, freeze_after: float, tol: float = 0.02, moved_only: bool = False) -> None:
        self.freeze_after = freeze_after
        self.tol = tol
        self.moved_only = moved_only
        self.reset()

    def reset(self) -> None:
        self._td = np.full(4, -np.inf)
        self._out = np.zeros((4, 3))
        self._moved = np.zeros(4, dtype=bool)

    def late(self, ctx: PlanContext) -> np.ndarray:
        """(4,) legs past ``freeze_after`` of their swing (none when freeze_after is 1)."""
        if self.freeze_after >= 1.0:
            return np.zeros(4, dtype=bool)
        return late_swing(ctx, self.freeze_after)

    def holding(self, ctx: PlanContext) -> np.ndarray:
        """(4,) legs whose foothold the hold keeps from now to touchdown (late in the swing
        and, with ``moved_only``, moved by the residual in it)."""
        late = self.late(ctx)
        return late & self._moved if self.moved_only else late

    def apply(
        self, ctx: PlanContext, footholds: np.ndarray, nominal: np.ndarray, applied: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(footholds, residual) with the held legs' footholds replaced by the held ones and
        their residual by the held foothold's planar offset from ``nominal``."""
        td = float(ctx.state.t) + np.asarray(ctx.time_to_touchdown, dtype=float)
        out, res = footholds, applied
        same = np.abs(td - self._td) < self.tol
        hold = same & self.late(ctx)
        if self.moved_only:  # moved on an earlier tick of this swing (a late move is kept)
            hold &= same & self._moved
            moved = np.any(np.asarray(applied)[:, 0:2] != 0.0, axis=1)
            self._moved = (same & self._moved) | moved
        if hold.any():
            out = footholds.copy()
            out[hold] = self._out[hold]
            res = np.array(applied, dtype=float, copy=True)
            res[hold, 0:2] = out[hold, 0:2] - nominal[hold, 0:2]
        self._out = out.copy()
        self._td = td
        return out, res


class SafeKeep:
    """Keeps a swinging leg's last safe foothold when its new one is unsafe
    (ResidualConfig.keep_safe): per leg, the foothold sent on the last call and whether it
    was safe, for the same touchdown target (within ``tol`` [s])."""

    def __init__(self, tol: float = 0.02) -> None:
        self.tol = tol
        self.reset()

    def reset(self) -> None:
        self._td = np.full(4, -np.inf)
        self._out = np.zeros((4, 3))
        self._safe = np.zeros(4, dtype=bool)
        self.kept = 0
        """Plans (leg x call) that kept a safe foothold, over the trial."""

    def apply(
        self,
        ctx: PlanContext,
        footholds: np.ndarray,
        nominal: np.ndarray,
        applied: np.ndarray,
        hazard: Hazard,
    ) -> tuple[np.ndarray, np.ndarray, int]:
        """(footholds, residual, legs kept now)."""
        td = float(ctx.state.t) + np.asarray(ctx.time_to_touchdown, dtype=float)
        same = np.abs(td - self._td) < self.tol
        unsafe = np.asarray(hazard(ctx, footholds), dtype=bool)
        keep = same & ~np.asarray(ctx.contact, dtype=bool) & unsafe & self._safe
        out, res = footholds, applied
        n = int(np.count_nonzero(keep))
        if n:
            out = footholds.copy()
            out[keep] = self._out[keep]
            res = np.array(applied, dtype=float, copy=True)
            res[keep, 0:2] = out[keep, 0:2] - nominal[keep, 0:2]
            unsafe = unsafe & ~keep
            self.kept += n
        self._out = np.array(out, dtype=float, copy=True)
        self._safe = ~unsafe
        self._td = td
        return out, res, n


@dataclass(frozen=True)
class ResidualConfig:
    """How a residual planner composes the policy's action with the prior."""

    action: ActionConfig = field(default_factory=ActionConfig)
    guards: GuardConfig = field(default_factory=lambda: GuardConfig(support=False))
    """Guards on the composed footholds (see policies.env.EnvConfig.guards)."""
    freeze_after: float = 0.5
    """Swing progress after which a swinging leg's foothold is held until touchdown."""
    hold_moved_only: bool = False
    """Hold only the legs the residual moved during the swing (SwingHold.moved_only)."""
    policy_dt: float = 0.05
    """Policy period [s]: the residual is held this long."""
    hazard_only: bool = False
    """Ignore each leg's action unless the planner's ``hazard`` test finds its prior foothold
    unsafe (in or on the rim of a hole, on a step edge) when the policy is queried: the
    residual acts only where the prior needs a correction. residual_v6 on flat ground with
    pushes at difficulty 0.75 (validation seeds 500-509) walked 1 of 10 acting everywhere
    (its actor moves safe feet by 1-3 cm, pushes never having been in its training) and 3 of
    10 with this (Raibert alone: 5)."""
    guard_moved_only: bool = False
    """The guards act only on the legs the residual moves; a leg it leaves alone keeps the
    prior's own foothold, unguarded, so a residual that does nothing is its prior exactly.
    The workspace guard clamps the capture steps Raibert takes after a push: residual_v6
    with ``hazard_only`` and this walked 5 of the 10 trials above, the same as Raibert."""

    keep_safe: bool = False
    """A swinging leg whose newly composed foothold the ``hazard`` test finds unsafe, while
    the one this planner sent for the same touchdown on its last call was safe, keeps that
    one (``SafeKeep``). The policy's choice can flip late in a swing to a cell that the
    workspace guard then clamps into a gap (reference grid: 19 of residual_100hz's 111
    failures are such late switches, against 9 of quadsdk's, whose search skips the cells
    the guards would move: bench.why); a foothold kept on its stone is the remedy."""

    def __post_init__(self) -> None:
        if not self.policy_dt > 0:
            raise ConfigError(f"ResidualConfig.policy_dt must be > 0, got {self.policy_dt}")
        if not 0.0 <= self.freeze_after <= 1.0:
            raise ConfigError(
                f"ResidualConfig.freeze_after must be in [0, 1], got {self.freeze_after}"
            )


def zero_policy(ctx: PlanContext, nominal: np.ndarray) -> np.ndarray:
    """The policy with no correction (the planner is then its prior through the guards)."""
    return np.zeros(12)


class ResidualPlanner(FootstepPlanner):
    """``prior`` footholds + ``policy``'s residual, held for ``policy_dt`` of sim time, through
    the guards, a swing's foothold held over its second half (``SwingHold``)."""

    name = "residual"

    def __init__(
        self,
        prior: FootstepPlanner | None = None,
        policy: Policy = zero_policy,
        cfg: ResidualConfig = ResidualConfig(),
        hazard: Hazard | None = None,
    ) -> None:
        if (cfg.hazard_only or cfg.keep_safe) and hazard is None:
            raise ConfigError(
                "ResidualConfig.hazard_only and keep_safe need the planner's hazard test"
            )
        self.prior = prior if prior is not None else RaibertPlanner()
        self.policy = policy
        self.cfg = cfg
        self.hazard = hazard
        """Which prior footholds are unsafe (used with ``cfg.hazard_only``)."""
        self.guards = SafetyGuards(cfg=cfg.guards)
        """The guards of the robot of the last plan (rebuilt from PlanContext.robot)."""
        self.hold = SwingHold(cfg.freeze_after, moved_only=cfg.hold_moved_only)
        self.keep = SafeKeep() if cfg.keep_safe else None
        self.reset()

    def reset(self, seed: int = 0) -> None:
        self.prior.reset(seed)
        self._next_query = -math.inf
        self._residual = np.zeros((4, 3))
        self.hold.reset()
        if self.keep is not None:
            self.keep.reset()

    def nominal(self, ctx: PlanContext) -> np.ndarray:
        """The prior's footholds (4, 3), world [m]."""
        nominal = getattr(self.prior, "nominal", None)
        if nominal is not None:
            return np.asarray(nominal(ctx), dtype=float)
        return np.asarray(self.prior.plan(ctx).footholds, dtype=float)

    def plan(self, ctx: PlanContext) -> FootholdPlan:
        nominal = self.nominal(ctx)
        t = float(ctx.state.t)
        queried = t >= self._next_query - _TIME_TOL
        if queried:
            if self.cfg.hazard_only:  # the policy is asked only when some leg needs it
                assert self.hazard is not None
                unsafe = np.asarray(self.hazard(ctx, nominal), dtype=bool)
                action = (
                    np.where(np.repeat(unsafe, 3), np.asarray(self.policy(ctx, nominal)), 0.0)
                    if unsafe.any()
                    else np.zeros(12)
                )
            else:
                action = self.policy(ctx, nominal)
            self._residual = self.cfg.action.residual(action, float(ctx.state.rpy[2]))
            self._next_query = t + self.cfg.policy_dt
        self.guards = guards_for(self.guards, ctx.robot, self.cfg.guards)
        legs = np.any(self._residual != 0.0, axis=1) if self.cfg.guard_moved_only else None
        footholds, applied, g = compose(ctx, nominal, self._residual, self.guards, legs)
        counters = {**g.counters, "policy_queries": int(queried)}
        if self.keep is not None:
            assert self.hazard is not None
            footholds, applied, kept = self.keep.apply(
                ctx, footholds, nominal, applied, self.hazard
            )
            counters["safe_kept"] = kept
        footholds, applied = self.hold.apply(ctx, footholds, nominal, applied)
        return FootholdPlan(footholds=footholds, residual=applied, counters=counters)


__all__ = [
    "ActionConfig",
    "Hazard",
    "Policy",
    "ResidualConfig",
    "ResidualPlanner",
    "SafeKeep",
    "SwingHold",
    "compose",
    "zero_policy",
]
