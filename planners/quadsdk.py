"""Quad-SDK-style local footstep planner (robomechanics/quad-sdk, local_footstep_planner).

Per leg and touchdown (REFERENCE §3):

1. hip_mid: centre of the minimum enclosing circle of the leg's nominal hip positions over
   its coming stance phase, the base moving with the commanded twist. Under a constant twist
   the hip runs on a circular arc, whose minimum enclosing circle has the chord between the
   stance's first and last hip positions as diameter (arc angle <= pi), or is the arc's own
   circle (arc angle > pi); :func:`min_enclosing_circle` is the general case.
2. h = max(z_base - z_inp(base xy), 0); p_nom = hip_mid + (h/g)(v x w_ref) + sqrt(h/g)(v - v_ref).
3. Search every grid cell within ``search_radius`` of p_nom, keeping p_nom's sub-cell offset
   (as Quad-SDK does); accept trav > ``trav_threshold``; minimise
   |c - p_nom| + prev_weight |c - p_prev| (xy), p_prev = this planner's previous foothold for
   the same touchdown. No valid cell: keep p_nom and count a search failure.
4. z = terrain height at the chosen xy + toe radius; then the workspace / side / clearance
   guards (planners.guards) unless disabled.

The traversability map (planners.traversability) is built once per terrain. One plan() for
the four legs is a handful of numpy calls on (4, K) arrays, K the cells in the search disk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planners.base import FootholdPlan, FootstepPlanner, PlanContext, late_swing
from planners.guards import GuardConfig, SafetyGuards, guards_for
from planners.traversability import TraversabilityConfig, TraversabilityMap, traversability_map
from sim import native as sim_native
from sim.exceptions import ConfigError
from sim.terrain import Heightfield

GUARD_SEARCH_SCOPES = ("all", "invalid_nominal")
"""Valid QuadSDKConfig.guard_search_scope values."""


@dataclass(frozen=True)
class QuadSDKConfig:
    """Quad-SDK local footstep planner parameters (its Go2 values by default)."""

    search_radius: float = 0.25
    """Foothold search radius around the nominal foothold [m]."""
    trav_threshold: float = 0.5
    """A cell is valid when its traversability exceeds this. Quad-SDK's planner uses 0.6 and
    its traversability filter's mask 0.5 (filter_chain.yaml), a comment there saying the two
    must match; the mask's value is used. Measured reason (with Quad-SDK's slope scale 0.4):
    with trav = 0.5 (1 - rough/0.1) + 0.5 (1 - slope/0.4), 0.6 rejects every cell of a clean
    ramp steeper than 18.3 deg (0.32 rad), 0.5 every one steeper than 22.9 deg; at 0.6 every
    search on a 20 deg ramp failed and the planner fell on 4 of 4 validation seeds (slopes
    0.8, seeds 500-503), at 0.5 it walked 4 of 4; stones 0.4 / 0.6 and gaps 0.8 (seeds
    500-502) gave the same outcomes at both."""
    prev_weight: float = 0.5
    """Weight of the distance to the previous plan's foothold in the search cost."""
    gravity: float = 9.81
    """Gravity for the capture-point terms [m/s^2]."""
    toe_radius: float | None = None
    """Foot radius added to the terrain height [m]; None: the PlanContext's foot_radius."""
    ground_clearance: float = 0.07
    """Swing apex above the higher end point (before the toe radius) [m]."""
    hip_clearance: float = 0.10
    """Swing apex stays this far below the hip [m]."""
    max_extension: float = 0.35
    """Swing apex stays at most this far below the hip [m]."""
    guards: bool = True
    """Apply the workspace, side and clearance guards (planners.guards)."""
    guard: GuardConfig = field(default_factory=lambda: GuardConfig(support=False))
    """Guard settings (the support guard is off: this planner has no residual to scale)."""
    traversability: TraversabilityConfig = field(default_factory=TraversabilityConfig)
    """Traversability map filters."""
    same_touchdown_tol: float = 0.02
    """Two plans aim at the same touchdown when their touchdown times differ less [s]."""
    freeze_after: float = 0.5
    """Swing progress in [0, 1] after which a swinging leg's foothold is held while the map
    rejects a cell of its search disk. Quad-SDK replans every touchdown on every solve (1.0);
    the stack's swing reference moves with the foothold weighted by the swing progress, so a
    late jump across a gap drags the foot into it. 0.5 holds the foothold over the second
    half of the swing, but only near a hazard: held everywhere, the footholds stop answering
    a push late in the swing, and the flat family's pushes (validation seeds 500-504,
    difficulty 0.6, 18 N s) put the planner off its course on 3 of 5 seeds, none when it
    replans (Raibert, which replans every tick, 5 of 5)."""
    replan_period: float = 0.01
    """A full replan runs at most this often [s]; calls in between (a 500 Hz caller) return
    the last footholds (the base moves ~4 mm in 10 ms at 0.4 m/s) unless a leg's touchdown
    target has changed (a touchdown happened), which replans at once. A caller at 100 Hz or
    slower gets a full replan on every call."""
    guard_search: bool = True
    """Search only cells that pass the side and workspace guards (when guards are on), so the
    guards never push a chosen foothold off its stone; the search falls back to the guards'
    projection only when no such cell exists."""
    guard_search_scope: str = "invalid_nominal"
    """Which legs the guard-aware search applies to (with guard_search): "all", every leg;
    "invalid_nominal", only a leg whose nominal cell the map rejects. There the search must
    move the foothold anyway and the guard-feasible cells keep a guarded foot on its stone;
    a leg whose nominal cell is valid gets Quad-SDK's own search, and the guards clamp its
    foothold afterwards. Chosen on validation seeds (docs/planners.md): with "all" (the
    default before 2026-12-24) the search moved valid nominal footholds at stair risers,
    where the workspace guard rejects them, and the base drifted sideways. Successes "all" /
    "invalid_nominal", validation seeds 510-519, every family at difficulty 0.25, 0.5, 0.75
    and 1: 162 / 166 of 280 (paired 3 : 7), stairs 26 / 30 (0 : 4), rough 30 / 28 (3 : 1),
    flat 20 / 22, the other families equal. A scratch version of the same rule on seeds
    510-529 at 0.75: stairs 7 / 19 of 20 (0 : 12, p = 0.0005), rough 16 / 13, stones, gaps
    and mixed equal (43 / 52 of 100)."""

    def __post_init__(self) -> None:
        if not self.search_radius > 0.0 or self.prev_weight < 0.0 or self.gravity <= 0.0:
            raise ConfigError("QuadSDKConfig needs search_radius > 0, prev_weight >= 0, g > 0")
        if self.guard_search_scope not in GUARD_SEARCH_SCOPES:
            raise ConfigError(
                f"QuadSDKConfig.guard_search_scope {self.guard_search_scope!r}: "
                f"expected one of {', '.join(GUARD_SEARCH_SCOPES)}"
            )
        if self.replan_period < 0.0:
            raise ConfigError("QuadSDKConfig.replan_period must be >= 0 [s]")
        if not 0.0 <= self.freeze_after <= 1.0:
            raise ConfigError("QuadSDKConfig.freeze_after must lie in [0, 1]")


