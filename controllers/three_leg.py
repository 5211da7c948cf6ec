"""Three-legged stance after a lost calf motor: a peg leg, the COM shift, the leg tucked up.

Entered once the detector (controllers.fault_detect) declares a calf failed. From the 4-foot
stand the COM sits almost on the diagonal of the remaining three feet (6 mm ahead of the
feet's centre on the Go2), so three feet alone cannot move it inside: with the COM on an edge
of the support polygon every admissible centre of pressure pushes it outward (ẍ = ω² (x − p)),
and bracing on the failed foot where it stands gives next to nothing (its load line through
the knee is 51° from vertical, outside the friction cone: measured 0-7 N). The failed leg is
therefore used as a PEG: the thigh swings it back (the calf, limp, ends up hanging nearly
vertical) and lowers it to the ground ~0.2 m behind where it stood; a vertical calf carries
load through the knee with zero calf torque, so the WBC holds it as a contact with the calf
torque bound to zero (measured 80-110 N on it), the polygon of the four feet holds the COM
with ~7 cm of margin, and the COM reference moves to the incentre of the healthy feet's
triangle. Then the leg is tucked up and the robot stands on three feet.

When the fault comes while the robot walks (the stack's gait is not "stand"), the peg comes
too late and lands behind the COM (the COM runs on at the walking speed), so the CAPTURE
strategy runs instead: the failed leg's partner on the same end of the body (FL <-> FR,
RL <-> RR) steps towards the body's midline just beyond its hip (led by the COM velocity), the
other healthy feet in the air land on their footholds in `land_time`, the failed leg is tucked
up at once, and the three feet make a "tricycle" triangle around the COM.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from controllers.fault_detect import DetectedFault
from controllers.swing import swing_reference
from controllers.wbc import LegPosture

PHASES = ("lift", "plant", "brace", "capture", "stand")

FOOT_SPAN = 0.03
"""Half-width of the ground a foot needs, for the capture step's flatness check [m]."""
SEARCH_STEP = 0.02
"""Spacing of the capture step's candidate spots [m]."""


class HeightMap(Protocol):
    """The terrain map's height query (planners.base.TerrainQuery's)."""

    def height(self, x, y): ...


def flattest_spot(terrain: HeightMap, xy: np.ndarray, radius: float) -> np.ndarray:
    """The spot within `radius` of `xy` whose ground under a foot (the centre and four points
    FOOT_SPAN away) varies least in height; ties go to the nearest (radius 0: `xy`)."""
    xy = np.asarray(xy, dtype=float)
    if radius <= 0.0:
        return xy
    n = int(radius / SEARCH_STEP)
    g = SEARCH_STEP * np.arange(-n, n + 1)
    cx, cy = np.meshgrid(g, g)
    keep = cx**2 + cy**2 <= radius**2 + 1e-12
    cand = xy + np.stack([cx[keep], cy[keep]], axis=1)
    offs = FOOT_SPAN * np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], dtype=float)
    pts = cand[:, None, :] + offs[None, :, :]
    h = np.asarray(terrain.height(pts[..., 0], pts[..., 1]))
    spread = h.max(axis=1) - h.min(axis=1)
    dist = np.hypot(cand[:, 0] - xy[0], cand[:, 1] - xy[1])
    best = np.lexsort((dist, np.round(spread, 4)))[0]
    return cand[best]


"""Phases of the recovery (see ThreeLegStance): lift, plant, brace, stand for the peg
strategy; capture, stand for the capture step."""
STRATEGIES = ("peg", "capture")


