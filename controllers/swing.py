"""Swing-foot trajectories from lift-off to the planned foothold.

xy: cubic with zero end velocities (smoothstep in the swing phase). z: two cubic segments
through an apex `clearance` above the HIGHER of the lift-off and touchdown heights, with zero
vertical velocity at lift-off, apex and touchdown. Position, velocity and acceleration.

`swing_reference` runs every control tick on four feet: its arithmetic is compiled (numba; a
dozen numbers: numpy's per-call overhead made it 15 µs, Python floats 6.5 µs), with the same
operations in the same order as the array formulas in its docstring, so the results are bit
for bit those of the array version.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True)
class SwingConfig:
    """Swing trajectory parameters."""

    clearance: float = 0.08
    """Apex height above the higher end point [m]."""
    max_apex_below_hip: float = 0.10
    """Apex stays at least this far below the hip when a hip height is given [m]."""


def swing_apex(
    z0: np.ndarray, zf: np.ndarray, cfg: SwingConfig, hip_z: np.ndarray | float | None = None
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

    Array form (S = s for x, y; 2s or 2s − 1 for z, on the half's end points; rate = (1, 1, 2)/T):
    pos = start + (3 − 2S) S S δ, vel = 6 S (1 − S) δ rate, acc = (6 − 12 S) δ rate².
    """
    p0 = np.ascontiguousarray(p0, dtype=np.float64)
    n = p0.shape[0]
    pos, vel, acc = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    _swing(
        p0,
        np.ascontiguousarray(pf, dtype=np.float64),
        np.ascontiguousarray(apex, dtype=np.float64).reshape(n),
        np.ascontiguousarray(s, dtype=np.float64).reshape(n),
        float(duration),
        pos,
        vel,
        acc,
    )
    return pos, vel, acc


def swing_targets(
    phase: np.ndarray,
    duty: float,
    swing_time: float,
    liftoff: np.ndarray,
    footholds: np.ndarray,
    base_z: float,
    cfg: SwingConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The four feet's swing references at gait `phase` (4,) of a gait with `duty` < 1: the
    swing progress, the apex under the hip at `base_z` and `swing_reference` from the
    lift-off points to the footholds (what sim.native's tick computes, bit for bit)."""
    s = np.where(phase >= duty, (phase - duty) / (1.0 - duty), 0.0)
    apex = swing_apex(liftoff[:, 2], footholds[:, 2], cfg, base_z)
    return swing_reference(liftoff, footholds, apex, s, swing_time)


@njit(cache=True, nogil=True)
def _swing(p0, pf, apex, s, duration, pos, vel, acc):  # pragma: no cover - compiled
    """`swing_reference`'s arithmetic, compiled: scalar operations in the order of its array
    form (no fused multiply-add), so the results are bit for bit the array version's."""
    r = 1.0 / duration
    rz = 2.0 / duration
    for i in range(p0.shape[0]):
        ax, ay, az = p0[i, 0], p0[i, 1], p0[i, 2]
        bx, by, bz = pf[i, 0], pf[i, 1], pf[i, 2]
        top = apex[i]
        S = min(1.0, max(0.0, s[i]))
        if S < 0.5:
            Sz, z0, dz = 2.0 * S - 0.0, az, top - az
        else:
            Sz, z0, dz = 2.0 * S - 1.0, top, bz - top
        dx, dy = bx - ax, by - ay
        b = (3.0 - 2.0 * S) * S * S
        w = 6.0 * S * (1.0 - S)
        c = 6.0 - 12.0 * S
        drx, dry, drz = dx * r, dy * r, dz * rz
        pos[i, 0] = ax + b * dx
        pos[i, 1] = ay + b * dy
        pos[i, 2] = z0 + (3.0 - 2.0 * Sz) * Sz * Sz * dz
        vel[i, 0] = w * drx
        vel[i, 1] = w * dry
        vel[i, 2] = (6.0 * Sz * (1.0 - Sz)) * drz
        acc[i, 0] = c * drx * r
        acc[i, 1] = c * dry * r
        acc[i, 2] = (6.0 - 12.0 * Sz) * drz * rz
