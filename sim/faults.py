"""Fault and disturbance scenarios of a trial: actuator failures, pushes, a low-friction patch.

A scenario (registry `FAULTS`) is a frozen dataclass of ranges; `draw` turns it into one event
with concrete values from the trial's generator for that fault (bench passes
`spec.rng("faults.NAME")`), so every planner meets exactly the same event at the same time, and
adding a second fault to a trial does not change the draw of the first. A `FaultInjector`
holds a trial's events and applies them tick by tick; the controllers are not told.

Actuator modes (one joint of one leg, from the fault time on):

- ``zero``: the motor gives no torque (its ctrl is 0).
- ``weak``: the motor gives `scale` × its command (the command clipped to the torque limit
  first): a motor that keeps only a fraction of its torque.
- ``lock``: the joint is braked at its angle at the fault time by a stiff joint spring
  (`LOCK_STIFFNESS`) and damping (`LOCK_DAMPING`) written into the model as MuJoCo passive
  forces, so the brake, like a mechanical lock, is not bounded by the motor's torque limit;
  the motor gives no torque. (Damping alone would let the joint creep under load; MuJoCo's
  Euler integrator treats joint damping implicitly, so the high damping is stable at 2 ms.)

A push is a constant horizontal force on the base for a whole number of ticks; its impulse is
F × (ticks × dt). Ice is a strip of low friction across the course ahead of the start, from
the start of the trial; its onset is the first tick a foot in contact stands on it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.exceptions import ConfigError
from sim.robot import JOINT_KINDS, LEGS
from sim.world import FrictionPatch

if TYPE_CHECKING:
    from sim.state import RobotState
    from sim.world import World

MODES = ("zero", "weak", "lock")
WEAK_SCALE = 0.3
"""Fraction of its torque a weak motor keeps."""
LOCK_STIFFNESS = 1000.0
"""Joint spring of a locked joint [N m/rad]."""
LOCK_DAMPING = 8.0
"""Joint damping of a locked joint [N m s/rad] (about critical with the spring)."""
_EPS = 1e-9


@dataclass(frozen=True)
class Course:
    """Where a trial runs: what scenarios that place things on the ground need."""

    start: tuple[float, float]
    """Start position of the base (x, y) [m]; the course runs along +x."""
    extent: tuple[float, float, float, float]
    """Terrain (xmin, xmax, ymin, ymax) [m]."""


# -- events: one drawn fault with concrete values ---------------------------------------------
@dataclass(frozen=True)
class JointFault:
    """One joint's actuator fails at `time`."""

    name: str
    leg: str
    """One of sim.robot.LEGS."""
    joint: str
    """One of sim.robot.JOINT_KINDS (hip, thigh, calf)."""
    mode: str
    """One of MODES."""
    time: float
    """Fault time [s]."""
    scale: float = 0.0
    """Fraction of the torque kept (mode weak)."""

    @property
    def index(self) -> int:
        """Canonical joint index (leg-major, hip/thigh/calf)."""
        return LEGS.index(self.leg) * 3 + JOINT_KINDS.index(self.joint)

    def describe(self) -> str:
        what = {
            "zero": "zero torque",
            "weak": f"{self.scale:.0%} torque",
            "lock": "locked",
        }[self.mode]
        return f"{self.name}: {self.leg} {self.joint} {what} at {self.time:.2f} s"


@dataclass(frozen=True)
class Push:
    """A horizontal force on the base from `time` for `duration`."""

    name: str
    force: tuple[float, float, float]
    """World frame [N]."""
    time: float
    """Start [s]."""
    duration: float
    """[s]; applied for round(duration / dt) ticks (at least one)."""

    def ticks(self, dt: float) -> int:
        return max(1, int(round(self.duration / dt)))

    def impulse(self, dt: float) -> np.ndarray:
        """F × applied time [N s]."""
        return np.asarray(self.force) * self.ticks(dt) * dt

    def describe(self, dt: float = 0.002) -> str:
        fx, fy, _ = self.force
        mag = math.hypot(fx, fy)
        heading = math.degrees(math.atan2(fy, fx)) % 360.0
        applied = self.ticks(dt) * dt
        return (
            f"{self.name}: {mag:.0f} N toward {heading:.0f} deg for {applied:.3f} s "
            f"({mag * applied:.1f} N s) at {self.time:.2f} s"
        )


