"""The fixed low level: gait + convex MPC + swing trajectories + QP whole-body control.

Each simulation tick `LocomotionStack.step(state, footholds, command)` returns joint torques.
The MPC runs every `mpc_every` ticks over one gait cycle with the planner's footholds as the
lever arms of future stance phases; the WBC runs every tick.

Fallback chain (each fallback tick counted in `counters`):
- MPC failure: keep following the last good force plan for up to `mpc_hold` MPC periods,
  then split m·g evenly over the stance feet ("mpc_static").
- WBC failure: hold the last good torques for `hold_ticks` ticks ("hold_torque"), then joint
  damping ("damping") until the WBC solves again.
Torques are always finite and inside the actuator limits.

Fault mode: a torque-residual detector (controllers.fault_detect) watches every tick and only
reads. Once it declares a calf failed, `step` runs `_step_three_legs` for good: the
three-legged recovery of controllers.three_leg (a peg leg when standing, a capture step when
walking), then the three-legged walk of controllers.three_leg_gait when the command asks for
motion. In a fault-free trial none of that code runs and the torques are bit for bit those of
the nominal path.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from controllers.fault_detect import ActuatorFaultDetector, DetectedFault, DetectorConfig
from controllers.gait import Gait, make_gait
from controllers.mpc import ConvexMPC, MPCConfig, MPCSolution
from controllers.reference import BodyReference, BodyTarget, ReferenceConfig
from controllers.swing import SwingConfig, swing_targets
from controllers.three_leg import HeightMap, ThreeLegConfig, ThreeLegStance, flattest_spot
from controllers.three_leg_gait import ThreeLegGait, TripodGaitConfig
from controllers.wbc import WBCConfig, WBCReference, WholeBodyController
from sim import native
from sim.robot import PinRobot, body_inertia, hip_positions_body
from sim.state import Command, RobotState, rpy_to_rot

GRAVITY = 9.81


@dataclass(frozen=True)
class StackConfig:
    """Low-level controller configuration."""

    gait: str = "trot"
    """Gait name (controllers.gait.GAITS)."""
    stand_time: float = 0.3
    """Four-foot stand before the gait starts [s]."""
    mpc: MPCConfig = field(default_factory=MPCConfig)
    mpc_every: int = 15
    """Simulation ticks between MPC solves (15 x 2 ms = 30 ms = MPC dt)."""
    wbc: WBCConfig = field(default_factory=WBCConfig)
    swing: SwingConfig = field(default_factory=SwingConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    hold_ticks: int = 5
    """WBC failures bridged by holding the last torques."""
    mpc_hold: int = 3
    """MPC failures bridged by the last force plan."""
    damping_kd: float = 2.0
    """Joint damping of the last fallback [N m s / rad]."""
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    """Actuator fault detector (controllers.fault_detect)."""
    three_leg: ThreeLegConfig = field(default_factory=ThreeLegConfig)
    """Three-legged mode after a calf failure (controllers.three_leg)."""
    three_leg_gait: TripodGaitConfig = field(default_factory=TripodGaitConfig)
    """Three-legged walk (controllers.three_leg_gait)."""
    native: bool = True
    """The body reference, and with a compiled WBC (WBCConfig.native) the nominal tick's
    whole-body part (swing references, compute, clamped torques) and the fault detector's
    arithmetic, in compiled calls (sim.native, bit for bit the Python) when built."""


@dataclass(frozen=True, slots=True)
class GaitTiming:
    """Gait timing the planners see."""

    contact: np.ndarray
    time_to_touchdown: np.ndarray
    stance_time: float
    swing_time: float


@dataclass
class StackCounters:
    """Per-trial solver statistics of the stack."""

    mpc_solves: int = 0
    mpc_fail: int = 0
    wbc_fail: int = 0
    fallback_ticks: int = 0
    mpc_ms: list[float] = field(default_factory=list)
    wbc_us: list[float] = field(default_factory=list)
    fault_detected_t: float | None = None
    """Time the three-legged mode started [s] (None: never)."""


class LocomotionStack:
    """Gait + MPC + swing + WBC for one robot on one terrain."""

    def __init__(self, robot: PinRobot, dt: float, cfg: StackConfig = StackConfig()) -> None:
        self.robot = robot
        self.cfg = cfg
        self.dt = dt
        self.gait: Gait = make_gait(cfg.gait)
        self.stand: Gait = make_gait("stand")
        inertia, _ = body_inertia(robot)
        self.mass = robot.mass
        self.mpc = ConvexMPC(cfg.mpc, self.mass, inertia)
        self.wbc = WholeBodyController(robot, cfg.wbc)
        self.reference = BodyReference(cfg.reference, native=cfg.native)
        self._native = native.module() if cfg.native else None
        self.hips_body = hip_positions_body(robot)
        self.hips_body[:, 2] = 0.0
        self.foot_radius = robot.desc.foot_radius
        self.tau_max = robot.torque_limits()
        self._neg_tau_max = -self.tau_max
        self.counters = StackCounters()
        self.terrain: HeightMap | None = None
        """The terrain map the planners see (set by the episode): only the capture step of a
        three-legged recovery reads it."""
        self._tick = 0
        self._liftoff = np.zeros((4, 3))
        self._prev_contact = np.ones(4, dtype=bool)
        self._plan: MPCSolution | None = None
        self._plan_tick = 0
        self._mpc_bad = 0
        self._last_tau = np.zeros(12)
        self._wbc_bad = 0
        self._zero3 = np.zeros(3)
        self._zero43 = np.zeros((4, 3))
        qi = np.asarray(robot.q_idx)
        q_limits = (robot.model.lowerPositionLimit[qi], robot.model.upperPositionLimit[qi])
        self.detector = ActuatorFaultDetector(dt, cfg.detector, q_limits)
        front = self.wbc._front if cfg.native else None
        if front is not None and self.wbc._native_solve:
            self.detector.attach(front)
        self._fast: Any = None
        """The compiled nominal tick (sim.native's NominalTick; on an MPC tick around the
        solve), with the compiled WBC tick and detector; None: every tick takes the Python
        path."""
        ref_native = self.reference._native
        if self.detector.attached and ref_native is not None and self._native is not None:
            self._fast = self._native.NominalTick(
                self, front, ref_native, self.counters.wbc_us, self._liftoff,
                self._prev_contact, self.detector.residual,
            )  # fmt: skip
        self.three: ThreeLegStance | None = None
        """The three-legged stance, once a calf failure has been detected."""
        self._capacity = np.ones(12)
        self._yaw3 = 0.0
        self._phase3 = ""
        self._footholds = np.zeros((4, 3))
        self._walk3: ThreeLegGait | None = None

    @property
    def failing_ticks(self) -> int:
        """Consecutive ticks the WBC has failed (0 when the last tick solved)."""
        return self._wbc_bad

    # -- gait --------------------------------------------------------------------------------
    def _gait_at(self, t: float) -> tuple[Gait, float]:
        if t < self.cfg.stand_time:
            return self.stand, t
        return self.gait, t - self.cfg.stand_time

    def timing(self, t: float) -> GaitTiming:
        """Scheduled contact and time to next touchdown at time `t` [s] (the three-legged
        walk's, once it walks)."""
        if self._walk3 is not None:
            contact, ttd = self._walk3.timing(t)
            return GaitTiming(
                contact, ttd, self._walk3.stance_time, self.cfg.three_leg_gait.swing_time
            )
        if self._fast is not None:  # the same arithmetic, compiled
            contact, ttd = self._fast.timing(t)
            return GaitTiming(contact, ttd, self.gait.stance_time, self.gait.swing_time)
        gait, tau = self._gait_at(t)
        ttd = gait.time_to_touchdown(tau)
        if gait is self.stand:
            ttd = np.full(4, self.cfg.stand_time - t) + self.gait.time_to_touchdown(0.0)
        return GaitTiming(
            contact=gait.contact(tau),
            time_to_touchdown=ttd,
            stance_time=self.gait.stance_time,
            swing_time=self.gait.swing_time,
        )

    @property
    def plan_hips_body(self) -> np.ndarray:
        """(4, 3) nominal foot points around the base the planners are shown: under the hips,
        or, on the three-legged walk, where its feet stand around the base."""
        return self.hips_body if self._walk3 is None else self._walk3.hips_body

    def plan_command(self, command: Command) -> Command:
        """The command the stack follows, as the planners are shown it: `command`, or on the
        three-legged walk its forward speed alone, reduced to what three legs walk."""
        if self._walk3 is None:
            return command
        return Command(self._walk3.speed, 0.0, 0.0)

    def _contact_table(self, t: float, n: int, dt: float) -> np.ndarray:
        """Scheduled contact (n, 4) at t + k dt, k = 0..n-1: the stand's before stand_time,
        the gait's after (Gait.contact's arithmetic, element by element)."""
        times = t + dt * np.arange(n)
        stand, gait = self.stand, self.gait
        walking = ~(times < self.cfg.stand_time)
        tau = np.where(walking, times - self.cfg.stand_time, times)[:, None]
        period = np.where(walking, gait.period, stand.period)[:, None]
        offsets = np.where(walking[:, None], gait._offsets, stand._offsets)
        duty = np.where(walking, gait.duty, stand.duty)[:, None]
        return np.mod(tau / period + offsets, 1.0) < duty

    # -- control -----------------------------------------------------------------------------
    def step(self, state: RobotState, footholds: np.ndarray, command: Command) -> np.ndarray:
        """Joint torques (12, canonical order) [N m] for this tick.

        The fault detector watches every tick (it only reads); once it declares a calf failed
        the stack switches to its three-legged mode (`_step_three_legs`) for good. In the
        nominal mode the compiled tick (`_fast`) does the tick; a tick the fault detector
        judges (a contact other than a foot at either end, a run of fault ticks, a large
        residual) is judged here, and unless it finds a fault the compiled tick does the rest."""
        compiled = self._compiled()
        if compiled:
            tau = self._fast_step(state, footholds, command, self.detector._have)
            if tau is not None:
                return tau
        return self._judged(state, footholds, command)

    def _judged(self, state: RobotState, footholds: np.ndarray, command: Command) -> np.ndarray:
        """`step` from the fault detector's judgement of the tick on."""
        feet_only = not state.nonfoot_contact
        fault = self.detector.observe(state.v_pin, state.foot_force, feet_only)
        self._footholds = footholds
        if fault is not None and self.three is None and self._enter_three_legs(state, fault):
            self.counters.fault_detected_t = fault.time
        if self._compiled():  # judged, no fault: the rest of the tick compiled
            tau = self._fast_step(state, footholds, command, False)
            assert tau is not None  # without the detector's part it never defers
            return tau
        if self.three is not None:
            tau = self._step_three_legs(state, footholds, command)
        else:
            tau = self._step_nominal(state, footholds, command)
        if self.detector.attached:
            self.detector.record_native(state.t, state.v_pin, tau, feet_only, state.q)
        else:
            Mj, hj, Jc = self.wbc.joint_terms(state.v_pin)
            self.detector.record(state.t, state.v_pin, Mj, hj, Jc, tau, feet_only, state.q)
        return tau

    def _compiled(self) -> bool:
        """Whether the compiled nominal tick does this tick (nominal mode, no fault, the WBC's
        own solve)."""
        return (
            self._fast is not None
            and self.three is None
            and self.detector.detected is None
            and self.wbc._override is None
        )

    def _fast_step(
        self, state: RobotState, footholds: np.ndarray, command: Command, have: bool
    ) -> np.ndarray | None:
        """The compiled nominal tick with its MPC solve when due and the bookkeeping; None
        when the fault detector judges this tick (`have`: it has a recorded tick to judge
        from; False leaves its part out)."""
        fast, det, plan = self._fast, self.detector, self._plan
        mpc_due = self._tick % self.cfg.mpc_every == 0 or plan is None
        out = fast.tick(
            state, footholds, command.vx, command.vy, command.yaw_rate, have, det._feet_only,
            det._running, mpc_due, None if plan is None else plan.forces_horizon,
            self._tick - self._plan_tick, self._mpc_bad, self.wbc._tau_max,
        )  # fmt: skip
        if out is False:
            return None
        if mpc_due:  # the MPC's inputs: solve, then the rest of the tick
            self._solve_mpc(*out)
            plan = self._plan
            out = fast.finish(
                None if plan is None else plan.forces_horizon,
                self._tick - self._plan_tick, self._mpc_bad, self.wbc._tau_max,
            )  # fmt: skip
        return self._after_fast(state, footholds, out)

    def _after_fast(
        self, state: RobotState, footholds: np.ndarray, tau: np.ndarray | None
    ) -> np.ndarray:
        """The stack's bookkeeping of a compiled nominal tick (`_fast`); `tau` None: the WBC
        failed, and the fallback's torques are recorded instead."""
        self._footholds = footholds
        if self._mpc_bad:
            self.counters.fallback_ticks += 1
        self._tick += 1
        det = self.detector
        if tau is None:
            tau = self._wbc_failed(state)
            det.record_native(state.t, state.v_pin, tau, not state.nonfoot_contact, state.q)
            return tau
        self._wbc_bad = 0
        self._last_tau = tau
        det.recorded(state.t, not state.nonfoot_contact)
        return tau

    def _step_nominal(
        self, state: RobotState, footholds: np.ndarray, command: Command
    ) -> np.ndarray:
        """The fault-free tick: gait, MPC, swing, WBC."""
        cfg = self.cfg
        t = state.t
        gait, tau_g = self._gait_at(t)
        phase = gait.phase(tau_g)
        contact = phase < gait.duty
        lifted = self._prev_contact & ~contact
        if lifted.any():
            self._liftoff[lifted] = state.foot_pos[lifted]
        self._prev_contact[:] = contact  # in place: the compiled tick holds this buffer
        if gait is self.stand and self.gait is not self.stand:
            command = Command()
        target = self.reference.update(
            self.dt, state.com, state.rpy[2], command, footholds, self.foot_radius
        )
        if self._tick % cfg.mpc_every == 0 or self._plan is None:
            self._run_mpc(state, target, footholds, t)
        forces = self._current_forces(contact)
        tick = self.wbc.native_tick if self._native is not None else None
        if tick is not None:
            sw = cfg.swing
            status, tau, seconds, _ = self._wbc_tick(
                tick,
                state.q_pin, state.v_pin, state.R, state.foot_pos, contact, forces,
                target.pos, target.vel, target.rpy, target.omega, phase, gait.duty,
                gait.swing_time, self._liftoff, footholds, float(state.pos[2]), sw.clearance,
                sw.max_apex_below_hip, self.wbc._tau_max, self.tau_max,
            )  # fmt: skip
            self.counters.wbc_us.append(seconds * 1e6)
            self._tick += 1
            if tau is not None:
                self._wbc_bad = 0
                self._last_tau = tau
                return tau
            return self._wbc_failed(state)
        ref = self._wbc_reference(state, target, contact, forces, footholds, gait, phase)
        t0 = time.perf_counter()
        out = self.wbc.compute(state.q_pin, state.v_pin, ref, state.foot_pos, state.R)
        self.counters.wbc_us.append((time.perf_counter() - t0) * 1e6)
        self._tick += 1
        if out.ok and math.isfinite(out.tau.sum()):
            self._wbc_bad = 0
            tau = np.minimum(np.maximum(out.tau, self._neg_tau_max), self.tau_max)
            self._last_tau = tau
            return tau
        return self._wbc_failed(state)

    @staticmethod
    def _wbc_tick(tick: Any, *args: Any) -> tuple[str, np.ndarray | None, float, float]:
        """The compiled WBC tick (WholeBodyController.native_tick) on `args`; a method of its
        own so that bench.perf can clock it."""
        return tick(*args)

    def _wbc_failed(self, state: RobotState) -> np.ndarray:
        """A nominal tick whose WBC failed: its count, then the fallback torques."""
        cfg = self.cfg
        self.counters.wbc_fail += 1
        self.counters.fallback_ticks += 1
        self._wbc_bad += 1
        if self._wbc_bad <= cfg.hold_ticks:
            return self._last_tau.copy()
        return np.clip(-cfg.damping_kd * state.dq, -self.tau_max, self.tau_max)

    def _run_mpc(
        self, state: RobotState, target: BodyTarget, footholds: np.ndarray, t: float
    ) -> None:
        mcfg = self.cfg.mpc
        n, dt = mcfg.horizon, mcfg.dt
        x0 = np.concatenate([state.rpy, state.com, state.omega, state.vel, [-GRAVITY]])
        x_ref = target.horizon(n, dt)
        contact = self._contact_table(t, n, dt)
        # Lever arms: a foot in stance now keeps its position until it lifts off; after that
        # (and for a foot in swing now) it stands on its planned foothold.
        lifts = np.zeros((n, 4), dtype=bool)
        lifts[1:] = contact[:-1] & ~contact[1:]
        planned = np.logical_or.accumulate(lifts, axis=0) | ~contact[0]
        feet = np.where(planned[:, :, None], footholds, state.foot_pos)
        self._solve_mpc(x0, x_ref, feet, contact)

    def _solve_mpc(
        self, x0: np.ndarray, x_ref: np.ndarray, feet: np.ndarray, contact: np.ndarray
    ) -> None:
        """Solve the MPC; keep the plan if it is finite, else count the failure."""
        t0 = time.perf_counter()
        sol = self.mpc.solve(x0, x_ref, feet, contact)
        self.counters.mpc_ms.append((time.perf_counter() - t0) * 1e3)
        self.counters.mpc_solves += 1
        if sol.ok and np.all(np.isfinite(sol.forces_horizon)):
            self._plan = sol
            self._plan_tick = self._tick
            self._mpc_bad = 0
        else:
            self.counters.mpc_fail += 1
            self._mpc_bad += 1

    def _current_forces(self, contact: np.ndarray) -> np.ndarray:
        """MPC forces for this tick (the plan's step that covers now), or a fallback."""
        if self._mpc_bad:
            self.counters.fallback_ticks += 1
        if self._plan is None or self._mpc_bad > self.cfg.mpc_hold:
            static = np.zeros((4, 3))  # "mpc_static": m g over the stance feet
            n_st = int(contact.sum())
            if n_st:
                static[contact, 2] = self.mass * GRAVITY / n_st
            return static
        k = min((self._tick - self._plan_tick) // self.cfg.mpc_every, self.cfg.mpc.horizon - 1)
        return self._plan.forces_horizon[k] * contact[:, None]

    def _wbc_reference(
        self,
        state: RobotState,
        target: BodyTarget,
        contact: np.ndarray,
        forces: np.ndarray,
        footholds: np.ndarray,
        gait: Gait,
        phase: np.ndarray,
    ) -> WBCReference:
        # Swing references for all four legs (stance legs' rows are ignored by the WBC).
        nat = self._native
        if contact.all():
            pos = vel = acc = self._zero43
        elif nat is not None:
            sw = self.cfg.swing
            pos, vel, acc = nat.swing(
                phase, gait.duty, gait.swing_time, self._liftoff, footholds,
                float(state.pos[2]), sw.clearance, sw.max_apex_below_hip,
            )  # fmt: skip
        else:
            pos, vel, acc = swing_targets(
                phase, gait.duty, gait.swing_time, self._liftoff, footholds, state.pos[2],
                self.cfg.swing,
            )  # fmt: skip
        return WBCReference(
            com_pos=target.pos,
            com_vel=target.vel,
            com_acc=self._zero3,
            R=rpy_to_rot(target.rpy) if nat is None else nat.rpy_to_rot(target.rpy),
            omega=target.omega,
            ang_acc=self._zero3,
            stance=contact,
            forces=forces,
            foot_pos=pos,
            foot_vel=vel,
            foot_acc=acc,
        )

    # -- three-legged mode (only after a detected calf failure) ------------------------------
    def _enter_three_legs(self, state: RobotState, fault: DetectedFault) -> bool:
        """Start the three-legged stance for a failed calf, or a failed thigh or lost hip
        while walking (the capture step; the peg needs hip and thigh); False otherwise, and for
        a locked joint (the stack then goes on as before: the detection is only reported)."""
        capture = self._capture_foothold(state, fault.leg)
        # a weak hip (30 %) trotted on on four legs (10/10 survived, detected): only a lost one
        lost_hip = fault.kind == "hip" and fault.capacity <= 0.15
        other_ok = (fault.kind == "thigh" or lost_hip) and capture is not None
        if fault.locked or not (fault.kind == "calf" or other_ok):
            return False
        self.three = ThreeLegStance(
            self.cfg.three_leg,
            fault,
            state.t,
            state.com,
            state.foot_pos,
            self.foot_radius,
            contact=state.foot_contact,
            footholds=self._footholds,
            capture=capture,
        )
        cap = np.ones(12)
        cap[fault.joint] = fault.capacity if fault.capacity > 0.15 else 0.0
        self.wbc.set_capacity(cap)
        self._capacity = cap
        self._yaw3 = float(state.rpy[2])
        self._phase3 = ""
        return True

    def _capture_foothold(self, state: RobotState, leg: int) -> np.ndarray | None:
        """Capture step of the failed leg's partner when the robot walks: on the body's
        midline beyond the partner's hip, led by the COM velocity (None when standing: the
        peg strategy)."""
        if self.gait is self.stand:
            return None
        c = self.cfg.three_leg
        partner = leg ^ 1
        hip_x = float(self.hips_body[partner, 0])
        x = hip_x + math.copysign(c.capture_lead, hip_x)
        y = c.capture_side * float(self.hips_body[partner, 1])
        yaw = float(state.rpy[2])
        cy, sy = math.cos(yaw), math.sin(yaw)
        base = state.pos[0:2] + np.array([cy * x - sy * y, sy * x + cy * y])
        xy = base + c.capture_preview * state.vel[0:2]
        if self.terrain is None:
            return np.array([xy[0], xy[1], float(self._footholds[partner, 2])])
        x, y = (float(a) for a in flattest_spot(self.terrain, xy, c.capture_search))
        return np.array([x, y, float(self.terrain.height(x, y)) + self.foot_radius])

    def _step_three_legs(
        self, state: RobotState, footholds: np.ndarray, command: Command
    ) -> np.ndarray:
        """A tick of the three-legged stance: MPC on the three healthy feet, WBC with the
        failed leg bracing (limp calf) and then lifted."""
        three = self.three
        assert three is not None
        cfg, t = self.cfg, state.t
        phase = three.update(t, state.com, state.foot_contact, state.foot_pos)
        if phase != self._phase3:
            self.wbc.set_leg_posture(three.leg_posture())
            self._phase3 = phase
            self._plan = None
        stance = three.wbc_stance()
        walk = self._walk_three(state, three, command)
        rpy = np.array([0.0, 0.0, self._yaw3])
        if walk is None:
            pos, vel = three.com_reference(t)
            foot_pos, foot_vel, foot_acc = three.landing(t)
        else:
            walk.set_plan(footholds)
            walk.update(t, state.foot_pos, state.foot_contact, state.com)
            stance = walk.contact(t, three.healthy, walk.touched)
            pos, vel = walk.com_reference(t)
            foot_pos, foot_vel, foot_acc = walk.swing(t)
        if self._tick % cfg.mpc_every == 0 or self._plan is None:
            self._run_mpc_three(state, three, rpy, walk)
        forces = self._current_forces(stance)
        ref = WBCReference(
            com_pos=pos,
            com_vel=vel,
            com_acc=self._zero3,
            R=rpy_to_rot(rpy),
            omega=self._zero3,
            ang_acc=self._zero3,
            stance=stance,
            forces=forces,
            foot_pos=foot_pos,
            foot_vel=foot_vel,
            foot_acc=foot_acc,
        )
        t0 = time.perf_counter()
        out = self.wbc.compute(state.q_pin, state.v_pin, ref, state.foot_pos, state.R)
        self.counters.wbc_us.append((time.perf_counter() - t0) * 1e6)
        self._tick += 1
        lim = self.tau_max * np.minimum(self._capacity, 1.0)
        if out.ok and math.isfinite(out.tau.sum()):
            self._wbc_bad = 0
            tau = np.clip(out.tau, -lim, lim)
            self._last_tau = tau
            return tau
        self.counters.wbc_fail += 1
        self.counters.fallback_ticks += 1
        self._wbc_bad += 1
        if self._wbc_bad <= cfg.hold_ticks:
            return self._last_tau.copy()
        return np.clip(-cfg.damping_kd * state.dq, -lim, lim)

    def _walk_three(
        self, state: RobotState, three: ThreeLegStance, command: Command
    ) -> ThreeLegGait | None:
        """The three-legged walk once the stance has settled and the command asks for motion
        (None while standing)."""
        if self._walk3 is not None:
            return self._walk3
        gcfg = self.cfg.three_leg_gait
        settled = three.phase == "stand" and state.t - three.phase_t >= gcfg.settle
        if not settled or abs(command.vx) < gcfg.min_speed:
            return None
        healthy = [i for i in range(4) if three.healthy[i]]
        partner = three.leg ^ 1
        first, second = (i for i in healthy if i != partner)
        if (first ^ three.leg) & 1 == 0:  # the leg on the side opposite the failed one first
            first, second = second, first
        order = (first, second, partner)
        com, _ = three.com_reference(state.t)
        self._walk3 = ThreeLegGait(
            gcfg, order, state.t, com, state.foot_pos, self._yaw3, command.vx, state.pos
        )
        return self._walk3

    def _run_mpc_three(
        self,
        state: RobotState,
        three: ThreeLegStance,
        rpy: np.ndarray,
        walk: ThreeLegGait | None = None,
    ) -> None:
        """MPC with the three healthy feet in stance over the whole horizon, or on the walk's
        step schedule."""
        mcfg = self.cfg.mpc
        n, dt = mcfg.horizon, mcfg.dt
        x0 = np.concatenate([state.rpy, state.com, state.omega, state.vel, [-GRAVITY]])
        x_ref = np.zeros((n, 12))
        for k in range(n):
            tk = state.t + (k + 1) * dt
            p, v = three.com_reference(tk) if walk is None else walk.com_reference(tk)
            x_ref[k, 0:3] = rpy
            x_ref[k, 3:6] = p
            x_ref[k, 9:12] = v
        if walk is None:
            contact = np.tile(three.wbc_stance(), (n, 1))
            feet = np.tile(state.foot_pos, (n, 1, 1))
        else:
            contact, feet = walk.horizon(state.t, n, dt, three.healthy, state.foot_pos)
        self._solve_mpc(x0, x_ref, feet, contact)
