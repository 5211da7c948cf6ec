"""Swing-foot trajectories from lift-off to the planned foothold.

xy: cubic with zero end velocities (smoothstep in the swing phase). z: two cubic segments
through an apex `clearance` above the HIGHER of the lift-off and touchdown heights, with zero
vertical velocity at lift-off, apex and touchdown. Position, velocity and acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SwingConfig:
    """Swing trajectory parameters."""

    clearance: float = 0.08
    """Apex height above the higher end point [m]."""
    max_apex_below_hip: float = 0.10
    """Apex stays at least this far below the hip when a hip height is given [m]."""


def _smoothstep(s: np.ndarray):
    """Cubic 3s^2 - 2s^3 and its first two derivatives w.r.t. s."""
    return 3 * s**2 - 2 * s**3, 6 * s - 6 * s**2, 6 - 12 * s


def swing_apex(
    z0: np.ndarray, zf: np.ndarray, cfg: SwingConfig, hip_z: np.ndarray | None = None
) -> np.ndarray:
    """Apex height of each swing [m]."""
    apex = np.maximum(z0, zf) + cfg.clearance
    if hip_z is not None:
        apex = np.minimum(apex, hip_z - cfg.max_apex_below_hip)
        apex = np.maximum(apex, np.maximum(z0, zf) + 0.02)
    return apex


def swing_reference(
    p0: np.ndarray, pf: np.ndarray, apex: np.ndarray, s: np.ndarray, duration: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Swing position, velocity, acceleration for n feet at once.

    p0, pf: (n, 3) lift-off and touchdown points [m]; apex: (n,) apex heights [m];
    s: (n,) swing progress in [0, 1]; duration: swing time [s].
    Returns (pos, vel, acc), each (n, 3), world frame, in [m], [m/s], [m/s^2].
    """
    s = np.clip(s, 0.0, 1.0)
    b, db, ddb = _smoothstep(s)
    T = duration
    pos = np.empty_like(p0)
    vel = np.empty_like(p0)
    acc = np.empty_like(p0)
    d = pf[:, 0:2] - p0[:, 0:2]
    pos[:, 0:2] = p0[:, 0:2] + b[:, None] * d
    vel[:, 0:2] = (db / T)[:, None] * d
    acc[:, 0:2] = (ddb / T**2)[:, None] * d
    up = s < 0.5
    s2 = np.where(up, 2 * s, 2 * s - 1)
    b2, db2, ddb2 = _smoothstep(s2)
    za = np.where(up, p0[:, 2], apex)
    zb = np.where(up, apex, pf[:, 2])
    dz = zb - za
    pos[:, 2] = za + b2 * dz
    vel[:, 2] = db2 * dz * 2 / T
    acc[:, 2] = ddb2 * dz * 4 / T**2
    return pos, vel, acc
