"""Observers: per-tick hooks of a trial that summarise into columns of its row.

`CoreMetrics` gives the columns of `bench.trial`'s JSON object; the suite adds observers for
stability margins, residual size, guards and faults without touching the trial loop.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from episode.loop import COURSE_EVERY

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
    """Progress along the commanded course, tracking errors and solver statistics.

    Velocity mode: progress is the arc length along the commanded course (episode.course) over
    the commanded distance so far; cross-track is the distance from that course. Path mode:
    the path follower's arc length and cross-track error along the reference path.
    """

    def start(self, ctx: TrialContext, state: RobotState) -> None:
        n = int(round(ctx.spec.duration / ctx.world.dt)) + 1
        self._xtrack = np.zeros(n)
        self._k = 0
        self._k0 = int(round(TRANSIENT_S / ctx.world.dt))
        self._expected = 0.0
        self._ref_yaw = float(state.rpy[2])
        self._rows: list[tuple[float, ...]] = []
        """Per tick: yaw, world vx, vy, yaw rate; commanded vx, vy, yaw rate (the errors are
        computed from them in ``summary``, elementwise as they were per tick)."""
        self._dt = ctx.world.dt
        self._stand_time = ctx.stack.cfg.stand_time

    def on_step(self, ctx, state, cmd, plan, tau) -> None:
        k = self._k
        vel = state.vel
        self._rows.append(
            (state.rpy[2], vel[0], vel[1], state.omega[2], cmd.vx, cmd.vy, cmd.yaw_rate)
        )
        if ctx.follower is not None:
            self._xtrack[k] = ctx.follower.cross_track
        elif k % COURSE_EVERY == 0 and ctx.course is not None:
            self._xtrack[k] = ctx.course.measure(float(state.pos[0]), float(state.pos[1]))[1]
        else:
            self._xtrack[k] = self._xtrack[k - 1] if k else 0.0
        if state.t >= self._stand_time:
            if ctx.follower is not None:  # velocity mode: the course knows its distance
                self._expected += np.hypot(cmd.vx, cmd.vy) * self._dt
            self._ref_yaw += cmd.yaw_rate * self._dt
        self._k = k + 1

    def _errors(self, k0: int, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Planar velocity errors in the yaw frame (k - k0, 2) and yaw-rate errors of ticks
        k0..k-1 (numpy's cos / sin of an array are its scalar ones, bit for bit)."""
        rows = np.array(self._rows[k0:k], dtype=float).reshape(-1, 7)
        yaw, v0, v1, om = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3]
        c, s = np.cos(yaw), np.sin(yaw)
        err = np.empty((len(rows), 2))
        err[:, 0] = (c * v0 + s * v1) - rows[:, 4]
        err[:, 1] = (-s * v0 + c * v1) - rows[:, 5]
        return err, om - rows[:, 6]

    def summary(self, ctx: TrialContext, state: RobotState) -> dict[str, Any]:
        k, k0 = self._k, self._k0
        c = ctx.stack.counters
        x, y = float(state.pos[0]), float(state.pos[1])
        if ctx.follower is not None:
            ctx.follower.command(state.pos[0:2], state.rpy[2])
            distance = ctx.follower.progress_m
            expected = min(self._expected, ctx.follower.length)
            final_cross = ctx.follower.cross_track
        else:
            assert ctx.course is not None
            distance, final_cross = ctx.course.measure(x, y)
            expected = ctx.course.expected_m
        progress = 1.0 if expected < 1e-9 else distance / expected
        if k > k0:
            err, yaw_errs = self._errors(k0, k)
            vel_err = float(np.linalg.norm(err.mean(axis=0)))
            vel_rms = float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
            yaw_err = float(abs(yaw_errs.mean()))
        else:
            vel_err = vel_rms = yaw_err = float("nan")
        xt = np.append(self._xtrack[:k], final_cross)
        heading = math.atan2(
            math.sin(state.rpy[2] - self._ref_yaw), math.cos(state.rpy[2] - self._ref_yaw)
        )
        return {
            "duration_s": float(state.t),
            "distance_m": float(distance),
            "progress": float(min(1.0, progress)),
            "cross_track_max": float(np.abs(xt).max()),
            "vel_err_mean": vel_err,
            "vel_err_rms": vel_rms,
            "yaw_rate_err_mean": yaw_err,
            "heading_drift_rad": float(heading),
            "cross_track_rms": float(np.sqrt(np.mean(xt**2))),
            "mpc_ms_p50": _pct(c.mpc_ms, 50),
            "mpc_ms_p99": _pct(c.mpc_ms, 99),
            "wbc_us_p50": _pct(c.wbc_us, 50),
            "wbc_us_p99": _pct(c.wbc_us, 99),
            "mpc_fail": c.mpc_fail,
            "wbc_fail": c.wbc_fail,
            "fallback_ticks": c.fallback_ticks,
        }
