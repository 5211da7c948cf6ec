"""The candidate cells of a foothold: one grid that the teacher searches and the policy sees.

Around each leg's nominal (Raibert) foothold lies an n x n grid of candidate footholds,
``res`` apart and aligned with the HEADING (rows along heading y, columns along heading x,
like the heightmap patches of policies.features). For each cell the same three numbers feed
both the teacher's label (policies.teacher, ``heading_grid``) and the policy's observation
(policies.features, channels ``safe`` and ``feasible``):

- ``safe``: the teacher's map at the cell (nearest map vertex): 1 off holes, their rims and
  step edges, 0 on them;
- ``feasible``: the side and workspace guards (planners.guards.SafetyGuards.feasible) leave
  the cell alone, the foot sphere on the map's height there;
- ``height``: the map's height at the cell [m].

The teacher moves a foot to the nearest safe and feasible cell of the search disk (cost =
distance), ties broken in the heading frame: forward first, then outward (away from the
body's centre line). Quad-SDK's search breaks ties by the WORLD angle of its world-aligned
grid, which made the label a function of the yaw and of where the world grid falls: of 4,633
large labelled legs on stones 0.4-0.8, 1,649 differed from the nearest safe cell of a
heading-aligned view (a forward and a backward cell at the same distance, or a cell the
rotation moved), and a regressor that cannot tell a tie averages the two cells back onto the
edge. On this grid the label is a function of what the policy sees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sim.exceptions import ConfigError

if TYPE_CHECKING:
    from planners.base import PlanContext
    from policies.teacher import TeacherPlanner

_OUTWARD = np.array([1.0, -1.0, 1.0, -1.0])
"""+1 where heading +y points away from the body (left legs FL, RL), -1 for the right legs."""
_TIE = 1e-4
"""Weight of the tie-break terms [m]: far below the grid spacing, so it orders only ties."""


@dataclass(frozen=True)
class CellConfig:
    """The candidate grid."""

    n: int = 13
    """Cells per side (odd: the centre is the nominal foothold)."""
    res: float = 0.04
    """Spacing [m] (the traversability map's resolution)."""
    radius: float = 0.25
    """The search disk's radius [m] (Quad-SDK's search radius; the action box is ±0.25 m)."""

    def __post_init__(self) -> None:
        if self.n < 1 or self.n % 2 == 0:
            raise ConfigError(f"CellConfig.n must be odd and >= 1, got {self.n}")
        if not (self.res > 0.0 and self.radius > 0.0):
            raise ConfigError("CellConfig.res and radius must be > 0")


class CellGrid:
    """Offsets of the candidate cells and the teacher's cost over them."""

    def __init__(self, cfg: CellConfig = CellConfig()) -> None:
        self.cfg = cfg
        s = (np.arange(cfg.n) - cfg.n // 2) * cfg.res
        lx, ly = np.meshgrid(s, s)  # rows along heading y, columns along heading x
        self.offsets = np.column_stack([lx.ravel(), ly.ravel()])
        """(K, 2) heading-frame offsets [m], row-major."""
        self.dist = np.hypot(self.offsets[:, 0], self.offsets[:, 1])
        self.disk = self.dist <= cfg.radius + 1e-9
        """(K,) cells inside the search disk."""
        self.centre = (cfg.n * cfg.n) // 2
        ang = np.arctan2(self.offsets[:, 1], self.offsets[:, 0])
        back = 0.5 * (1.0 - np.cos(ang)) * (self.dist > 0)
        side = np.sin(ang) * (self.dist > 0)
        # (4, K): distance, then forward, then outward
        self.cost = (
            self.dist[None, :] + _TIE * back[None, :] - 0.1 * _TIE * _OUTWARD[:, None] * side
        )

    @property
    def size(self) -> int:
        """Cells per leg."""
        return self.cfg.n * self.cfg.n

    def world(self, nominal_xy: np.ndarray, yaw: float) -> np.ndarray:
        """World xy (4, K, 2) of every leg's cells around ``nominal_xy`` (4, 2)."""
        c, s = math.cos(yaw), math.sin(yaw)
        ox, oy = self.offsets[:, 0], self.offsets[:, 1]
        wx = nominal_xy[:, 0:1] + (c * ox - s * oy)[None, :]
        wy = nominal_xy[:, 1:2] + (s * ox + c * oy)[None, :]
        return np.stack([wx, wy], axis=-1)

    def choose(
        self, safe: np.ndarray, feasible: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The teacher's cell per leg (4,) from masks (4, K): the cheapest safe and feasible
        cell of the disk, else the cheapest safe one; the centre where the centre is safe.
        Also whether a safe cell was found (4,) and whether feasibility changed the choice."""
        valid = safe & self.disk[None, :]
        ok = valid & feasible
        inf = np.inf
        k_valid = np.argmin(np.where(valid, self.cost, inf), axis=1)
        k_ok = np.argmin(np.where(ok, self.cost, inf), axis=1)
        have_ok = ok.any(axis=1)
        k = np.where(have_ok, k_ok, k_valid)
        found = valid.any(axis=1)
        masked = have_ok & (k_ok != k_valid)
        centre_safe = safe[:, self.centre]
        k = np.where(centre_safe, self.centre, k)
        found |= centre_safe
        masked &= ~centre_safe
        return k, found, masked


@dataclass(frozen=True)
class CellView:
    """The cells of one context: world xy (4, K, 2) and the three channels (4, K)."""

    xy: np.ndarray
    safe: np.ndarray
    feasible: np.ndarray
    height: np.ndarray


def cell_view(
    teacher: TeacherPlanner, ctx: PlanContext, nominal_xy: np.ndarray, grid: CellGrid
) -> CellView:
    """The cells of ``grid`` around ``nominal_xy`` (4, 2) on ``teacher``'s map of
    ``ctx.terrain`` (built on first use) and through its guards (for ``ctx.robot``)."""
    teacher.prepare(ctx)
    xy = grid.world(nominal_xy, float(ctx.state.rpy[2]))
    safe, z = teacher.lookup(xy)
    if teacher.guards is not None:
        cand = np.concatenate([xy, (z + teacher.toe(ctx))[..., None]], axis=-1)
        feasible = teacher.guards.feasible(ctx, cand)
    else:
        feasible = np.ones(safe.shape, dtype=bool)
    return CellView(xy=xy, safe=safe, feasible=feasible, height=z)


__all__ = ["CellConfig", "CellGrid", "CellView", "cell_view"]
