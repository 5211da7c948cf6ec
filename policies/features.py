"""Observation of the residual footstep policy (seed 000 §3.3.2).

One flat float32 vector, every planar quantity in the HEADING frame (world frame rotated by
-yaw about z, so +x is where the base faces):

=========  ====  ==========================================================================
name       size  content
=========  ====  ==========================================================================
vel        2     planar base velocity (v_x, v_y) [m/s] (the base origin's velocity stands in
                 for the COM's: RobotState carries no COM velocity)
yaw        2     (sin psi, cos psi) of the base yaw psi
goal       2     unit goal direction: the commanded planar velocity's direction, or the
                 course direction (world +x) when the command is (almost) zero
feet       8     planar foot positions relative to the COM, (x, y) per leg FL FR RL RR [m]
phase      8     (``phase`` variant, the default) per leg the scheduled contact (1 stance, 0
                 swing), then per leg the time to its next touchdown over the gait cycle
patches    4 n²  (terrain variant only) n x n heightmap per leg, ``patch_res`` apart,
                 centred on the leg's nominal (Raibert) foothold and aligned with the
                 heading, minus the height of the ground under that foot now [m],
                 clipped to ±``patch_clip``; rows along heading y, columns along heading x.
                 With ``cells``, 4 x 3 n²: per leg its heights, then the ``safe`` and
                 ``feasible`` masks (0 / 1) of the same n x n points, the candidate cells
                 of policies.cells that the teacher searches
=========  ====  ==========================================================================

The blind variant (``ObsConfig(terrain=False)``) drops the patches. The gait phase is not in
the seed's list; it is on by default because where a foothold can still move depends on it
(the teacher, policies.teacher, holds a swing foothold over the second half of the swing).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from planners.base import PlanContext
from policies.cells import CellConfig, CellGrid, cell_view
from sim.exceptions import ConfigError
from sim.state import Command, RobotState

if TYPE_CHECKING:
    from policies.teacher import TeacherPlanner

OBS_BOUND = 10.0
"""Every observation entry is clipped to ±OBS_BOUND (the observation space's box)."""


@dataclass(frozen=True)
class ObsConfig:
    """What the policy observes."""

    terrain: bool = True
    """Include the heightmap patches (False: the blind variant)."""
    phase: bool = True
    """Include the gait phase (scheduled contact and time to touchdown per leg)."""
    patch_n: int = 9
    """Heightmap samples per side of each leg's patch (odd: the centre is the foothold); 9
    at 0.05 m see ±0.2 m around it, most of the ±0.25 m residual box."""
    patch_res: float = 0.05
    """Spacing of the heightmap samples [m]."""
    patch_clip: float = 0.4
    """Relative heights are clipped to ±patch_clip [m] (gaps are 0.3 m deep)."""
    min_goal_speed: float = 1e-3
    """Below this commanded planar speed [m/s] the goal is the course direction (world +x)."""
    cells: bool = False
    """Add the candidate cells' safe and feasible masks to each leg's patch (the patch grid
    is then the teacher's candidate grid, policies.cells: the teacher's label is a function
    of what the policy sees). False for the checkpoints trained before them."""

    def __post_init__(self) -> None:
        if self.patch_n < 1 or self.patch_n % 2 == 0:
            raise ConfigError(f"ObsConfig.patch_n must be odd and >= 1, got {self.patch_n}")
        if not (self.patch_res > 0.0 and self.patch_clip > 0.0):
            raise ConfigError("ObsConfig.patch_res and patch_clip must be > 0")
        if self.cells and not self.terrain:
            raise ConfigError("ObsConfig.cells needs terrain=True")

    @property
    def channels(self) -> int:
        """Maps per leg in the patches block (heights; with ``cells`` also safe, feasible)."""
        return 3 if self.cells else 1

    def cell_grid(self) -> CellGrid:
        """The candidate grid of the patches (policies.cells)."""
        return _grid(CellConfig(n=self.patch_n, res=self.patch_res))

    @property
    def layout(self) -> dict[str, slice]:
        """Slice of each named block in the observation vector."""
        sizes = {"vel": 2, "yaw": 2, "goal": 2, "feet": 8}
        if self.phase:
            sizes["phase"] = 8
        if self.terrain:
            sizes["patches"] = 4 * self.channels * self.patch_n**2
        out: dict[str, slice] = {}
        k = 0
        for name, n in sizes.items():
            out[name] = slice(k, k + n)
            k += n
        return out

    @property
    def size(self) -> int:
        """Length of the observation vector."""
        return 14 + 8 * self.phase + (4 * self.channels * self.patch_n**2 if self.terrain else 0)


@functools.lru_cache(maxsize=8)
def _grid(cfg: CellConfig) -> CellGrid:
    return CellGrid(cfg)


def to_heading(xy: np.ndarray, yaw: float) -> np.ndarray:
    """World planar vectors (..., 2) expressed in the heading frame of ``yaw`` [rad]."""
    c, s = math.cos(yaw), math.sin(yaw)
    x, y = xy[..., 0], xy[..., 1]
    return np.stack([c * x + s * y, -s * x + c * y], axis=-1)


def goal_direction(state: RobotState, command: Command, min_speed: float = 1e-3) -> np.ndarray:
    """Unit goal direction (2,), world frame: the commanded velocity's direction, or +x."""
    v = command.world_velocity(float(state.rpy[2]))[0:2]
    n = float(np.hypot(v[0], v[1]))
    if n < min_speed:
        return np.array([1.0, 0.0])
    return v / n


def _patches(terrain: Any, nominal: np.ndarray, half: float, n: int, yaw: float) -> np.ndarray:
    """(4, n, n) height patches around the nominal footholds: the terrain's `patches` in one
    query where it has it (sim.terrain.Heightfield), else `patch` leg by leg."""
    many = getattr(terrain, "patches", None)
    if many is not None:
        return np.asarray(many(nominal[:, 0:2], half, n, yaw), dtype=float)
    return np.stack(
        [
            np.asarray(terrain.patch(float(p[0]), float(p[1]), half, n, yaw), dtype=float)
            for p in nominal
        ]
    )


def observe(
    ctx: PlanContext,
    nominal: np.ndarray,
    cfg: ObsConfig = ObsConfig(),
    cells: TeacherPlanner | None = None,
) -> np.ndarray:
    """Observation (cfg.size,) float32 at ``ctx`` with nominal footholds ``nominal`` (4, 3);
    with ``cfg.cells``, ``cells`` is the teacher whose map and guards give the masks."""
    st = ctx.state
    yaw = float(st.rpy[2])
    parts = [
        to_heading(st.vel[0:2], yaw),
        np.array([math.sin(yaw), math.cos(yaw)]),
        to_heading(goal_direction(st, ctx.command, cfg.min_goal_speed), yaw),
        to_heading(st.foot_pos[:, 0:2] - st.com[None, 0:2], yaw).ravel(),
    ]
    if cfg.phase:
        cycle = max(ctx.stance_time + ctx.swing_time, 1e-9)
        parts.append(np.asarray(ctx.contact, dtype=float))
        parts.append(np.asarray(ctx.time_to_touchdown, dtype=float) / cycle)
    if cfg.terrain:
        half = 0.5 * (cfg.patch_n - 1) * cfg.patch_res
        ground = st.foot_pos[:, 2] - ctx.foot_radius
        view = None
        if cfg.cells:
            if cells is None:
                raise ConfigError("observe: ObsConfig.cells needs the teacher (cells=...)")
            view = cell_view(cells, ctx, np.asarray(nominal)[:, 0:2], cfg.cell_grid())
        rel = np.clip(
            _patches(ctx.terrain, np.asarray(nominal), half, cfg.patch_n, yaw)
            - ground[:, None, None],
            -cfg.patch_clip,
            cfg.patch_clip,
        )
        for leg in range(4):
            parts.append(rel[leg].ravel())
            if view is not None:
                parts.append(view.safe[leg].astype(float))
                parts.append(view.feasible[leg].astype(float))
    obs = np.concatenate(parts)
    obs = np.nan_to_num(obs, nan=0.0, posinf=OBS_BOUND, neginf=-OBS_BOUND)
    return np.clip(obs, -OBS_BOUND, OBS_BOUND).astype(np.float32)


__all__ = ["OBS_BOUND", "ObsConfig", "goal_direction", "observe", "to_heading"]
