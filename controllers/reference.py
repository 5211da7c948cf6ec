"""Body reference: where the base should be, from the command and the local terrain.

The planar position reference integrates the commanded velocity and is kept within
`max_lead` of the measured position (without it the speed runs 7-10% low, REFERENCE §9);
the yaw reference integrates the yaw rate. Height and pitch follow the terrain under the
footholds: the COM stays `com_height` above the mean foothold ground height, and the pitch
follows the ground slope along the heading, both low-pass filtered.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim import native as sim_native
from sim.state import Command


@dataclass(frozen=True)
class ReferenceConfig:
    """Body reference parameters."""

    com_height: float = 0.27
    """COM height above the ground under the feet [m]."""
    max_lead: float = 0.1
    """Largest planar distance between the position reference and the COM [m]."""
    max_yaw_lead: float = 0.3
    """Largest yaw reference error [rad]."""
    terrain_filter: float = 0.05
    """Time constant of the height / pitch filters [s]."""
    max_pitch: float = 0.35
    """Largest terrain-following pitch [rad]."""
    max_accel: float = 1.0
    """Rate limit of the reference velocity [m/s^2]."""
    max_yaw_accel: float = 2.0
    """Rate limit of the reference yaw rate [rad/s^2]."""


@dataclass(frozen=True, slots=True)
class BodyTarget:
    """The body reference at one instant."""

    pos: np.ndarray
    vel: np.ndarray
    rpy: np.ndarray
    omega: np.ndarray

    def horizon(self, n: int, dt: float) -> np.ndarray:
        """MPC reference (n, 12) of x_1..x_n: [rpy, p, omega, v] at t + k dt, k = 1..n."""
        k = dt * np.arange(1, n + 1)
        out = np.empty((n, 12))
        out[:, 0:2] = self.rpy[0:2]
        out[:, 2] = self.rpy[2] + self.omega[2] * k
        out[:, 3:6] = self.pos[None, :] + k[:, None] * self.vel[None, :]
        out[:, 6:9] = self.omega
        out[:, 9:12] = self.vel
        return out


class BodyReference:
    """Stateful reference generator, one update per control tick.

    native: `update` in one compiled call (sim.native, bit for bit this module's arithmetic)
    when it is built."""

    def __init__(self, cfg: ReferenceConfig = ReferenceConfig(), native: bool = False) -> None:
        self.cfg = cfg
        module = sim_native.module() if native else None
        self._native = (
            None
            if module is None
            else module.Reference(
                cfg.com_height, cfg.max_lead, cfg.max_yaw_lead, cfg.terrain_filter,
                cfg.max_pitch, cfg.max_accel, cfg.max_yaw_accel, sim_native.libm_is_numpys(),
            )
        )  # fmt: skip
        self._pos: np.ndarray | None = None
        self._yaw = 0.0
        self._ground = 0.0
        self._pitch = 0.0
        self._v = np.zeros(2)
        self._yaw_rate = 0.0

    def reset(self, com: np.ndarray, yaw: float, ground: float) -> None:
        self._pos = com.copy()
        self._yaw = yaw
        self._ground = ground
        self._pitch = 0.0
        self._v = np.zeros(2)
        self._yaw_rate = 0.0

    def update(
        self,
        dt: float,
        com: np.ndarray,
        yaw: float,
        command: Command,
        footholds: np.ndarray,
        foot_radius: float,
    ) -> BodyTarget:
        """Advance by `dt` [s] and return the target; `footholds` (4, 3) planned, world."""
        if self._native is not None:
            return BodyTarget(
                *self._native.update(
                    dt, com, yaw, command.vx, command.vy, command.yaw_rate, footholds,
                    foot_radius,
                )
            )  # fmt: skip
        cfg = self.cfg
        if self._pos is None:
            self.reset(com, yaw, float(np.mean(footholds[:, 2]) - foot_radius))
        assert self._pos is not None
        # Scalar arithmetic on Python floats (math.cos / math.sin give numpy's values bit for
        # bit here; np.hypot and np.arctan do not, so they stay): ~3x cheaper than numpy
        # scalars, with the same results.
        a = cfg.max_accel * dt
        v_now = self._v
        v0, v1 = v_now.tolist()
        v0 += min(a, max(-a, command.vx - v0))
        v1 += min(a, max(-a, command.vy - v1))
        v_now[0], v_now[1] = v0, v1
        aw = cfg.max_yaw_accel * dt
        self._yaw_rate += min(aw, max(-aw, command.yaw_rate - self._yaw_rate))
        self._yaw += self._yaw_rate * dt
        lead_yaw = _wrap(self._yaw - yaw)
        if abs(lead_yaw) > cfg.max_yaw_lead:
            self._yaw = yaw + math.copysign(cfg.max_yaw_lead, lead_yaw)
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        vx, vy = c * v0 - s * v1, s * v0 + c * v1
        p = self._pos
        px, py, _ = p.tolist()
        cx, cy, _ = com.tolist()
        px += vx * dt
        py += vy * dt
        lx, ly = px - cx, py - cy
        dist = np.hypot(lx, ly)
        if dist > cfg.max_lead:
            px = cx + lx * (cfg.max_lead / dist)
            py = cy + ly * (cfg.max_lead / dist)
        # Ground slope along the heading: least-squares line of foothold z over the foothold
        # positions projected on the heading.
        z = footholds[:, 2]
        z_mean = z.sum() * 0.25
        ground = z_mean - foot_radius
        sx = footholds[:, 0] * c + footholds[:, 1] * s
        sx -= sx.sum() * 0.25
        var = sx @ sx
        slope_fwd = (sx @ (z - z_mean)) / var if var > 1e-6 else 0.0
        pitch = min(cfg.max_pitch, max(-cfg.max_pitch, -np.arctan(slope_fwd)))
        alpha = min(1.0, dt / cfg.terrain_filter)
        self._ground += alpha * (ground - self._ground)
        self._pitch += alpha * (pitch - self._pitch)
        pz = self._ground + cfg.com_height
        p[0], p[1], p[2] = px, py, pz
        return BodyTarget(
            pos=np.array([px, py, pz]),
            vel=np.array([vx, vy, 0.0]),
            rpy=np.array([0.0, self._pitch, self._yaw]),
            omega=np.array([0.0, 0.0, self._yaw_rate]),
        )


def _wrap(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (float(a) + math.pi) % (2 * math.pi) - math.pi