@dataclass(frozen=True)
class Ice:
    """A low-friction patch on the ground, there from the start."""

    name: str
    patch: FrictionPatch

    def describe(self) -> str:
        p = self.patch
        return f"{self.name}: mu {p.mu:g} on x in [{p.xmin:.2f}, {p.xmax:.2f}] m"


FaultEvent = JointFault | Push | Ice


# -- scenarios: ranges to draw an event from --------------------------------------------------
def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


@dataclass(frozen=True)
class ActuatorScenario:
    """A random leg's `joint` fails (`mode`) at a random time."""

    joint: str
    mode: str
    scale: float = 0.0
    """Fraction of the torque kept (mode weak)."""
    time: tuple[float, float] = (4.0, 8.0)
    """Fault time range [s]."""
    legs: tuple[str, ...] = LEGS
    """Legs to draw from."""

    def draw(self, name: str, rng: np.random.Generator, course: Course) -> JointFault:
        leg = self.legs[int(rng.integers(len(self.legs)))]
        return JointFault(name, leg, self.joint, self.mode, _uniform(rng, self.time), self.scale)


@dataclass(frozen=True)
class PushScenario:
    """A horizontal push of random magnitude, direction, duration and time on the base."""

    force: tuple[float, float] = (60.0, 120.0)
    """Magnitude range [N]."""
    duration: tuple[float, float] = (0.1, 0.2)
    """[s]."""
    time: tuple[float, float] = (3.0, 10.0)
    """Start range [s]."""

    def draw(self, name: str, rng: np.random.Generator, course: Course) -> Push:
        mag = _uniform(rng, self.force)
        heading = _uniform(rng, (0.0, 2.0 * math.pi))
        duration = _uniform(rng, self.duration)
        time = _uniform(rng, self.time)
        force = (mag * math.cos(heading), mag * math.sin(heading), 0.0)
        return Push(name, force, time, duration)


@dataclass(frozen=True)
class IceScenario:
    """A strip of low friction across the whole course ahead of the start."""

    mu: float = 0.1
    """Sliding friction on the patch."""
    length: tuple[float, float] = (1.0, 2.0)
    """Patch length along the course [m]."""
    ahead: tuple[float, float] = (1.5, 3.0)
    """Distance from the start to the near edge of the patch [m]."""

    def draw(self, name: str, rng: np.random.Generator, course: Course) -> Ice:
        x0 = course.start[0] + _uniform(rng, self.ahead)
        length = _uniform(rng, self.length)
        _, _, ymin, ymax = course.extent
        return Ice(name, FrictionPatch(x0, x0 + length, ymin, ymax, self.mu))


Scenario = ActuatorScenario | PushScenario | IceScenario

FAULTS: dict[str, Scenario] = {
    **{f"{j}_loss": ActuatorScenario(j, "zero") for j in JOINT_KINDS},
    **{f"{j}_weak": ActuatorScenario(j, "weak", WEAK_SCALE) for j in JOINT_KINDS},
    **{f"{j}_lock": ActuatorScenario(j, "lock") for j in JOINT_KINDS},
    "push": PushScenario(),
    "ice": IceScenario(),
}
"""Named fault scenarios: {hip,thigh,calf}_{loss,weak,lock} (a random leg at t in [4, 8] s),
push (60-120 N for 0.1-0.2 s in a random horizontal direction at t in [3, 10] s), ice
(friction 0.1 on a 1-2 m strip 1.5-3 m ahead of the start)."""