@dataclass(frozen=True)
class ThreeLegConfig:
    """Three-legged stance parameters."""

    land_time: float = 0.08
    """Time a healthy leg that is in the air at the detection takes to its foothold [s]."""
    capture_time: float = 0.12
    """Swing time of the capture step [s]."""
    capture_apex: float = 0.05
    """Apex of the capture step above its higher end [m]."""
    capture_lead: float = 0.04
    """The capture foothold lies this far beyond the partner's hip, along the body [m]."""
    capture_side: float = 0.35
    """Lateral place of the capture foothold as a fraction of the partner's hip offset from
    the midline (0: on the midline). On the midline the partner's adducted thigh touched
    rough ground while walking (4/10 of a hard rough 0.5 set survived; 0.35: 6/10) [-]."""
    capture_preview: float = 0.15
    """The capture foothold leads by the COM velocity times this [s]."""
    capture_search: float = 0.0
    """With the terrain map (the one the planners see): the capture foothold moves to the
    flattest spot within this radius of its nominal place, at the map's height there
    (0: the map's height at the nominal place). Without a map its height is that of the
    partner's planned foothold [m]."""
    lift_time: float = 0.12
    """Time the failed leg's thigh swings back and up after the detection [s]."""
    lift_q: tuple[float, float, float] = (0.15, 1.6, -1.6)
    """Hip (outward), thigh, calf targets of the swing back [rad] (calf limp: unused)."""
    plant_q: tuple[float, float, float] = (0.15, 1.2, -1.2)
    """Targets that lower the hanging calf onto the ground as a peg [rad]."""
    plant_timeout: float = 0.35
    """Longest plant phase before standing on three feet regardless [s]."""
    brace_min: float = 0.4
    """Shortest brace on the peg [s]."""
    brace_max: float = 1.2
    """Longest brace on the peg [s]."""
    lift_margin: float = 0.03
    """COM margin in the three feet's triangle that ends the brace [m]."""
    shift_time: float = 0.6
    """Time the COM reference takes from where it is to the support target [s]."""
    com_height: float = 0.25
    """COM height above the three feet's ground in three-legged stance [m]."""
    tuck_q: tuple[float, float, float] = (0.3, 2.0, -2.0)
    """Hip (outward), thigh, calf targets of the leg held up in three-legged stance [rad]."""
    thigh_tuck_q: tuple[float, float, float] = (0.3, 0.0, -2.6)
    """Hip (outward), thigh, calf targets of a leg whose THIGH failed: the calf folds the leg
    short under the limp thigh (thigh entry unused) [rad]."""
    thigh_weight: tuple[float, float, float] = (2.0, 0.0, 2.0)
    """Task weights of that leg's joints (the limp thigh has none)."""
    hip_tuck_q: tuple[float, float, float] = (0.0, 1.6, -2.6)
    """Targets of a leg whose HIP failed: thigh up, calf folded (hip entry unused) [rad]."""
    hip_weight: tuple[float, float, float] = (0.0, 2.0, 2.0)
    """Task weights of that leg's joints (the limp hip has none)."""
    leg_weight: tuple[float, float, float] = (2.0, 2.0, 0.0)
    """Task weights of the failed leg's joints in the joint-space phases (COM task: 1)."""
    leg_kp: float = 200.0
    """Stiffness of the failed leg's joint targets [1/s²]."""
    leg_kd: float = 25.0
    """Damping [1/s]."""


def incenter(tri: np.ndarray) -> np.ndarray:
    """Incentre (2,) of a triangle (3, 2): the point farthest from all three edges [m]."""
    a = np.linalg.norm(tri[1] - tri[2])
    b = np.linalg.norm(tri[0] - tri[2])
    c = np.linalg.norm(tri[0] - tri[1])
    return (a * tri[0] + b * tri[1] + c * tri[2]) / (a + b + c)


def support_margin(point: np.ndarray, polygon: np.ndarray) -> float:
    """Signed distance of `point` (2,) to the edges of a convex polygon (n, 2) [m]: > 0 inside
    (the smallest distance to an edge), < 0 outside (seed 002's stability margin)."""
    n = len(polygon)
    c = polygon.mean(axis=0)
    best = math.inf
    for i in range(n):
        p, q = polygon[i], polygon[(i + 1) % n]
        e = q - p
        normal = np.array([-e[1], e[0]]) / (np.linalg.norm(e) + 1e-12)
        if normal @ (c - p) < 0:
            normal = -normal
        best = min(best, float(normal @ (point - p)))
    return best


