"""Reachable foot region of each leg, derived once from the kinematic model (the workspace
guard of planners.guards uses it).

The foot is placed by Pinocchio forward kinematics on a grid over the leg's joint limits,
giving (a) the range r_min..r_max of the foot's distance from the hip-abduction joint and
(b) per height below the hip, the xy box that the sampled feet cover. A target out of reach
is projected, at its own height (a foothold stays on the terrain), onto the boundary: box
clamp first, then radial scaling onto the disk that the sphere r_max cuts at that height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
import pinocchio as pin

from sim.exceptions import ConfigError
from sim.robot import LEGS, load_pinocchio

LEFT = np.array([leg.endswith("L") for leg in LEGS])
"""Legs on the +y side of the body (FL, RL)."""


@dataclass(frozen=True, eq=False)
class LegWorkspace:
    """Reachable foot region of each leg relative to its hip-abduction joint, body frame.

    Arrays are per leg in canonical order; ``box`` is (4, n_bins, 4): x_lo, x_hi, y_lo, y_hi
    of the sampled feet whose height relative to the hip lies in bin k (NaN: none there).
    """

    hip: np.ndarray
    """(4, 3) hip-abduction joint origins in the base frame [m]."""
    r_min: np.ndarray
    """(4,) smallest foot distance from the hip [m]."""
    r_max: np.ndarray
    """(4,) largest foot distance from the hip [m]."""
    z_edges: np.ndarray
    """(n_bins + 1,) edges of the height bins, foot z minus hip z [m]."""
    box: np.ndarray
    """(4, n_bins, 4) xy box per height bin [m]."""
    box_filled: np.ndarray
    """``box`` with every empty bin replaced by the nearest sampled bin of the same leg."""
    samples: int
    """Number of joint configurations sampled per leg."""

    def bounds(self, leg: np.ndarray, dz: np.ndarray) -> np.ndarray:
        """xy boxes (n, 4) for legs ``leg`` (n,) at heights ``dz`` (n,) relative to the hip.

        Heights outside the sampled range, or in an empty bin, take the nearest sampled bin.
        """
        nb = self.z_edges.size - 1
        k = np.searchsorted(self.z_edges, dz, side="right") - 1
        return self.box_filled[leg, np.minimum(np.maximum(k, 0), nb - 1)]

    def clamp(
        self, leg: np.ndarray, rel: np.ndarray, margin: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Project foot targets ``rel`` (n, 3), relative to the hips of ``leg`` (n,), at their
        own height onto the region shrunk by ``margin`` [m]. Returns (clamped, changed)."""
        out = rel.copy()
        dz = rel[:, 2]
        b = self.bounds(leg, dz)
        x_lo, x_hi = b[:, 0] + margin, b[:, 1] - margin
        y_lo, y_hi = b[:, 2] + margin, b[:, 3] - margin
        mid_x, mid_y = 0.5 * (b[:, 0] + b[:, 1]), 0.5 * (b[:, 2] + b[:, 3])
        x_lo, x_hi = np.minimum(x_lo, mid_x), np.maximum(x_hi, mid_x)
        y_lo, y_hi = np.minimum(y_lo, mid_y), np.maximum(y_hi, mid_y)
        out[:, 0] = np.minimum(np.maximum(out[:, 0], x_lo), x_hi)
        out[:, 1] = np.minimum(np.maximum(out[:, 1], y_lo), y_hi)
        r_hi = np.maximum(self.r_max[leg] - margin, 0.0)
        r_lo = self.r_min[leg] + margin
        rho_hi = np.sqrt(np.maximum(r_hi**2 - dz**2, 0.0))
        rho_lo = np.sqrt(np.maximum(r_lo**2 - dz**2, 0.0))
        rho = np.hypot(out[:, 0], out[:, 1])
        safe = np.maximum(rho, 1e-12)
        # A target below the reach at any xy (|dz| >= r_hi: the next step down while the body
        # is still on the one above) keeps its xy: no xy reaches it, and pulling it in under
        # the hip put the foot on the step's edge (quadsdk fell so on 13 cm stairs).
        reachable = dz * dz < r_hi * r_hi
        scale = np.where(
            reachable & (rho > rho_hi),
            rho_hi / safe,
            np.where(rho < rho_lo, rho_lo / safe, 1.0),
        )
        tiny = rho < 1e-12
        out[:, 0:2] *= scale[:, None]
        out[~reachable, 0:2] = rel[~reachable, 0:2]  # nor clamped to the deepest bin's box
        if np.any(tiny & (rho_lo > 0.0)):  # straight under the hip and too close: step out
            out[tiny, 0] = rho_lo[tiny]
        changed = np.any(np.abs(out - rel) > 1e-12, axis=1)
        return out, changed

    def contains(
        self, leg: np.ndarray, rel: np.ndarray, margin: float = 0.0, tol: float = 1e-9
    ) -> np.ndarray:
        """Whether targets ``rel`` (n, 3) relative to the hips of ``leg`` (n,) lie in the
        region shrunk by ``margin`` [m] (as :meth:`clamp` shrinks it)."""
        b = self.bounds(leg, rel[:, 2])
        m = margin - tol
        r = np.sqrt(np.sum(rel * rel, axis=1))
        return (
            (rel[:, 0] >= np.minimum(b[:, 0] + m, 0.5 * (b[:, 0] + b[:, 1])))
            & (rel[:, 0] <= np.maximum(b[:, 1] - m, 0.5 * (b[:, 0] + b[:, 1])))
            & (rel[:, 1] >= np.minimum(b[:, 2] + m, 0.5 * (b[:, 2] + b[:, 3])))
            & (rel[:, 1] <= np.maximum(b[:, 3] - m, 0.5 * (b[:, 2] + b[:, 3])))
            & (r <= self.r_max[leg] - m)
            & (r >= self.r_min[leg] + m)
        )