def check_fault_names(names: Sequence[str]) -> tuple[str, ...]:
    """`names` as a tuple; ConfigError (listing the valid names) on an unknown or repeated one."""
    for n in names:
        if n not in FAULTS:
            raise ConfigError(f"unknown fault {n!r}; valid faults: {', '.join(FAULTS)}")
    if len(set(names)) != len(names):
        raise ConfigError(f"faults listed twice: {', '.join(names)}")
    return tuple(names)


def draw_faults(
    names: Sequence[str],
    rng_for: Callable[[str], np.random.Generator],
    course: Course,
) -> tuple[FaultEvent, ...]:
    """One event per name; `rng_for(stream)` gives the trial's generator of a named stream
    (fault NAME draws from stream "faults.NAME")."""
    return tuple(
        FAULTS[n].draw(n, rng_for(f"faults.{n}"), course) for n in check_fault_names(names)
    )


# -- applying them ----------------------------------------------------------------------------
class FaultInjector:
    """Applies a trial's fault events to the world and the joint torques, tick by tick."""

    def __init__(
        self,
        events: Sequence[FaultEvent] = (),
        dt: float = 0.002,
        disturbances: Sequence[Push] = (),
    ) -> None:
        self.faults = tuple(events)
        """The trial's fault events (what the fault columns of its row describe)."""
        self.disturbances = tuple(disturbances)
        """The terrain family's pushes (sim.disturbances): applied like faults, not counted
        as faults. A push that starts while another is on replaces it."""
        self.events = self.faults + self.disturbances
        self.dt = float(dt)
        self.onsets: dict[str, float] = {}
        """Fault name -> time it took effect [s], for the faults that did."""
        self._joints: list[JointFault] = []
        self._push: tuple[Push, int] | None = None
        self._ice = [e for e in self.events if isinstance(e, Ice)]
        self._capacity = np.ones(12)
        self._fault_names = frozenset(e.name for e in self.faults)

    @property
    def fault_onset(self) -> float | None:
        """Onset of the first fault event that took effect [s]; None while none has (the
        disturbances do not count): the row's fault_time_s."""
        times = [t for k, t in self.onsets.items() if k in self._fault_names]
        return min(times) if times else None

    @property
    def response_onset(self) -> float | None:
        """Onset of the first actuator fault that took effect when the trial has one (a push
        before it does not count: the detector and the three-legged mode answer the motor),
        else of the first fault [s]; None while that has not happened. The per-trial fault
        columns (bench.fault_metrics, bench.stability) are measured from it."""
        joints = [e.name for e in self.faults if isinstance(e, JointFault)]
        if not joints:
            return self.fault_onset
        times = [self.onsets[n] for n in joints if n in self.onsets]
        return min(times) if times else None

    @classmethod
    def for_trial(
        cls,
        names: Sequence[str],
        rng_for: Callable[[str], np.random.Generator],
        course: Course,
        dt: float,
        disturbances: Sequence[Push] = (),
    ) -> FaultInjector:
        return cls(draw_faults(names, rng_for, course), dt, disturbances)

    def start(self, world: World) -> None:
        """Put the static scenarios (ice) into the world; call once after reset."""
        for ice in self._ice:
            world.set_friction_patch(ice.patch)

    def quiet_until(self) -> float:
        """The time [s] before which `apply` returns the torques as they are and changes
        nothing (no joint fault engaged, no push being applied, no friction patch waiting for
        a foot, the events still to come later); -inf where it acts now."""
        if self._joints or self._push is not None:
            return -math.inf
        until = math.inf
        for ev in self.events:
            if ev.name in self.onsets:
                continue
            if isinstance(ev, Ice):
                return -math.inf
            until = min(until, ev.time - _EPS)
        return until

    def apply(self, world: World, state: RobotState, tau: np.ndarray) -> np.ndarray:
        """The torques (12, canonical) actually applied this tick; sets / clears pushes."""
        if not self.events:
            return tau
        t = state.t
        for ev in self.events:
            if ev.name in self.onsets:
                continue
            if isinstance(ev, Ice):
                if self._on_patch(ev.patch, state):
                    self.onsets[ev.name] = t
            elif t >= ev.time - _EPS:
                self.onsets[ev.name] = t
                if isinstance(ev, JointFault):
                    self._engage(world, ev)
                else:
                    world.apply_base_force(np.asarray(ev.force, dtype=float))
                    self._push = (ev, ev.ticks(self.dt))
        if self._push is not None:
            ev, left = self._push
            if left == 0:
                world.apply_base_force(np.zeros(3))
                self._push = None
            else:
                self._push = (ev, left - 1)
        if not self._joints:
            return tau
        out = np.array(tau, dtype=float)
        limit = world.index.ctrl_limit
        for f in self._joints:
            j = f.index
            if f.mode == "weak":
                out[j] = f.scale * float(np.clip(out[j], -limit[j], limit[j]))
            else:
                out[j] = 0.0
        return out

    def _engage(self, world: World, f: JointFault) -> None:
        self._joints.append(f)
        j = f.index
        self._capacity[j] = {"zero": 0.0, "weak": f.scale, "lock": math.inf}[f.mode]
        if f.mode == "lock":
            m, d = world.model, world.data
            dof, qadr = int(world.index.dof[j]), int(world.index.qpos[j])
            m.jnt_stiffness[m.dof_jntid[dof]] = LOCK_STIFFNESS
            m.qpos_spring[qadr] = d.qpos[qadr]
            m.dof_damping[dof] = LOCK_DAMPING

    @staticmethod
    def _on_patch(patch: FrictionPatch, state: RobotState) -> bool:
        feet = state.foot_pos
        inside = patch.contains(feet[:, 0], feet[:, 1])
        return bool(np.any(inside & state.foot_contact))

    def capacity(self) -> np.ndarray:
        """Torque each joint can give now, as a multiple of its limit (12,): 1 healthy, 0 lost,
        `scale` weak, inf locked (the brake holds any torque)."""
        return self._capacity.copy()

    def friction_at(self, x: np.ndarray, y: np.ndarray, default: float) -> np.ndarray:
        """Sliding friction of the ground at (x, y) [m]."""
        mu = np.full(np.shape(x), float(default))
        for ice in self._ice:
            mu = np.where(ice.patch.contains(x, y), ice.patch.mu, mu)
        return mu

    def describe(self, events: Sequence[FaultEvent] | None = None) -> str:
        """The fault events (or ``events``), '; '-joined."""
        parts = [
            e.describe(self.dt) if isinstance(e, Push) else e.describe()
            for e in (self.faults if events is None else events)
        ]
        return "; ".join(parts)

    def summary(self, t_end: float, success: bool) -> dict[str, Any]:
        """Row columns: what was drawn, when it took effect, and how long the robot lasted
        (faults only), and the disturbances that took effect."""
        onsets = {k: t for k, t in self.onsets.items() if k in self._fault_names}
        first = self.fault_onset
        last_name = max(onsets, key=onsets.__getitem__) if onsets else None
        after = None
        if not success and last_name is not None:
            after = float(t_end - onsets[last_name])
        pushed = [e for e in self.disturbances if e.name in self.onsets]
        return {
            "disturbance_desc": self.describe(pushed) or None,
            "fault_desc": self.describe() or None,
            "fault_time_s": first,
            "faults_occurred": len(onsets),
            "fault_last": last_name,
            "time_to_failure_after_fault_s": after,
        }


__all__ = [
    "FAULTS",
    "LOCK_DAMPING",
    "LOCK_STIFFNESS",
    "MODES",
    "WEAK_SCALE",
    "ActuatorScenario",
    "Course",
    "FaultEvent",
    "FaultInjector",
    "Ice",
    "IceScenario",
    "JointFault",
    "Push",
    "PushScenario",
    "check_fault_names",
    "draw_faults",
]
