"""Observers: per-tick hooks of a trial that summarise into columns of its row.

`CoreMetrics` gives the columns of `bench.trial`'s JSON object; the suite adds observers for
stability margins, residual size, guards and faults without touching the trial loop.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:
    from bench.trial import TrialContext
    from planners.base import FootholdPlan
    from sim.state import Command, RobotState

TRANSIENT_S = 2.0
"""Start-up time excluded from the tracking errors [s]."""


class Observer(Protocol):
    def start(self, ctx: TrialContext, state: RobotState) -> None: ...

    def on_step(
        self,
        ctx: TrialContext,
        state: RobotState,
        cmd: Command,
        plan: FootholdPlan,
        tau: np.ndarray,
    ) -> None: ...

    def summary(self, ctx: TrialContext, state: RobotState) -> dict[str, Any]: ...


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


class CoreMetrics:
    """Distance, progress, tracking errors and solver statistics."""

    def start(self, ctx: TrialContext, state: RobotState) -> None:
        n = int(round(ctx.spec.duration / ctx.world.dt)) + 1
        self._err = np.zeros((n, 2))
        self._yaw_err = np.zeros(n)
        self._xtrack = np.zeros(n)
        self._k = 0
        self._k0 = int(round(TRANSIENT_S / ctx.world.dt))
        self._start = state.pos[0:2].copy()
        self._expected = 0.0

    def on_step(self, ctx, state, cmd, plan, tau) -> None:
        k = self._k
        c, s = np.cos(state.rpy[2]), np.sin(state.rpy[2])
        vx = c * state.vel[0] + s * state.vel[1]
        vy = -s * state.vel[0] + c * state.vel[1]
        self._err[k, 0] = vx - cmd.vx
        self._err[k, 1] = vy - cmd.vy
        self._yaw_err[k] = state.omega[2] - cmd.yaw_rate
        if ctx.follower is not None:
            self._xtrack[k] = ctx.follower.cross_track
        if state.t >= ctx.stack.cfg.stand_time:
            self._expected += np.hypot(cmd.vx, cmd.vy) * ctx.world.dt
        self._k = k + 1

    def summary(self, ctx: TrialContext, state: RobotState) -> dict[str, Any]:
        k, k0 = self._k, self._k0
        c = ctx.stack.counters
        if ctx.follower is not None:
            distance = ctx.follower.progress_m
            progress = ctx.follower.progress
        else:
            distance = float(np.hypot(*(state.pos[0:2] - self._start)))
            xmin, xmax, ymin, ymax = ctx.world.terrain.extent
            m = 0.6  # bench.trial.COURSE_EDGE
            x, y = state.pos[0], state.pos[1]
            inside = xmin + m < x < xmax - m and ymin + m < y < ymax - m
            reached_end = not inside and distance > 1.0
            progress = 1.0 if self._expected < 1e-9 or reached_end else distance / self._expected
        if k > k0:
            vel_err = float(np.linalg.norm(self._err[k0:k].mean(axis=0)))
            yaw_err = float(abs(self._yaw_err[k0:k].mean()))
        else:
            vel_err = yaw_err = float("nan")
        xt = self._xtrack[:k]
        return {
            "duration_s": float(state.t),
            "distance_m": float(distance),
            "progress": float(min(1.0, progress)),
            "vel_err_mean": vel_err,
            "yaw_rate_err_mean": yaw_err,
            "cross_track_rms": float(np.sqrt(np.mean(xt**2)))
            if ctx.follower and k
            else float("nan"),
            "mpc_ms_p50": _pct(c.mpc_ms, 50),
            "mpc_ms_p99": _pct(c.mpc_ms, 99),
            "wbc_us_p50": _pct(c.wbc_us, 50),
            "wbc_us_p99": _pct(c.wbc_us, 99),
            "mpc_fail": c.mpc_fail,
            "wbc_fail": c.wbc_fail,
            "fallback_ticks": c.fallback_ticks,
        }