def swing_apex_quadsdk(
    z_lo: np.ndarray | float,
    z_td: np.ndarray | float,
    hip_z: np.ndarray | float,
    toe_radius: float = 0.022,
    ground_clearance: float = 0.07,
    hip_clearance: float = 0.10,
    max_extension: float = 0.35,
) -> np.ndarray:
    """Quad-SDK's swing apex height [m] (computeSwingApex).

    apex = min(ground_clearance - toe_radius + max(z_lo, z_td), hip_z - hip_clearance), then
    at least hip_z - max_extension. z_lo, z_td: lift-off and touchdown foot heights [m];
    hip_z: hip height [m].
    """
    z_hi = np.maximum(np.asarray(z_lo, dtype=float), np.asarray(z_td, dtype=float))
    hip = np.asarray(hip_z, dtype=float)
    apex = np.minimum(ground_clearance - toe_radius + z_hi, hip - hip_clearance)
    return np.maximum(apex, hip - max_extension)


def min_enclosing_circle(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre (2,) and radius of the smallest circle around ``points`` (n, 2) (Welzl, in its
    iterative form; expected O(n) after a deterministic shuffle)."""
    P = np.asarray(points, dtype=float).reshape(-1, 2)
    if P.shape[0] == 0:
        raise ConfigError("min_enclosing_circle needs at least one point")
    P = P[np.random.default_rng(0).permutation(P.shape[0])]
    eps = 1e-12

    def inside(c: np.ndarray, r: float, p: np.ndarray) -> bool:
        return float(np.hypot(*(p - c))) <= r + 1e-9

    def circle2(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
        c = 0.5 * (a + b)
        return c, float(np.hypot(*(a - c)))

    def circle3(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, float]:
        bx, by = b - a
        cx, cy = c - a
        d = 2.0 * (bx * cy - by * cx)
        if abs(d) < eps:  # collinear: the widest pair
            pairs = [circle2(a, b), circle2(a, c), circle2(b, c)]
            return max(pairs, key=lambda t: t[1])
        ux = (cy * (bx * bx + by * by) - by * (cx * cx + cy * cy)) / d
        uy = (bx * (cx * cx + cy * cy) - cx * (bx * bx + by * by)) / d
        centre = a + np.array([ux, uy])
        return centre, float(math.hypot(ux, uy))

    c, r = P[0].copy(), 0.0
    for i in range(1, P.shape[0]):
        if inside(c, r, P[i]):
            continue
        c, r = P[i].copy(), 0.0
        for j in range(i):
            if inside(c, r, P[j]):
                continue
            c, r = circle2(P[i], P[j])
            for k in range(j):
                if not inside(c, r, P[k]):
                    c, r = circle3(P[i], P[j], P[k])
    return c, r


def hips_under_twist(
    pos_xy: np.ndarray, yaw: float, vx: float, vy: float, yaw_rate: float,
    hips_body: np.ndarray, t: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """World xy (..., 2) of hip points ``hips_body`` (4, 2+) at times ``t`` (..., 4) [s] when
    the base moves from (pos_xy, yaw) with the constant heading-frame twist (vx, vy, yaw_rate)."""
    hx, hy = hips_body[:, 0], hips_body[:, 1]
    if yaw_rate == 0.0:
        lx = t * vx + hx
        ly = t * vy + hy
    else:
        a = yaw_rate * t
        small = np.abs(a) < 1e-9
        a_safe = np.where(small, 1.0, a)
        s_over = np.where(small, 1.0 - a * a / 6.0, np.sin(a) / a_safe)  # sin(a) / a
        c_over = np.where(small, a / 2.0, (1.0 - np.cos(a)) / a_safe)  # (1 - cos a) / a
        # base displacement in the start heading frame: integral of R(w s) v ds
        dx = t * (s_over * vx - c_over * vy)
        dy = t * (c_over * vx + s_over * vy)
        ca, sa = np.cos(a), np.sin(a)
        lx = dx + ca * hx - sa * hy
        ly = dy + sa * hx + ca * hy
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack([pos_xy[0] + c * lx - s * ly, pos_xy[1] + s * lx + c * ly], axis=-1)


_FOUR = np.ones(4, dtype=bool)
_FOUR.setflags(write=False)


class QuadSDKPlanner(FootstepPlanner):
    """Quad-SDK's local footstep planner on a traversability map of the terrain."""

    name = "quadsdk"

    def __init__(self, cfg: QuadSDKConfig = QuadSDKConfig(), native: bool = True) -> None:
        self.cfg = cfg
        self.native = native
        """Compute the nominal footholds in one compiled call where the module is built (bit
        for bit the Python path; the search's switch is `_native_spiral`)."""
        self._nominal_native: tuple[object, Any] | None = None
        """(map, sim.native's `QuadsdkNominal` on it)."""
        self.guards: SafetyGuards | None = None
        """The guards of the robot of the last plan (from PlanContext.robot)."""
        self._terrain: object | None = None
        self._map: TraversabilityMap | None = None
        self._spiral: tuple[np.ndarray, Any, np.ndarray] | None = None
        """The padded layer, sim.native's `Spiral` on it and the padded heights
        (`_native_spiral`)."""
        self.totals: dict[str, int] = {}
        """Counters summed over the trial."""
        self.reset()

    # -- state -------------------------------------------------------------------------------
    def reset(self, seed: int = 0) -> None:
        self._prev = np.full((4, 2), np.nan)
        self._prev_td = np.full(4, -np.inf)
        self._out = np.zeros((4, 3))
        self._last: FootholdPlan | None = None
        self._t_plan = -math.inf
        self.totals = {"search_failures": 0, "guard_clamps": 0, "guard_scalings": 0}

    def traversability(self, terrain) -> TraversabilityMap:
        """The map of ``terrain`` (a Heightfield), built on first use (identity-checked, then
        sha256-cached)."""
        if terrain is not self._terrain or self._map is None:
            self._map = traversability_map(terrain, self.cfg.traversability)
            self._terrain = terrain
            res = self._map.resolution
            rc = self.cfg.search_radius / res
            r = int(math.floor(rc + 1e-9))
            d = np.arange(-r, r + 1)
            di, dj = np.meshgrid(d, d)
            keep = (di**2 + dj**2) <= rc**2 + 1e-9
            di, dj = di[keep], dj[keep]
            order = np.lexsort((np.arctan2(dj, di), di**2 + dj**2))  # spiral order
            self._di, self._dj = di[order], dj[order]
            self._off = np.column_stack([self._di, self._dj]) * res
            self._off_norm = np.hypot(self._off[:, 0], self._off[:, 1])
            self._rc = r
            self._pad = 2 * r + 2
            self._trav_pad = self._map.padded_trav(self._pad)
            self._z_pad = np.pad(self._map.z_inp, self._pad, mode="edge")
        return self._map

    def _native_spiral(self) -> Any:
        """sim.native's `Spiral` on the current padded layer (rebuilt when a subclass or a new
        map replaces the layer), or None when the module is not built."""
        if (
            self._spiral is not None
            and self._spiral[0] is self._trav_pad
            and self._spiral[2] is self._z_pad
        ):
            return self._spiral[1]
        module = sim_native.module()
        tmap = self._map
        if module is None or tmap is None:
            return None
        ny, nx = tmap.shape
        spiral = module.Spiral(
            self._trav_pad, self._z_pad, tmap.origin[0], tmap.origin[1], tmap.resolution, nx,
            ny, self._rc, self._pad, self._di, self._dj, self._off, self._off_norm,
        )  # fmt: skip
        self._spiral = (self._trav_pad, spiral, self._z_pad)
        return spiral

    # -- planning ----------------------------------------------------------------------------
    def nominal(self, ctx: PlanContext) -> np.ndarray:
        """Nominal footholds (4, 3), world [m]: hip_mid + centrifugal + velocity terms, z on
        the terrain plus the toe radius."""
        xy = self._nominal_xy(ctx, self.traversability(ctx.terrain))
        return np.column_stack([xy, self._z(ctx, xy)])

    def _z(self, ctx: PlanContext, xy: np.ndarray) -> np.ndarray:
        terrain = ctx.terrain
        if isinstance(terrain, Heightfield):  # one compiled call, the same heights
            return terrain.height_xy(xy) + self._toe(ctx)
        return np.asarray(terrain.height(xy[:, 0], xy[:, 1]), dtype=float) + self._toe(ctx)

    def _native_nominal(self, tmap: TraversabilityMap) -> Any | None:
        """sim.native's `QuadsdkNominal` on `tmap` (None where it does not apply)."""

        def make(module: Any) -> Any:
            z = np.ascontiguousarray(tmap.z_inp, dtype=float)
            ox, oy = tmap.origin
            return module.QuadsdkNominal(
                z, float(ox), float(oy), float(tmap.resolution), float(self.cfg.gravity)
            )

        self._nominal_native = sim_native.bound(self._nominal_native, tmap, make)
        return self._nominal_native[1]

    def _nominal_xy(self, ctx: PlanContext, tmap: TraversabilityMap) -> np.ndarray:
        st, cmd = ctx.state, ctx.command
        yaw = float(st.rpy[2])
        if abs(cmd.yaw_rate) * ctx.stance_time <= math.pi and self.native:
            nat = self._native_nominal(tmap)
            out = None if nat is None else nat.nominal(
                st.pos, st.vel, yaw, float(cmd.vx), float(cmd.vy), float(cmd.yaw_rate),
                np.asarray(ctx.time_to_touchdown, dtype=float), float(ctx.stance_time),
                ctx.hips_body,
            )  # fmt: skip
            if out is not None:
                return out
        t0 = ctx.time_to_touchdown
        t = np.stack([t0, t0 + ctx.stance_time])  # (2, 4): touchdown and lift-off
        hips = hips_under_twist(st.pos, yaw, cmd.vx, cmd.vy, cmd.yaw_rate, ctx.hips_body, t)
        if abs(cmd.yaw_rate) * ctx.stance_time <= math.pi:
            hip_mid = 0.5 * (hips[0] + hips[1])
        else:  # the arc is longer than half its circle: the MEC is that circle
            hip_mid = np.array(
                [min_enclosing_circle(self._stance_hips(ctx, leg))[0] for leg in range(4)]
            )
        z_ground = float(tmap.inpainted_height(st.pos[0], st.pos[1]))
        h = max(float(st.pos[2]) - z_ground, 0.0)
        g = self.cfg.gravity
        v = st.vel
        w = cmd.yaw_rate
        v_ref = cmd.world_velocity(yaw)
        k = math.sqrt(h / g)
        off_x = (h / g) * (v[1] * w) + k * (v[0] - v_ref[0])
        off_y = (h / g) * (-v[0] * w) + k * (v[1] - v_ref[1])
        return hip_mid + np.array([off_x, off_y])[None, :]

    def _stance_hips(self, ctx: PlanContext, leg: int, n: int = 16) -> np.ndarray:
        """Hip xy (n, 2) of ``leg`` sampled over its coming stance."""
        st, cmd = ctx.state, ctx.command
        t0 = float(ctx.time_to_touchdown[leg])
        t = np.repeat(np.linspace(t0, t0 + ctx.stance_time, n)[:, None], 4, axis=1)
        p = hips_under_twist(
            st.pos, float(st.rpy[2]), cmd.vx, cmd.vy, cmd.yaw_rate, ctx.hips_body, t
        )
        return p[:, leg]

    def search(
        self, p_nom: np.ndarray, p_prev: np.ndarray, ctx: PlanContext | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Best valid xy (4, 2) around ``p_nom`` (4, 2), whether one was found (4,), and whether
        the guard mask changed the choice (4,).

        With ``ctx`` and guard_search, cells the side / workspace guards would move are skipped.
        Needs :meth:`traversability` to have been called for the terrain. Where no guard test
        is due, one compiled call (sim.native's `Spiral.search`, bit for bit the numpy below).
        """
        cfg = self.cfg
        spiral = self._native_spiral() if p_nom.shape == (4, 2) else None
        if spiral is not None:
            k, found, nominal_ok = spiral.search(p_nom, p_prev, cfg.trav_threshold, cfg.prev_weight)
            scoped = ~nominal_ok if cfg.guard_search_scope == "invalid_nominal" else _FOUR
            if ctx is None or self.guards is None or not cfg.guard_search or not scoped.any():
                best = np.where(found[:, None], p_nom + self._off[k], p_nom)
                return best, found, np.zeros(4, dtype=bool)
            cand, cost, valid = spiral.candidates(
                p_nom, p_prev, cfg.trav_threshold, cfg.prev_weight, self._toe(ctx)
            )
            return self._guarded_choice(ctx, p_nom, cand, cost, valid, k, scoped)
        jj, ii = self._disk(p_nom)
        valid = self._trav_pad[jj, ii] > self.cfg.trav_threshold
        rel = self._off[None, :, :] + (p_nom - p_prev)[:, None, :]  # c - p_prev
        cost = self._off_norm[None, :] + self.cfg.prev_weight * np.hypot(rel[..., 0], rel[..., 1])
        cost = np.where(valid, cost, np.inf)
        rows = np.arange(p_nom.shape[0])
        k = np.argmin(cost, axis=1)
        masked = np.zeros(p_nom.shape[0], dtype=bool)
        # the legs the guard-aware search applies to; offset 0 (the spiral's first cell) is
        # the nominal
        scoped = ~valid[:, 0] if self.cfg.guard_search_scope == "invalid_nominal" else ~masked
        if (
            ctx is not None
            and self.guards is not None
            and self.cfg.guard_search
            and scoped.any()  # no guard test when no leg needs it (most plans)
        ):
            cand = np.empty(valid.shape + (3,))
            cand[..., 0:2] = p_nom[:, None, :] + self._off[None, :, :]
            cand[..., 2] = self._z_pad[jj, ii] + self._toe(ctx)
            return self._guarded_choice(ctx, p_nom, cand, cost, valid, k, scoped)
        found = valid[rows, k]
        best = np.where(found[:, None], p_nom + self._off[k], p_nom)
        return best, found, masked

    def _guarded_choice(
        self,
        ctx: PlanContext,
        p_nom: np.ndarray,
        cand: np.ndarray,
        cost: np.ndarray,
        valid: np.ndarray,
        k: np.ndarray,
        scoped: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The guard-aware step of `search`: among the candidates (4, K, 3) the guards leave
        alone, the least `cost` (4, K) for the `scoped` legs (else the unguarded choice `k`)."""
        assert self.guards is not None
        rows = np.arange(p_nom.shape[0])
        ok = self.guards.feasible(ctx, cand)
        k_ok = np.argmin(np.where(ok, cost, np.inf), axis=1)
        have = np.isfinite(cost[rows, k_ok]) & scoped
        masked = have & (k_ok != k)
        k = np.where(have, k_ok, k)
        found = valid[rows, k]
        best = np.where(found[:, None], p_nom + self._off[k], p_nom)
        return best, found, masked

    def _disk(self, p_nom: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row and column indices (4, K) into the padded maps of the search disk of each
        foothold of ``p_nom`` (4, 2). Needs :meth:`traversability` to have been called."""
        tmap = self._map
        assert tmap is not None
        res, (ox, oy) = tmap.resolution, tmap.origin
        ny, nx = tmap.shape
        r = self._rc
        i0 = np.rint((p_nom[:, 0] - ox) / res).astype(np.intp)
        j0 = np.rint((p_nom[:, 1] - oy) / res).astype(np.intp)
        i0 = np.minimum(np.maximum(i0, -r - 1), nx + r)
        j0 = np.minimum(np.maximum(j0, -r - 1), ny + r)
        pad = self._pad
        return j0[:, None] + (self._dj + pad), i0[:, None] + (self._di + pad)

    def hazard_near(self, p_nom: np.ndarray) -> np.ndarray:
        """Whether the search disk of each foothold of ``p_nom`` (4, 2) holds a cell the map
        rejects (4,): a hole, a step edge, too steep or too rough (compiled: sim.native)."""
        spiral = self._native_spiral() if p_nom.shape == (4, 2) else None
        if spiral is not None:
            return spiral.hazard_near(p_nom, self.cfg.trav_threshold)
        jj, ii = self._disk(p_nom)
        return np.any(self._trav_pad[jj, ii] <= self.cfg.trav_threshold, axis=1)

    def swing_apex(self, z_lo, z_td, hip_z, toe_radius: float = 0.022) -> np.ndarray:
        """:func:`swing_apex_quadsdk` with this planner's clearances [m] (for a swing generator
        that wants Quad-SDK's apex; the stack's own swing generator does not use it)."""
        cfg = self.cfg
        return swing_apex_quadsdk(
            z_lo,
            z_td,
            hip_z,
            toe_radius=toe_radius if cfg.toe_radius is None else cfg.toe_radius,
            ground_clearance=cfg.ground_clearance,
            hip_clearance=cfg.hip_clearance,
            max_extension=cfg.max_extension,
        )

    def _toe(self, ctx: PlanContext) -> float:
        return ctx.foot_radius if self.cfg.toe_radius is None else self.cfg.toe_radius

    def plan(self, ctx: PlanContext) -> FootholdPlan:
        td = ctx.state.t + ctx.time_to_touchdown
        same = np.abs(td - self._prev_td) < self.cfg.same_touchdown_tol
        t = float(ctx.state.t)
        if (
            t - self._t_plan < self.cfg.replan_period - 1e-9
            and same.all()
            and ctx.terrain is self._terrain
            and self._last is not None
        ):
            return self._last
        self._t_plan = t
        if self.cfg.guards:
            self.guards = guards_for(self.guards, ctx.robot, self.cfg.guard)
        tmap = self.traversability(ctx.terrain)
        p_nom = self._nominal_xy(ctx, tmap)
        p_prev = np.where(same[:, None], self._prev, p_nom)
        hold = same & late_swing(ctx, self.cfg.freeze_after) & self.hazard_near(p_nom)
        xy, found, masked = self.search(p_nom, p_prev, ctx)
        held = bool(hold.any())  # (most plans hold no leg: the masked writes are then no-ops)
        if held:
            xy[hold] = self._prev[hold]
            found |= hold
            masked &= ~hold
        self._prev = xy
        self._prev_td = td
        footholds = np.empty((4, 3))  # np.column_stack([xy, z]), without its checks
        footholds[:, 0:2] = xy
        footholds[:, 2] = self._z(ctx, xy)
        counters = {"search_failures": int(4 - np.count_nonzero(found))}
        if self.guards is not None:
            guarded = self.guards.apply(ctx, footholds)
            footholds = guarded.footholds
            counters.update(guarded.counters)
            n_mask = int(np.count_nonzero(masked))
            counters["guard_clamps"] += n_mask
            counters["guard_search_masked"] = n_mask
        # A held foothold is the one already sent (guarded then), not re-guarded as the
        # body frame moves: re-guarding walks it off its stone.
        if held:
            footholds[hold] = self._out[hold]
        self._out = footholds.copy()
        for key, n in counters.items():
            self.totals[key] = self.totals.get(key, 0) + n
        self._last = FootholdPlan(footholds=footholds.copy(), counters=dict.fromkeys(counters, 0))
        return FootholdPlan(footholds=footholds, counters=counters)


__all__ = [
    "GUARD_SEARCH_SCOPES",
    "QuadSDKConfig",
    "QuadSDKPlanner",
    "hips_under_twist",
    "min_enclosing_circle",
    "swing_apex_quadsdk",
]
