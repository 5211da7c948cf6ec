"""Actuator fault detection from measurements: a joint-torque residual of the rigid-body model.

Each tick the stack commands torques τ_k; the WBC has just evaluated the joint rows of the
dynamics at the state of tick k (M_j, h_j + joint damping, the foot Jacobians' joint columns).
One tick later the detector measures what happened: the joint accelerations
q̈_k = (v_{k+1} − v_k) / dt (finite difference of the measured velocities) and the foot
contact forces f_k (the foot force sensors, `RobotState.foot_force`), and forms

    r = M_j q̈_k + h_j − J_jᵀ f_k − τ_k,

the torque the joints got beyond the command. A healthy joint has r ≈ 0 (model error,
the foot force acting at the sphere centre instead of the contact point, contacts other than
the feet); a motor that gives only c × its command has r = (c − 1) τ, so its applied fraction
ĉ = 1 + r / τ is measured directly. A joint is declared failed after `persist` consecutive
ticks with |r| > `r_min` and ĉ < `max_capacity`. The residual assumes that only the feet
touch the ground and that no joint limit acts: ticks with another contact (a shin on a stair
edge, a fall) are skipped, and so is a joint within `limit_margin` of a position limit.

Latency: the residual of tick k is known at tick k + 1, so the detection comes `persist` + 1
ticks after the first tick with a large residual (12 ms with the defaults at dt = 2 ms), and
that first tick is the first one after the fault where the command is larger than `r_min`
(a swing leg's calf may command less for a while).

Fault-free trials (raibert and quadsdk, trot at 0.5 m/s on flat / rough 0.6 / stairs 0.6):
|r| stayed below 1.1 N m on every joint, so `r_min` = 3 N m leaves a factor 3. The detector
reads the stack's numbers and never changes them: it is pure observation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from sim.robot import JOINT_KINDS, LEGS


@dataclass(frozen=True)
class DetectorConfig:
    """Thresholds of the torque-residual detector."""

    r_min: float = 3.0
    """Residual magnitude that counts as a fault tick [N m]."""
    max_capacity: float = 0.5
    """Largest applied fraction of the command ĉ that counts as a fault tick."""
    persist: int = 5
    """Consecutive fault ticks before the detection."""
    lock_spread: float = 0.1
    """A failed joint whose applied fraction ĉ changed by more than this over the run is
    reported as locked: a brake's torque grows with its deflection, so ĉ rises tick by tick
    (calf lock, standing: 0.12 → 0.39 over 4 ticks), while a lost or weak motor's stays put
    (0.005, 0.305)."""
    limit_margin: float = 0.05
    """A joint this close to a position limit is skipped: the limit's torque is not in the
    model [rad]."""


@dataclass(frozen=True, slots=True)
class DetectedFault:
    """A joint the detector has declared failed."""

    joint: int
    """Canonical joint index (leg-major, hip/thigh/calf)."""
    onset: float
    """Time of the first tick of the run of fault ticks [s] (the tick the torque was
    commanded)."""
    time: float
    """Time the detection was made [s]."""
    capacity: float
    """Measured applied fraction of the command, median over the run (0: lost)."""
    locked: bool = False
    """The joint did not move during the run (a brake, not a lost motor)."""

    @property
    def leg(self) -> int:
        """Canonical leg index (sim.robot.LEGS)."""
        return self.joint // 3

    @property
    def kind(self) -> str:
        """Joint kind (hip, thigh, calf)."""
        return JOINT_KINDS[self.joint % 3]

    def describe(self) -> str:
        if self.locked:
            return f"{LEGS[self.leg]} {self.kind}: locked, detected at {self.time:.3f} s"
        return (
            f"{LEGS[self.leg]} {self.kind}: {self.capacity:.0%} of the command applied, "
            f"detected at {self.time:.3f} s (onset {self.onset:.3f} s)"
        )


class ActuatorFaultDetector:
    """Torque-residual detector; `record` after each command, `observe` on the next state."""

    def __init__(
        self,
        dt: float,
        cfg: DetectorConfig = DetectorConfig(),
        q_limits: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """dt: control period [s]; q_limits: lower and upper joint limits (12,) [rad]."""
        self.dt = float(dt)
        self.cfg = cfg
        lo, hi = q_limits if q_limits is not None else (np.full(12, -np.inf), np.full(12, np.inf))
        self._q_lo = np.asarray(lo, dtype=float) + cfg.limit_margin
        self._q_hi = np.asarray(hi, dtype=float) - cfg.limit_margin
        self._free = np.ones(12, dtype=bool)
        self._Mj = np.zeros((12, 18))
        self._hj = np.zeros(12)
        self._JjT = np.zeros((12, 12))
        self._v = np.zeros(18)
        self._tau = np.zeros(12)
        self._t = 0.0
        self._have = False
        self._feet_only = True
        self._run = np.zeros(12, dtype=int)
        self._running = False
        """Some joint is in a run of fault ticks (`_run.any()`, kept as a bool)."""
        self._run_start = np.zeros(12)
        self._caps: list[list[float]] = [[] for _ in range(12)]

        self.residual = np.zeros(12)
        """Residual of the last observed tick (12,) [N m]."""
        self.max_abs_residual = np.zeros(12)
        """Largest |residual| seen per joint on the ticks it judges (away from its limits,
        only feet touching) [N m]: the margin to `r_min`."""
        self.detected: DetectedFault | None = None
        """The first detection (None while every joint looks healthy)."""
        self._native: Any = None

    def attach(self, front: Any) -> None:
        """Record and take the residual through a compiled WBC set-up (sim.native's Front:
        this tick's model terms are in it after its `compute`), bit for bit `_record` and
        `_residual` with numpy's products."""
        front.bind_detector(
            self._v, self._Mj, self._hj, self._JjT, self._tau, self._free, self._q_lo,
            self._q_hi, self.max_abs_residual, self.dt, self.cfg.r_min,
        )  # fmt: skip
        self._native = front

    @property
    def attached(self) -> bool:
        """Whether `attach` bound it to a compiled WBC set-up (then `record_native`)."""
        return self._native is not None

    def record_native(
        self, t: float, v: np.ndarray, tau: np.ndarray, feet_only: bool, q: np.ndarray
    ) -> None:
        """`record` with the model terms of the attached front's last `compute`."""
        self._native.record(v, tau, q)
        self.recorded(t, feet_only)

    def recorded(self, t: float, feet_only: bool) -> None:
        """Tick t's terms are in the buffers (the attached front wrote them: `record_native`,
        or the stack's compiled tick); `feet_only`: only feet touch the ground at tick t."""
        self._feet_only = feet_only
        self._t = t
        self._have = True

    def record(
        self,
        t: float,
        v: np.ndarray,
        M_joint_rows: np.ndarray,
        h_joint: np.ndarray,
        Jc: np.ndarray,
        tau: np.ndarray,
        feet_only: bool = True,
        q: np.ndarray | None = None,
    ) -> None:
        """Keep tick t's model terms and command: v (nv,) Pinocchio velocity, M's joint rows
        (12, nv), joint bias + damping (12,) [N m], the stacked foot Jacobians (12, nv), the
        commanded torques (12,) [N m]; `feet_only`: only feet touch the ground at tick t; q: the
        joint angles (12,) [rad] (joints near a limit are skipped)."""
        self._feet_only = feet_only
        self._t = t
        _record(
            v, M_joint_rows, h_joint, Jc, tau, self._q_lo if q is None else q, self._q_lo,
            self._q_hi, q is not None, self._v, self._Mj, self._hj, self._JjT, self._tau,
            self._free,
        )  # fmt: skip
        self._have = True

    def observe(
        self, v: np.ndarray, foot_force: np.ndarray, feet_only: bool = True
    ) -> DetectedFault | None:
        """Residual of the recorded tick from the state that followed it (its velocity (nv,),
        the foot forces (4, 3) [N], whether only feet touch the ground); the detection, once
        made (then it stays). A tick with a contact other than a foot at either end is
        skipped and breaks every run of fault ticks: that contact's force is not measured."""
        if not self._have or self.detected is not None:
            return self.detected
        if not (feet_only and self._feet_only):
            self._run[:] = 0
            self._running = False
            for caps in self._caps:
                caps.clear()
            return None
        if self._native is not None:
            r, any_big = self._native.residual(v, foot_force)
        else:
            qdd = (v - self._v) / self.dt
            r = np.empty(12)
            any_big = _residual(
                self._Mj.dot(qdd),
                self._hj,
                self._JjT.dot(foot_force.reshape(12)),
                self._tau,
                self._free,
                self.cfg.r_min,
                r,
                self.max_abs_residual,
            )
        self.residual[:] = r  # in place: the stack's compiled tick writes this buffer
        if not any_big and not self._running:
            return None
        cfg = self.cfg
        tau = self._tau
        big = np.abs(r) > cfg.r_min
        with np.errstate(divide="ignore", invalid="ignore"):
            cap = np.where(np.abs(tau) > 1e-9, 1.0 + r / tau, np.inf)
        bad = big & (cap < cfg.max_capacity) & self._free
        for j in range(12):
            if not bad[j]:
                self._run[j] = 0
                self._caps[j].clear()
                continue
            if self._run[j] == 0:
                self._run_start[j] = self._t
            self._run[j] += 1
            self._caps[j].append(float(cap[j]))
            if self._run[j] >= cfg.persist and self.detected is None:
                self.detected = DetectedFault(
                    joint=j,
                    onset=float(self._run_start[j]),
                    time=self._t + self.dt,
                    capacity=float(np.clip(np.median(self._caps[j]), 0.0, 1.0)),
                    locked=bool(np.ptp(self._caps[j]) > cfg.lock_spread),
                )
        self._running = bool(self._run.any())
        return self.detected


@njit(cache=True, nogil=True)
def _residual(Mq, hj, Jf, tau, free, r_min, r, max_abs):  # pragma: no cover - compiled
    """r = M_j q̈ + h_j − J_jᵀ f − τ from the two products (the numpy expression's operations
    in its order), the running max of |r| on the free joints (np.maximum's NaN rule) and
    whether any |r| exceeds r_min, in one compiled pass."""
    big = False
    for k in range(12):
        rk = Mq[k] + hj[k] - Jf[k] - tau[k]
        r[k] = rk
        a = abs(rk)
        m = a * (1.0 if free[k] else 0.0)
        cur = max_abs[k]
        if cur == cur and (m != m or m > cur):
            max_abs[k] = m
        if a > r_min:
            big = True
    return big


@njit(cache=True, nogil=True)
def _record(
    v, M_rows, h_joint, Jc, tau, q, q_lo, q_hi, judge_limits, v_, Mj, hj, JjT, tau_, free
):  # pragma: no cover - compiled
    """`ActuatorFaultDetector.record`'s copies in one compiled pass: v, M's joint rows, the
    joint bias, the feet's joint-column Jacobian transposed, τ; with `judge_limits`, which
    joints are away from their limits (lo < q < hi)."""
    for c in range(v.shape[0]):
        v_[c] = v[c]
    for r in range(12):
        for c in range(M_rows.shape[1]):
            Mj[r, c] = M_rows[r, c]
        hj[r] = h_joint[r]
        tau_[r] = tau[r]
        for c in range(12):
            JjT[r, c] = Jc[c, 6 + r]
        if judge_limits:
            free[r] = q[r] > q_lo[r] and q[r] < q_hi[r]
