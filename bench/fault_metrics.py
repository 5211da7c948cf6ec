"""Per-trial fault columns: when the detector declared the fault, when the robot stood again on
three legs, and how far it walked after the fault.

Every column is measured from the fault onset (`FaultInjector.response_onset`: the first
actuator fault that took effect when the trial has one, a push before it not counting; else
the first fault event, the row's fault_time_s) and is empty in a trial where that fault did
not take effect (a trial without faults, or one that ended before its fault):

- detection_time_s: the time the stack's actuator-fault detector (controllers.fault_detect)
  declared a fault [s]; empty if it never did. The one column kept without a fault: there it
  is a false alarm, so a fault-free grid counts its false alarms. It is the stack's
  `counters.fault_detected_t` whenever the stack went three-legged on it; a locked joint is
  declared too, though the stack stays on four legs.
- detection_latency_s: detection_time_s - fault_time_s [s] (< 0: an alarm before the fault).
- recovery_time_s: `recovery_time` of the base height above the ground under the base: the
  time from the fault until it is within `TOLERANCE` of the three-legged stand height
  (`stand_height_three`) and stays there for `HOLD` [s]. Only for trials where the stack went
  three-legged and the episode ended normally (episode.ENDINGS: not a fall, divergence,
  solver failure or off-course); empty otherwise, or if the height never settles.
- distance_after_fault_m: distance along the commanded course (or path) covered from the
  fault onset to the end of the trial, i.e. the row's distance_m minus its value at the onset
  (the course is measured every episode.COURSE_EVERY ticks: at most 8 ms stale) [m].

bench.three_leg's standing and trotting figures use the same `stand_height_three` and
`recovery_time`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from episode import ENDINGS
from sim.robot import PinRobot, body_inertia, load_pinocchio

if TYPE_CHECKING:
    from bench.trial import TrialContext
    from controllers.stack import StackConfig
    from planners.base import FootholdPlan
    from sim.state import Command, RobotState
    from sim.terrain import Heightfield

HOLD = 0.5
"""A height back in the band counts as recovered once it stays there this long [s]."""
TOLERANCE = 0.05
"""Height band around the three-legged stand height [m]."""
COLUMNS = ("detection_time_s", "detection_latency_s", "recovery_time_s", "distance_after_fault_m")
"""The columns `FaultObserver` adds to a row."""


def stand_height_three(cfg: StackConfig, robot: PinRobot | None = None) -> float:
    """Base height of the commanded three-legged stance on flat ground [m] (`robot`: the
    trial's Pinocchio model; None loads the go2)."""
    _, com_offset = body_inertia(robot if robot is not None else load_pinocchio())
    return cfg.three_leg.com_height - float(com_offset[2])


def base_height(terrain: Heightfield, state: RobotState) -> float:
    """Height of the base above the ground right under it [m]."""
    ground = float(terrain.height(state.pos[0:1], state.pos[1:2])[0])
    return float(state.pos[2]) - ground


def recovery_time(
    t: np.ndarray, z: np.ndarray, t_fault: float, z3: float, tolerance: float = TOLERANCE
) -> float | None:
    """Time from the fault until the base height z(t) [m] is within `tolerance` of `z3` and
    stays there for `HOLD` (or to the end of the trial, if sooner) [s]; 0 if it never left;
    None if it never settles."""
    inside = np.abs(z - z3) <= tolerance
    idx = np.flatnonzero(t >= t_fault)
    if idx.size == 0:
        return None
    start = None
    for i in idx:
        if not inside[i]:
            start = None
            continue
        if start is None:
            start = i
        if t[i] - t[start] >= HOLD or i == len(t) - 1:
            return max(0.0, float(t[start] - t_fault)) if start != idx[0] else 0.0
    return None


class FaultObserver:
    """The fault columns of a trial (see the module docstring). Does nothing in a trial
    without fault events, and records only from the fault onset on."""

    def start(self, ctx: TrialContext, state: RobotState) -> None:
        faults = ctx.extras.get("faults")
        self._faults = faults if faults is not None and faults.faults else None
        self._onset: float | None = None
        self._along0 = 0.0
        self._t: list[float] = []
        self._z: list[float] = []

    @staticmethod
    def _along(ctx: TrialContext) -> float:
        if ctx.follower is not None:
            return float(ctx.follower.progress_m)
        assert ctx.course is not None
        return float(ctx.course.along_m)

    def on_step(
        self,
        ctx: TrialContext,
        state: RobotState,
        cmd: Command,
        plan: FootholdPlan,
        tau: np.ndarray,
    ) -> None:
        if self._faults is None:
            return
        if self._onset is None:
            self._onset = self._faults.response_onset
            if self._onset is None:
                return
            self._along0 = self._along(ctx)
        assert ctx.episode is not None
        self._t.append(float(state.t))
        self._z.append(base_height(ctx.episode.terrain, state))

    def summary(self, ctx: TrialContext, state: RobotState) -> dict[str, Any]:
        """Run after CoreMetrics' summary (it measures the course at the final state)."""
        onset = self._onset
        det = ctx.stack.detector.detected
        t_det = float(det.time) if det is not None else None
        if self._faults is None or onset is None:
            # no fault took effect: a declared fault is a false alarm, and its time is kept
            # (so a fault-free grid counts its false alarms: detection_time_s non-empty)
            return {**dict.fromkeys(COLUMNS), "detection_time_s": t_det}
        rec = None
        ended = ctx.episode is not None and ctx.episode.reason in ENDINGS
        if ctx.stack.counters.fault_detected_t is not None and ended:
            z3 = stand_height_three(ctx.stack.cfg, ctx.world.robot)
            rec = recovery_time(np.asarray(self._t), np.asarray(self._z), onset, z3)
        return {
            "detection_time_s": t_det,
            "detection_latency_s": t_det - onset if t_det is not None else None,
            "recovery_time_s": rec,
            "distance_after_fault_m": self._along(ctx) - self._along0,
        }


__all__ = [
    "COLUMNS",
    "HOLD",
    "TOLERANCE",
    "FaultObserver",
    "base_height",
    "recovery_time",
    "stand_height_three",
]