def _smoothstep(s: float) -> tuple[float, float]:
    """b(s) = 3s² − 2s³ on [0, 1] and its derivative."""
    s = min(1.0, max(0.0, s))
    return (3.0 - 2.0 * s) * s * s, 6.0 * s * (1.0 - s)


class ThreeLegStance:
    """The recovery of one failed calf, from the detection on.

    Peg strategy (standing), phases: ``lift`` (the thigh swings the leg back and up; the
    limp calf ends up hanging
    nearly vertical), ``plant`` (the thigh lowers it until the foot touches: a peg whose load
    line passes through the knee, so it carries weight with no calf torque), ``brace`` (the
    peg is a contact of the WBC, calf torque zero, and of the MPC, while the COM reference moves
    into the three healthy feet's triangle), ``stand`` (the leg is tucked up; three feet).
    Capture strategy (walking): ``capture`` (the partner steps to the capture foothold, the
    feet in the air land, the failed leg is tucked up) until every healthy foot is down, then
    ``stand``.
    """

    def __init__(
        self,
        cfg: ThreeLegConfig,
        fault: DetectedFault,
        t: float,
        com: np.ndarray,
        feet: np.ndarray,
        foot_radius: float,
        contact: np.ndarray | None = None,
        footholds: np.ndarray | None = None,
        capture: np.ndarray | None = None,
    ) -> None:
        """feet: foot positions (4, 3) at the detection [m]; contact: which touch the ground
        (None: all); footholds: where the healthy feet in the air land (None: below them);
        capture: the capture-step foothold (3,) of the failed leg's partner on the same end
        of the body (None: the peg strategy)."""
        self.cfg = cfg
        self.fault = fault
        self.leg = fault.leg
        self.t0 = float(t)
        self.healthy = np.ones(4, dtype=bool)
        self.healthy[self.leg] = False
        self.feet = np.array(feet, dtype=float)
        self.lift_off = self.feet.copy()
        """Where each foot was at the detection (start of a landing swing) [m]."""
        self.landed = self.healthy.copy()
        if contact is not None:
            self.landed &= np.asarray(contact, dtype=bool)
        if footholds is not None:
            air = self.healthy & ~self.landed
            self.feet[air] = np.asarray(footholds)[air]
        self.strategy = "peg" if capture is None else "capture"
        self.partner = self.leg ^ 1  # FL <-> FR, RL <-> RR
        self.duration = np.full(4, cfg.land_time)
        self.apex = np.maximum(self.lift_off[:, 2], self.feet[:, 2])
        if capture is not None:
            self.feet[self.partner] = capture
            self.landed[self.partner] = False
            self.duration[self.partner] = cfg.capture_time
            self.apex[self.partner] = (
                max(self.lift_off[self.partner, 2], capture[2]) + cfg.capture_apex
            )
        self.foot_radius = foot_radius
        self.com0 = np.array(com, dtype=float)
        self.target = self._support_target()
        self.phase = "lift" if self.strategy == "peg" else "capture"
        self.phase_t = self.t0
        self._side = 1.0 if self.leg in (0, 2) else -1.0  # FL, RL on the left: outward +hip

    def _support_target(self) -> np.ndarray:
        """COM target: the incentre of the healthy feet, `com_height` above their ground."""
        ground = float(self.feet[self.healthy, 2].mean()) - self.foot_radius
        return np.array([*incenter(self.support), ground + self.cfg.com_height])

    def landing(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Swing references (4, 3) position, velocity, acceleration of the healthy feet still
        in the air (rows of the others unused): controllers.swing's trajectory from where
        they were at the detection to their foothold, ending 1 cm into the ground so that
        they touch [m], [m/s], [m/s²]."""
        goal = self.feet.copy()
        goal[:, 2] -= 0.01
        s = np.clip((t - self.t0) / self.duration, 0.0, 1.0)
        out = [
            swing_reference(
                self.lift_off[i : i + 1],
                goal[i : i + 1],
                self.apex[i : i + 1],
                s[i : i + 1],
                float(self.duration[i]),
            )
            for i in range(4)
        ]
        return tuple(np.vstack([o[k] for o in out]) for k in range(3))  # type: ignore[return-value]

    def posture(self, q: tuple[float, float, float]) -> LegPosture:
        """Joint-space target of the failed leg (hip mirrored to the outside)."""
        cfg = self.cfg
        return LegPosture(
            leg=self.leg,
            q=(self._side * q[0], q[1], q[2]),
            weight={"thigh": cfg.thigh_weight, "hip": cfg.hip_weight}.get(
                self.fault.kind, cfg.leg_weight
            ),
            kp=cfg.leg_kp,
            kd=cfg.leg_kd,
        )

    @property
    def support(self) -> np.ndarray:
        """The three feet's support triangle (3, 2), world xy [m]."""
        return self.feet[self.healthy, 0:2]

    def update(
        self,
        t: float,
        com: np.ndarray,
        foot_contact: np.ndarray,
        foot_pos: np.ndarray | None = None,
    ) -> str:
        """Advance the phase from the measured COM (3,), foot contacts (4,) and foot positions
        (4, 3) (a healthy foot that lands becomes a support where it touched); the phase."""
        cfg = self.cfg
        air = self.healthy & ~self.landed
        if air.any():
            # a foot counts as landed from half its swing on (the capture step starts on
            # the ground)
            half = t - self.t0 >= 0.5 * self.duration
            touch = air & np.asarray(foot_contact, dtype=bool) & half
            late = t - self.t0 >= 2.0 * float(self.duration.max())
            if late:
                touch = air
            if touch.any():
                if foot_pos is not None:
                    self.feet[touch] = np.asarray(foot_pos)[touch]
                self.landed |= touch
                self.target = self._support_target()
        dt_phase = t - self.phase_t
        nxt = self.phase
        if self.phase == "capture" and self.landed[self.healthy].all():
            nxt = "stand"
        elif self.phase == "lift" and dt_phase >= cfg.lift_time:
            nxt = "plant"
        elif self.phase == "plant":
            if foot_contact[self.leg]:
                nxt = "brace"
            elif dt_phase >= cfg.plant_timeout:
                nxt = "stand"
        elif self.phase == "brace" and dt_phase >= cfg.brace_min:
            inside = support_margin(com[0:2], self.support) >= cfg.lift_margin
            if inside or dt_phase >= cfg.brace_max:
                nxt = "stand"
        if nxt != self.phase:
            self.phase, self.phase_t = nxt, t
        return self.phase

    def leg_posture(self) -> LegPosture | None:
        """The failed leg's joint target in this phase (None: it is a contact)."""
        cfg = self.cfg
        tuck = {"thigh": cfg.thigh_tuck_q, "hip": cfg.hip_tuck_q}.get(self.fault.kind, cfg.tuck_q)
        q = {"lift": cfg.lift_q, "plant": cfg.plant_q, "capture": tuck, "stand": tuck}
        return self.posture(q[self.phase]) if self.phase in q else None

    def wbc_stance(self) -> np.ndarray:
        """Feet the WBC holds in place (4,) bool."""
        stance = self.healthy & self.landed
        stance[self.leg] = self.phase == "brace"
        return stance

    def com_reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """COM position and velocity reference (3,), (3,) [m], [m/s]."""
        T = self.cfg.shift_time
        b, db = _smoothstep((t - self.t0) / T)
        delta = self.target - self.com0
        return self.com0 + b * delta, (db / T) * delta
