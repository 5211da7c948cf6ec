"""A three-legged walk: the healthy legs step one at a time with all three down in between.

Started from a settled three-legged stance (controllers.three_leg) when the command asks for
motion. The COM reference moves at the commanded forward speed, reduced to `max_speed`
(heading fixed at the stance's yaw; lateral and yaw commands are not followed). The cycle is
three slots of `stance_time` (three feet down) + `swing_time` (one leg in the air, in `order`).
Each foot keeps its offset from the COM reference of the stance it started from: it lands at
the COM reference of its touchdown + that offset + half a cycle of travel, so on average the
feet stay where they were around the COM. During a swing two feet hold the robot; the swing is
short (a capture step of the same length recovered the robot from a lost leg mid-trot).

The footstep planner keeps planning through the same interface: the stack shows it this
walk's timing (`timing`), its feet around the base (`hips_body`) and its speed, and a
planner's foothold for a healthy leg (`set_plan`) moves that leg's next step, at most
`plan_reach` from the walk's own foothold (the guard that keeps the COM over the triangle),
and gives it the planner's height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.swing import swing_reference
from sim.exceptions import ConfigError


@dataclass(frozen=True)
class TripodGaitConfig:
    """Three-legged walk parameters."""

    max_speed: float = 0.1
    """Largest forward speed on three legs [m/s]; faster commands are reduced to it."""
    settle: float = 0.6
    """Time in the three-legged stance before the walk starts [s]."""
    stance_time: float = 0.25
    """All three feet down between two steps [s]."""
    swing_time: float = 0.14
    """One step [s]."""
    apex: float = 0.05
    """Swing apex above the higher end [m]."""
    min_speed: float = 0.02
    """Commands slower than this leave the robot standing [m/s]."""
    sway: float = 0.5
    """Before each step the COM reference moves this fraction of the way towards the line of
    the two feet that will hold the robot during the step (of ten rough-0.5 trials that fell
    without it, 4 survived with 0.3 and 6 with 0.5) [-]."""
    max_lead: float = 0.05
    """Largest planar distance of the COM reference ahead of the measured COM [m] (a robot
    that lags slows the reference instead of being pulled)."""
    reach: float = 0.03
    """The swing aims this far below its target height, so that a foot over lower ground
    still reaches it; a foot that touches in the second half of its swing is a support from
    then on [m]."""
    plan_reach: float = 0.08
    """Largest planar distance a planner's foothold moves a step from the walk's own foothold
    [m]; 0 ignores the planner (the walk's footholds alone). The guard is needed: Raibert's
    neutral-point term (T_stance / 2) v sees the sway of this walk as velocity (its footholds
    wander 4-15 cm from the walk's on flat ground). Trotting at 0.3 m/s into a lost calf, FL
    and RL, rough 0.25, validation seeds 500-509, survival to 12 s for reach 0 / 0.04 / 0.1:
    raibert 12 / 10 / 9 of 20, quadsdk 11 / 10 / 10 (no difference significant; most falls
    come in the capture step or as the base sinks on three feet, not from a foothold); on
    flat, the same seeds, every leg: raibert 40 / 40 / 40 of 40 for reach 0 / 0.04 / 0.08.
    0.08 lets a planner move a foot off an edge or a hole's rim."""

    def __post_init__(self) -> None:
        if not self.plan_reach >= 0.0:
            raise ConfigError(f"TripodGaitConfig.plan_reach must be >= 0, got {self.plan_reach}")


class ThreeLegGait:
    """The step schedule, footholds and COM reference of the three-legged walk."""

    def __init__(
        self,
        cfg: TripodGaitConfig,
        order: tuple[int, int, int],
        t0: float,
        com: np.ndarray,
        feet: np.ndarray,
        yaw: float,
        speed: float,
        base: np.ndarray | None = None,
    ) -> None:
        """order: the healthy legs in stepping order; com: COM reference at t0 (3,) [m];
        feet: foot positions (4, 3) at t0 [m]; yaw: heading [rad]; speed: commanded forward
        speed [m/s] (reduced to cfg.max_speed); base: base position at t0 (3,) [m] (the COM
        when not given)."""
        if base is None:
            base = com
        self.cfg = cfg
        self.order = order
        self.t0 = float(t0)
        self.com0 = np.array(com, dtype=float)
        v = math.copysign(min(abs(speed), cfg.max_speed), speed)
        self.vel = np.array([v * math.cos(yaw), v * math.sin(yaw), 0.0])
        self.slot = cfg.stance_time + cfg.swing_time
        self.period = 3.0 * self.slot
        self.offset = np.array(feet, dtype=float) - self.com0
        self.stance_pos = np.array(feet, dtype=float)
        """Where each foot stands (its last touchdown) [m]."""
        self.lift_off = self.stance_pos.copy()
        c, s = math.cos(yaw), math.sin(yaw)
        rel = self.stance_pos[:, 0:2] - np.asarray(base, dtype=float)[None, 0:2]
        self.hips_body = np.zeros((4, 3))
        """The feet around the base at the start, base-yaw frame (z 0): what the planner is
        shown as the nominal foot points under the hips [m]."""
        self.hips_body[:, 0] = c * rel[:, 0] + s * rel[:, 1]
        self.hips_body[:, 1] = -s * rel[:, 0] + c * rel[:, 1]
        self.speed = v
        """Forward speed of the walk [m/s] (the command reduced to max_speed)."""
        self._plan: np.ndarray | None = None
        self._held = np.full((4, 3), np.nan)
        """The plan's foothold of each leg as it was at the leg's lift-off (nan: none)."""
        self._k_now = 0
        self._p = self.com0.copy()
        self._t = self.t0
        self._k_lift = -1
        self._k_land = -1
        self._touched = False
        self._touch_pos = np.zeros(3)

    def com_reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """COM position and velocity reference (3,), (3,) at t ≥ the last update [m], [m/s]:
        the reference of the last update moved on at the walking speed, plus the sway."""
        p = self._p + self.vel * max(0.0, t - self._t)
        return p + self._sway(t, p), self.vel.copy()

    def _sway_target(self, k: int, p: np.ndarray) -> np.ndarray:
        """Sway offset (3,) for the step of slot k from the travelling reference p [m]."""
        if k < 0 or self.cfg.sway <= 0.0:
            return np.zeros(3)
        leg = self.order[k % 3]
        a, b = (self.stance_pos[i, 0:2] for i in self.order if i != leg)
        e = b - a
        q = a + e * float(np.dot(p[0:2] - a, e) / max(float(np.dot(e, e)), 1e-9))
        out = np.zeros(3)
        out[0:2] = self.cfg.sway * (q - p[0:2])
        return out

    def _sway(self, t: float, p: np.ndarray) -> np.ndarray:
        """The sway at t: from the previous step's offset to this step's over the stance part
        of the slot (smoothstep), held during the swing."""
        k, within = self._slot(t)
        if k < 0:
            return np.zeros(3)
        s = min(1.0, within / self.cfg.stance_time)
        blend = (3.0 - 2.0 * s) * s * s
        return (1.0 - blend) * self._sway_target(k - 1, p) + blend * self._sway_target(k, p)

    def _slot(self, t: float) -> tuple[int, float]:
        k = int(math.floor((t - self.t0) / self.slot))
        return k, (t - self.t0) - k * self.slot

    def swinging(self, t: float) -> tuple[int, float]:
        """The leg in the air at t and its swing progress in [0, 1) ((-1, 0) when none)."""
        k, within = self._slot(t)
        if k < 0 or within < self.cfg.stance_time:
            return -1, 0.0
        return self.order[k % 3], (within - self.cfg.stance_time) / self.cfg.swing_time

    def contact(self, t: float, healthy: np.ndarray, touched: bool = False) -> np.ndarray:
        """Scheduled contacts (4,) bool at t; `touched`: the swinging foot is down early (see
        `update`) and counts as a support (only for the current tick's schedule)."""
        c = np.asarray(healthy, dtype=bool).copy()
        leg, _ = self.swinging(t)
        if leg >= 0 and not touched:
            c[leg] = False
        return c

    @property
    def touched(self) -> bool:
        """The foot of the current swing has touched the ground in its second half."""
        return self._touched

    def timing(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """What a planner is shown at t: scheduled contact (4,) (the failed leg in the air) and
        the time (4,) to each leg's next touchdown [s] (the failed leg: a period)."""
        contact = np.zeros(4, dtype=bool)
        contact[list(self.order)] = True
        leg, _ = self.swinging(t)
        if leg >= 0:
            contact[leg] = False
        ttd = np.full(4, self.period)
        k_now = max(self._slot(t)[0], 0)
        for k in range(k_now, k_now + 3):
            ttd[self.order[k % 3]] = self.t0 + (k + 1) * self.slot - t
        return contact, ttd

    @property
    def stance_time(self) -> float:
        """How long a healthy foot stays down in a cycle [s]."""
        return self.period - self.cfg.swing_time

    def set_plan(self, footholds: np.ndarray | None) -> None:
        """The planner's footholds (4, 3) [m]: each healthy leg's next touchdown (see
        `foothold`; kept, not copied: the plan of a tick is not changed after); None: the
        walk's own."""
        self._plan = None if footholds is None else np.asarray(footholds, dtype=float)

    def foothold(self, k: int) -> np.ndarray:
        """Touchdown point (3,) of the step in slot k [m] (z: where the foot stood). When the
        step is its leg's next one and a plan is set, the planner's foothold moved to within
        `plan_reach` of it, at the planner's height."""
        leg = self.order[k % 3]
        t_td = self.t0 + (k + 1) * self.slot
        p, _ = self.com_reference(t_td)  # from the last update on
        out = p + self.offset[leg] + 0.5 * self.period * self.vel
        out[2] = self.stance_pos[leg, 2]
        plan = self._plan_for(k)
        if plan is not None:
            d = plan[0:2] - out[0:2]
            n = float(np.hypot(d[0], d[1]))
            out[0:2] += d * min(1.0, self.cfg.plan_reach / n) if n > 0.0 else 0.0
            out[2] = plan[2]
        return out

    def _plan_for(self, k: int) -> np.ndarray | None:
        """The planner's foothold (3,) for the step of slot k: held from its lift-off once the
        step swings, the latest plan before; None when the step is not its leg's next one."""
        if self._plan is None or self.cfg.plan_reach <= 0.0:
            return None
        if not self._k_now <= k < self._k_now + 3:
            return None
        leg = self.order[k % 3]
        if k == self._k_lift and np.isfinite(self._held[leg, 0]):
            return self._held[leg]
        return self._plan[leg]

    def update(
        self,
        t: float,
        foot_pos: np.ndarray,
        foot_contact: np.ndarray | None = None,
        com: np.ndarray | None = None,
    ) -> None:
        """Advance the COM reference (kept within `max_lead` of the measured COM (3,)) and
        record lift-offs, early touchdowns and touchdowns (call every tick with the measured
        feet (4, 3) and contacts (4,))."""
        if t > self._t:
            self._p = self._p + self.vel * (t - self._t)
            self._t = t
        if com is not None:
            lead = self._p[0:2] - com[0:2]
            d = float(np.hypot(lead[0], lead[1]))
            if d > self.cfg.max_lead:
                self._p[0:2] = com[0:2] + lead * (self.cfg.max_lead / d)
        k, within = self._slot(t)
        self._k_now = max(k, 0)
        if k < 0:
            return
        if within >= self.cfg.stance_time and self._k_lift != k:
            self._k_lift = k
            leg = self.order[k % 3]
            self.lift_off[leg] = foot_pos[leg]
            self._held[leg] = np.nan
            if self._plan is not None:
                self._held[leg] = self._plan[leg]
            self._touched = False
        leg, s = self.swinging(t)
        if leg >= 0 and s >= 0.5 and foot_contact is not None and foot_contact[leg]:
            if not self._touched:
                self._touch_pos = np.array(foot_pos[leg], dtype=float)
            self._touched = True
        if self._touched and leg >= 0:
            self.stance_pos[leg] = self._touch_pos
        if within < self.cfg.stance_time and k >= 1 and self._k_land != k - 1:
            self._k_land = k - 1
            prev = self.order[(k - 1) % 3]
            self.stance_pos[prev] = foot_pos[prev]

    def swing(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Swing references (4, 3) position, velocity, acceleration (the swinging leg's row;
        the others hold where they stand)."""
        pos = self.stance_pos.copy()
        vel = np.zeros((4, 3))
        acc = np.zeros((4, 3))
        leg, s = self.swinging(t)
        if leg >= 0 and not self._touched:
            k, _ = self._slot(t)
            goal = self.foothold(k)
            goal[2] -= self.cfg.reach
            p0 = self.lift_off[leg : leg + 1]
            apex = np.array([max(p0[0, 2], goal[2]) + self.cfg.apex])
            p, v, a = swing_reference(p0, goal[None, :], apex, np.array([s]), self.cfg.swing_time)
            pos[leg], vel[leg], acc[leg] = p[0], v[0], a[0]
        return pos, vel, acc

    def horizon(
        self, t: float, n: int, dt: float, healthy: np.ndarray, feet_now: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """MPC contact table (n, 4) and foot positions (n, 4, 3) at t + k dt."""
        table = np.empty((n, 4), dtype=bool)
        feet = np.empty((n, 4, 3))
        k_now, _ = self._slot(t)
        for j in range(n):
            tj = t + j * dt
            table[j] = self.contact(tj, healthy)
            feet[j] = feet_now
            kj, within = self._slot(tj)
            # a step that has started by tj (within this or a later slot) stands on its
            # foothold once it is down
            for k in range(max(k_now, 0), kj + 1):
                if k < kj or within >= self.cfg.stance_time:
                    feet[j, self.order[k % 3]] = self.foothold(k)
        return table, feet
