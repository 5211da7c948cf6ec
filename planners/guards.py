"""Analytic safety guards on footholds (seed 000 §3.4), usable by every planner.

- Workspace: each foothold is clamped to its leg's reachable region (planners.workspace,
  derived once from the kinematic model), projected at its own height onto the boundary.
- Side: left legs keep y_body >= margin, right legs y_body <= -margin.
- Clearance: two footholds closer than ``min_clearance`` (xy) are pushed apart symmetrically.
- Support: the signed distance of the COM projection to the support polygon of the stance
  feet; below ``support_start`` a scale in [0, 1] for commanded motion and residual.

Every activation is counted (``guard_clamps``, ``guard_scalings``). The body frame used for
the workspace and side guards is the one predicted at each leg's touchdown from the command
(the same prediction the planners use for the hips).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planners.base import PlanContext
from planners.workspace import LEFT, LegWorkspace, leg_workspace
from sim import native as sim_native
from sim.exceptions import ConfigError
from sim.geometry import SupportGeometry, convex_hull, support_geometry, support_margin
from sim.terrain import Heightfield


# --------------------------------------------------------------------------- guards
@dataclass(frozen=True)
class GuardConfig:
    """Which guards run and their thresholds."""

    workspace: bool = True
    """Clamp footholds to the kinematic workspace."""
    side: bool = True
    """Keep each leg on its side of the sagittal plane."""
    clearance: bool = True
    """Keep footholds apart."""
    support: bool = True
    """Compute the support-margin scale."""
    reach_margin: float = 0.02
    """The workspace is shrunk by this much (r_max, r_min and the boxes) [m]."""
    side_margin: float = 0.0
    """Smallest |y_body| of a foothold on its own side [m]. 0 (the plane itself): with 0.03 m
    a body standing over the rim of a 0.35 m stone row had no legal foothold left for one
    leg pair, and the guard pushed it off the stone (stones, difficulty 0.5, seeds 0-9:
    7/10 successes with 0.03, 9/10 with 0)."""
    min_clearance: float = 0.08
    """Smallest xy distance between two footholds [m]."""
    support_start: float = -0.05
    """Support margin below which motion and residual are scaled down [m] (negative: a trot
    stands on a segment, whose margin is <= 0)."""
    support_zero: float = -0.20
    """Support margin at which the scale reaches 0 [m]."""
    grid: tuple[int, int, int] = (13, 37, 37)
    """FK samples per joint (hip, thigh, calf) for the workspace."""
    z_bin: float = 0.01
    """Height bin of the workspace boxes [m]."""

    def __post_init__(self) -> None:
        if not self.support_zero < self.support_start:
            raise ConfigError("GuardConfig needs support_zero < support_start")
        if self.reach_margin < 0.0 or self.side_margin < 0.0 or self.min_clearance < 0.0:
            raise ConfigError("GuardConfig margins must be >= 0")


@dataclass(frozen=True, slots=True)
class GuardResult:
    """Guarded footholds and what the guards did."""

    footholds: np.ndarray
    """(4, 3) footholds after the guards, world [m]."""
    residual_scale: float
    """Scale in [0, 1] for the commanded motion and the residual (support guard)."""
    clamps: int
    """Footholds moved by any guard this call (a foothold moved twice counts twice)."""
    scalings: int
    """1 when the support guard scaled (scale < 1), else 0."""
    residual: np.ndarray | None = None
    """The residual times residual_scale (None when none was given)."""
    margin: float = math.nan
    """Support margin of the COM [m] (NaN when the support guard is off)."""
    workspace_clamps: int = 0
    side_clamps: int = 0
    clearance_pushes: int = 0

    @property
    def counters(self) -> dict[str, int]:
        """Counts for FootholdPlan.counters."""
        return {
            "guard_clamps": self.clamps,
            "guard_scalings": self.scalings,
            "guard_workspace": self.workspace_clamps,
            "guard_side": self.side_clamps,
            "guard_clearance": self.clearance_pushes,
        }


_LEG_IDX = np.arange(4)
_UPPER = np.triu(np.ones((4, 4), dtype=bool), 1)
"""The pairs (i, j), i < j, of the four legs."""
_UPPER.setflags(write=False)
_ALL_LEGS = np.ones(4, dtype=bool)
_SIDE_SIGN = np.where(LEFT, 1.0, -1.0)


def guards_for(
    current: SafetyGuards | None, robot: str, cfg: GuardConfig = GuardConfig()
) -> SafetyGuards:
    """`current` if it guards `robot`, else new guards for it (a planner learns its robot from
    the PlanContext, so no planner carries a robot of its own)."""
    if current is not None and current.robot == robot:
        return current
    return SafetyGuards(robot, cfg)


class SafetyGuards:
    """Workspace, side, clearance and support guards for one robot."""

    def __init__(
        self, robot_name: str = "go2", cfg: GuardConfig = GuardConfig(), native: bool = True
    ) -> None:
        self.cfg = cfg
        self.native = native
        """Apply the foothold guards in one compiled call (sim.native's `Guards`, bit for bit
        the Python path) where the module is built and the terrain a heightfield."""
        self.robot = robot_name
        self.workspace = leg_workspace(robot_name, cfg.grid, cfg.z_bin)
        self._shrunk_cache: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._frames_ctx: PlanContext | None = None
        self._frames: tuple[np.ndarray, np.ndarray] = (np.zeros((4, 3)), np.zeros((4, 3, 3)))
        self._native: tuple[object, Any] | None = None
        """(terrain, sim.native's `Guards` on it), built at the first apply on a terrain."""

    def _native_for(self, terrain: object) -> Any | None:
        """sim.native's `Guards` on `terrain` (None where it does not apply: the module not
        built, not a heightfield, or numpy's cos / sin / hypot not libm's on this CPU)."""
        ws, cfg = self.workspace, self.cfg

        def make(module: Any) -> Any:
            if not isinstance(terrain, Heightfield):
                return None
            return module.Guards(
                np.ascontiguousarray(ws.hip, dtype=float).ravel(),
                np.ascontiguousarray(ws.r_min, dtype=float),
                np.ascontiguousarray(ws.r_max, dtype=float),
                np.ascontiguousarray(ws.z_edges, dtype=float),
                np.ascontiguousarray(ws.box_filled, dtype=float).ravel(),
                [bool(v) for v in LEFT],
                cfg.side,
                cfg.workspace,
                cfg.clearance,
                cfg.side_margin,
                cfg.reach_margin,
                cfg.min_clearance,
                np.ascontiguousarray(terrain.heights, dtype=float),
                float(terrain.origin[0]),
                float(terrain.origin[1]),
                float(terrain.resolution),
            )

        self._native = sim_native.bound(self._native, terrain, make)
        return self._native[1]

    def touchdown_frames(self, ctx: PlanContext) -> tuple[np.ndarray, np.ndarray]:
        """Base position (4, 3) and rotation (4, 3, 3) predicted at each leg's touchdown
        (cached for the last context)."""
        if self._frames_ctx is ctx:
            return self._frames
        self._frames_ctx = ctx
        self._frames = self._touchdown_frames(ctx)
        return self._frames

    def _touchdown_frames(self, ctx: PlanContext) -> tuple[np.ndarray, np.ndarray]:
        st, cmd = ctx.state, ctx.command
        t = ctx.time_to_touchdown
        v = cmd.world_velocity(st.rpy[2])
        pos = st.pos[None, :] + t[:, None] * v[None, :]
        pos[:, 2] = st.pos[2]
        a = cmd.yaw_rate * t
        c, s = np.cos(a), np.sin(a)
        Rz = np.zeros((4, 3, 3))
        Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
        return pos, Rz @ st.R

    def feasible(self, ctx: PlanContext, points: np.ndarray, tol: float = 0.005) -> np.ndarray:
        """Whether candidate footholds ``points`` (4, K, 3), world [m] (row n for leg n), pass
        the side and workspace guards with ``tol`` [m] to spare: (4, K) bool. Lets a planner
        search only among footholds the guards would leave alone."""
        cfg = self.cfg
        if not (cfg.side or cfg.workspace):
            return np.ones(points.shape[:2], dtype=bool)
        native = self._native_feasible(ctx, points, tol) if self.native else None
        if native is not None:
            return native
        base, R = self.touchdown_frames(ctx)
        body = (points - base[:, None, :]) @ R  # rows: R^T (p - base)
        ok = np.ones(points.shape[:2], dtype=bool)
        if cfg.side:
            y = body[..., 1] * _SIDE_SIGN[:, None]
            ok &= y >= cfg.side_margin + tol
        if cfg.workspace:
            box, r2_lo, r2_hi = self._shrunk(cfg.reach_margin + tol)
            rel = body - self.workspace.hip[:, None, :]
            ws = self.workspace
            k = ((rel[..., 2] - ws.z_edges[0]) * (1.0 / cfg.z_bin)).astype(np.intp)
            k = np.minimum(np.maximum(k, 0), ws.z_edges.size - 2)
            b = box[_LEG_IDX[:, None], k]  # (4, K, 4)
            x, y = rel[..., 0], rel[..., 1]
            r2 = x * x + y * y + rel[..., 2] ** 2
            ok &= (x >= b[..., 0]) & (x <= b[..., 1]) & (y >= b[..., 2]) & (y <= b[..., 3])
            ok &= (r2 <= r2_hi[:, None]) & (r2 >= r2_lo[:, None])
        return ok

    def _native_feasible(self, ctx: PlanContext, points: np.ndarray, tol: float) -> Any | None:
        """`feasible` in one compiled call (sim.native's `Guards.feasible`, bit for bit), or
        None where it does not apply."""
        st = ctx.state
        ok = (
            st.R.flags.c_contiguous
            and type(points) is np.ndarray
            and points.dtype == np.float64
            and points.ndim == 3
            and points.shape[0] == 4
            and points.shape[1] > 0
            and points.shape[2] == 3
        )
        guards = self._native_for(ctx.terrain) if ok else None
        if guards is None:
            return None
        cmd = ctx.command
        box, r2_lo, r2_hi = self._shrunk(self.cfg.reach_margin + tol)
        return guards.feasible(
            st.pos, st.R, float(st.rpy[2]), float(cmd.vx), float(cmd.vy), float(cmd.yaw_rate),
            np.asarray(ctx.time_to_touchdown, dtype=float), points, tol, box, r2_lo, r2_hi,
            self.cfg.z_bin,
        )  # fmt: skip

    def _shrunk(self, margin: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Workspace boxes shrunk by ``margin`` (not past their middle) and squared radial
        limits, cached per margin."""
        hit = self._shrunk_cache.get(margin)
        if hit is None:
            b = self.workspace.box_filled
            mx, my = 0.5 * (b[..., 0] + b[..., 1]), 0.5 * (b[..., 2] + b[..., 3])
            box = np.stack(
                [
                    np.minimum(b[..., 0] + margin, mx),
                    np.maximum(b[..., 1] - margin, mx),
                    np.minimum(b[..., 2] + margin, my),
                    np.maximum(b[..., 3] - margin, my),
                ],
                axis=-1,
            )
            r_hi = np.maximum(self.workspace.r_max - margin, 0.0)
            r_lo = self.workspace.r_min + margin
            hit = (box, r_lo**2, r_hi**2)
            self._shrunk_cache[margin] = hit
        return hit

    def apply(
        self,
        ctx: PlanContext,
        footholds: np.ndarray,
        residual: np.ndarray | None = None,
        legs: np.ndarray | None = None,
    ) -> GuardResult:
        """Guard ``footholds`` (4, 3), world [m]; scale ``residual`` (any shape) if given.
        ``legs`` (4,) bool: only these footholds are guarded (None: all); the others stay as
        given, and a guarded foothold too close to one of them moves the whole distance."""
        cfg = self.cfg
        out = np.array(footholds, dtype=float, copy=True)
        guarded = _ALL_LEGS if legs is None else np.asarray(legs, dtype=bool)
        if not (guarded.any() or cfg.support):
            res0 = None if residual is None else np.asarray(residual, dtype=float)
            return GuardResult(
                footholds=out, residual_scale=1.0, clamps=0, scalings=0, residual=res0
            )
        native = self._native_apply(ctx, out, guarded) if self.native else None
        out, n_side, n_ws, n_clear = (
            native if native is not None else self._guard_footholds(ctx, out, guarded)
        )
        scale, margin, scalings = 1.0, math.nan, 0
        if cfg.support:
            st = ctx.state
            stance = np.asarray(ctx.contact, dtype=bool)
            margin = support_margin(st.foot_pos[stance, 0:2], st.com[0:2])
            scale = self.support_scale(margin)
            scalings = int(scale < 1.0)
        res = None if residual is None else np.asarray(residual, dtype=float) * scale
        return GuardResult(
            footholds=out,
            residual_scale=scale,
            clamps=n_side + n_ws + n_clear,
            scalings=scalings,
            residual=res,
            margin=margin,
            workspace_clamps=n_ws,
            side_clamps=n_side,
            clearance_pushes=n_clear,
        )

    def _guard_footholds(
        self, ctx: PlanContext, out: np.ndarray, guarded: np.ndarray
    ) -> tuple[np.ndarray, int, int, int]:
        """The side, workspace and clearance guards on ``out`` (4, 3), in place, and the moved
        footholds' heights: (footholds, side, workspace, clearance counts)."""
        cfg = self.cfg
        moved = np.zeros(4, dtype=bool)
        n_side = n_clear = n_ws = 0
        if cfg.side or cfg.workspace:
            base, R = self.touchdown_frames(ctx)
            body = ((out - base)[:, None, :] @ R)[:, 0, :]  # R^T (p - base)
            if cfg.side:
                m = cfg.side_margin
                y = body[:, 1]
                bad = np.where(LEFT, y < m, y > -m) & guarded
                if bad.any():
                    body[bad, 1] = np.where(LEFT[bad], m, -m)
                    n_side = int(bad.sum())
                    moved |= bad
            if cfg.workspace:
                ws = self.workspace
                rel = body - ws.hip
                out_of_reach = ~ws.contains(_LEG_IDX, rel, cfg.reach_margin) & guarded
                if out_of_reach.any():
                    legs = np.flatnonzero(out_of_reach)
                    clamped, changed = ws.clamp(legs, rel[legs], cfg.reach_margin)
                    body[legs] = clamped + ws.hip[legs]
                    n_ws = int(changed.sum())
                    moved[legs[changed]] = True
            if moved.any():
                world = base + (R @ body[:, :, None])[:, :, 0]
                out[moved, 0:2] = world[moved, 0:2]
        if cfg.clearance:
            n_clear, pushed = self._clearance(ctx, out, guarded)
            moved |= pushed
        if moved.any():
            h = np.asarray(ctx.terrain.height(out[moved, 0], out[moved, 1]), dtype=float)
            out[moved, 2] = h + ctx.foot_radius
        return out, n_side, n_ws, n_clear

    def _native_apply(
        self, ctx: PlanContext, out: np.ndarray, guarded: np.ndarray
    ) -> tuple[np.ndarray, int, int, int] | None:
        """`_guard_footholds` in one compiled call (sim.native's `Guards.apply`, bit for bit):
        (footholds,
        side, workspace, clearance counts), or None where it does not apply."""
        st = ctx.state
        if not st.R.flags.c_contiguous:  # numpy's matmul would read it transposed
            return None
        guards = self._native_for(ctx.terrain)
        if guards is None:
            return None
        cmd = ctx.command
        return guards.apply(
            st.pos, st.R, float(st.rpy[2]), float(cmd.vx), float(cmd.vy), float(cmd.yaw_rate),
            np.asarray(ctx.time_to_touchdown, dtype=float), out, guarded, float(ctx.foot_radius),
        )  # fmt: skip

    def support_scale(self, margin: float) -> float:
        """1 above support_start, 0 below support_zero, linear between; 0 for NaN (no stance
        foot: no support polygon, sim.geometry's convention)."""
        if math.isnan(margin):
            return 0.0
        lo, hi = self.cfg.support_zero, self.cfg.support_start
        return float(min(1.0, max(0.0, (margin - lo) / (hi - lo))))

    def _clearance(
        self, ctx: PlanContext, p: np.ndarray, guarded: np.ndarray
    ) -> tuple[int, np.ndarray]:
        """Push footholds closer than min_clearance apart, in place (only the ``guarded``
        legs move: a pair of them symmetrically); (pushes, moved legs)."""
        d_min = self.cfg.min_clearance
        xy = p[:, 0:2]
        diff = xy[:, None, :] - xy[None, :, :]
        dist = np.hypot(diff[..., 0], diff[..., 1])
        moved = np.zeros(4, dtype=bool)
        near = (dist < d_min) & _UPPER & (guarded[:, None] | guarded[None, :])
        if not near.any():
            return 0, moved
        close = np.argwhere(near)
        yaw = ctx.state.rpy[2]
        lateral = np.array([-math.sin(yaw), math.cos(yaw)])  # body +y in the world
        for i, j in close:
            d = xy[i] - xy[j]
            n = float(np.hypot(d[0], d[1]))
            if n < 1e-9:  # coincident: split along the body y axis, left leg to +y
                u = lateral if LEFT[i] or not LEFT[j] else -lateral
            else:
                u = d / n
            if guarded[i] and guarded[j]:
                push = 0.5 * (d_min - n)
                xy[i] += push * u
                xy[j] -= push * u
                moved[i] = moved[j] = True
            elif guarded[i]:
                xy[i] += (d_min - n) * u
                moved[i] = True
            else:
                xy[j] -= (d_min - n) * u
                moved[j] = True
        p[:, 0:2] = xy
        return int(len(close)), moved


__all__ = [
    "LEFT",
    "GuardConfig",
    "GuardResult",
    "LegWorkspace",
    "SafetyGuards",
    "guards_for",
    "SupportGeometry",
    "convex_hull",
    "leg_workspace",
    "support_geometry",
    "support_margin",
]