@cache
def leg_workspace(
    robot_name: str = "go2", grid: tuple[int, int, int] = (13, 37, 37), z_bin: float = 0.01
) -> LegWorkspace:
    """Sample each leg's joint limits (``grid`` points per hip, thigh, calf joint) with
    Pinocchio FK at a level base and build its :class:`LegWorkspace` (cached)."""
    if min(grid) < 2 or z_bin <= 0.0:
        raise ConfigError("leg_workspace needs >= 2 samples per joint and z_bin > 0")
    robot = load_pinocchio(robot_name)
    model = robot.model
    data = model.createData()
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    q0 = robot.neutral_stand(height=0.0)
    feet: list[np.ndarray] = []
    hips = np.empty((4, 3))
    for n, leg in enumerate(LEGS):
        pin.forwardKinematics(model, data, q0)
        hip_joint = model.getJointId(robot.desc.joint_pattern.format(leg=leg, kind="hip"))
        hips[n] = data.oMi[hip_joint].translation
        idx = robot.q_idx[3 * n : 3 * n + 3]
        axes = [np.linspace(lo[i], hi[i], g) for i, g in zip(idx, grid, strict=True)]
        pts = np.empty((math.prod(grid), 3))
        q = q0.copy()
        k = 0
        for a in axes[0]:
            q[idx[0]] = a
            for b in axes[1]:
                q[idx[1]] = b
                for c in axes[2]:
                    q[idx[2]] = c
                    pin.forwardKinematics(model, data, q)
                    pin.updateFramePlacement(model, data, robot.foot_frames[n])
                    pts[k] = data.oMf[robot.foot_frames[n]].translation
                    k += 1
        feet.append(pts - hips[n])
    zmin = min(float(p[:, 2].min()) for p in feet)
    zmax = max(float(p[:, 2].max()) for p in feet)
    edges = np.arange(math.floor(zmin / z_bin), math.ceil(zmax / z_bin) + 1) * z_bin
    nb = edges.size - 1
    box = np.full((4, nb, 4), np.nan)
    r_min, r_max = np.empty(4), np.empty(4)
    for n, p in enumerate(feet):
        r = np.linalg.norm(p, axis=1)
        r_min[n], r_max[n] = r.min(), r.max()
        kbin = np.clip(np.searchsorted(edges, p[:, 2], side="right") - 1, 0, nb - 1)
        for b in np.unique(kbin).tolist():
            sel = p[kbin == b]
            box[n, b] = sel[:, 0].min(), sel[:, 0].max(), sel[:, 1].min(), sel[:, 1].max()
    filled = box.copy()
    for n in range(4):
        have = np.flatnonzero(~np.isnan(box[n, :, 0]))
        nearest = have[np.argmin(np.abs(np.arange(nb)[:, None] - have[None, :]), axis=1)]
        filled[n] = box[n, nearest]
    for arr in (hips, r_min, r_max, edges, box, filled):
        arr.setflags(write=False)
    return LegWorkspace(
        hip=hips,
        r_min=r_min,
        r_max=r_max,
        z_edges=edges,
        box=box,
        box_filled=filled,
        samples=math.prod(grid),
    )


__all__ = ["LEFT", "LegWorkspace", "leg_workspace"]
