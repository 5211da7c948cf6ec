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


def swing_apex(
    z0: np.ndarray, zf: np.ndarray, cfg: SwingConfig, hip_z: np.ndarray | None = None
) -> np.ndarray:
    """Apex height of each swing [m]."""
    top = np.maximum(z0, zf)
    apex = top + cfg.clearance
    if hip_z is not None:
        apex = np.maximum(np.minimum(apex, hip_z - cfg.max_apex_below_hip), top + 0.02)
    return apex


def swing_reference(
    p0: np.ndarray, pf: np.ndarray, apex: np.ndarray, s: np.ndarray, duration: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Swing position, velocity, acceleration for n feet at once.

    p0, pf: (n, 3) lift-off and touchdown points [m]; apex: (n,) apex heights [m];
    s: (n,) swing progress in [0, 1]; duration: swing time [s].
    Returns (pos, vel, acc), each (n, 3), world frame, in [m], [m/s], [m/s^2].
    xy follow the cubic b(s) = 3s² − 2s³; z follows the same cubic on each half, from the
    lift-off height to the apex and from the apex to the touchdown height.
    """
    s = np.clip(s, 0.0, 1.0)
    up = s < 0.5
    # Columns: xy use (s, 1/T); z uses (2s or 2s - 1, 2/T) between the half's end points.
    S = np.empty_like(p0)
    S[:, 0] = s
    S[:, 1] = s
    S[:, 2] = 2.0 * s - (~up)
    start = p0.copy()
    start[:, 2] = np.where(up, p0[:, 2], apex)
    delta = pf - p0
    delta[:, 2] = np.where(up, apex, pf[:, 2]) - start[:, 2]
    rate = _RATE / duration
    pos = start + (3.0 - 2.0 * S) * S * S * delta
    dr = delta * rate
    vel = (6.0 * S * (1.0 - S)) * dr
    acc = (6.0 - 12.0 * S) * dr * rate
    return pos, vel, acc


_RATE = np.array([1.0, 1.0, 2.0])
