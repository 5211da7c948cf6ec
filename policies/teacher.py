"""The analytic teacher of the residual policy: Quad-SDK's foothold search around Raibert.

The residual policy starts from imitation (policies.imitation) and is then trained by PPO.
Its teacher is the smallest terrain-aware correction of the Raibert prior: Quad-SDK's local
spiral search (planners.quadsdk: guard-aware cells, the foothold held over the second half
of a swing) run around the RAIBERT footholds instead of Quad-SDK's own nominal, for the
legs whose Raibert foothold is in or on the rim of a hole or on a step edge; the other legs
keep it, so the teacher's residual is 0 on safe ground. No previous-foothold hysteresis by default
(prev_weight 0): the label is then a function of what the policy observes (after one DAgger
round the student's squared error on the labels above 0.2 in magnitude, mean magnitude about
0.45, was 0.116 with hysteresis and 0.073 without), and the teacher as the residual crosses
gaps at difficulty 0.6-0.8 either way (4/4).

``TeacherPlanner`` is that planner; ``teacher_action`` turns its footholds into the policy's
normalised action (heading frame, divided by the action scale, clipped to [-1, 1]). The
teacher reads the traversability map, which the policy never sees: the policy observes only
its heightmap patches.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage

from planners.base import PlanContext
from planners.guards import guards_for
from planners.quadsdk import QuadSDKConfig, QuadSDKPlanner
from planners.raibert import RaibertConfig, RaibertPlanner
from planners.traversability import TraversabilityMap
from policies.cells import CellGrid

_DEFAULT_GRID = CellGrid()

if TYPE_CHECKING:
    from planners.residual import ActionConfig


class TeacherPlanner(QuadSDKPlanner):
    """Quad-SDK's spiral search around the Raibert footholds (see the module docstring)."""

    name = "teacher"
    rim_cells: int = 1
    """Vertices around a hole that count as its rim (the foot sphere's radius is 0.022 m,
    the grid 0.04 m)."""

    def __init__(
        self,
        cfg: QuadSDKConfig | None = None,
        prior: RaibertConfig | None = None,
        grid: CellGrid | None = _DEFAULT_GRID,
    ) -> None:
        self.prior = RaibertPlanner(prior or RaibertConfig())
        self.grid = grid
        """The heading-aligned candidate cells searched (policies.cells); None: Quad-SDK's
        world-aligned disk and its world-angle tie-break (the teacher of residual_v4)."""
        super().__init__(cfg or QuadSDKConfig(prev_weight=0.0, guard_search_scope="all"))

    step_edges: bool = True
    """Step vertices (the map's edge layer: a 3 x 3 height span above 5 cm) farther than
    ``hole_clear`` vertices from a hole are invalid too: the last vertex before a stair
    riser, top or bottom. With seeded stair positions Raibert fell on 3/6 stairs trials at
    difficulty 0.6-0.8 (seeds 0-2) and this teacher as the residual on 0/6 (without the
    step edges: the teacher of residual_v3, which made no correction on stairs)."""
    hole_clear: int = 3
    """Step vertices this close to a hole belong to its rim (``rim_cells`` handles them)."""

    def traversability(self, terrain) -> TraversabilityMap:
        """The map of ``terrain``; the search accepts every cell farther than ``rim_cells``
        vertices from a hole and, with ``step_edges``, off the step vertices. Slope and
        roughness do not count: Raibert walks 20° ramps that Quad-SDK's threshold rejects
        everywhere."""
        fresh = terrain is not self._terrain or self._map is None
        tmap = super().traversability(terrain)
        if fresh:
            bad = ndimage.binary_dilation(tmap.hole, iterations=self.rim_cells)
            if self.step_edges:
                near_hole = ndimage.binary_dilation(tmap.hole, iterations=self.hole_clear)
                bad |= tmap.edge & ~near_hole
            safe = (~bad).astype(np.float64)
            self._trav_pad = np.pad(safe, self._pad, mode="constant", constant_values=0.0)
        return tmap

    def _nominal_xy(self, ctx: PlanContext, tmap: TraversabilityMap) -> np.ndarray:
        return self.prior.nominal(ctx)[:, 0:2]

    def prepare(self, ctx: PlanContext) -> None:
        """Build the map of ``ctx.terrain`` and the guards of ``ctx.robot`` if not yet done."""
        if self.cfg.guards:
            self.guards = guards_for(self.guards, ctx.robot, self.cfg.guard)
        self.traversability(ctx.terrain)

    def lookup(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Whether each point of ``xy`` (..., 2) is a safe cell (nearest map vertex), and the
        map's height there [m]. Needs :meth:`traversability` to have been called."""
        tmap = self._map
        assert tmap is not None
        res, (ox, oy) = tmap.resolution, tmap.origin
        ny, nx = self._trav_pad.shape
        i = np.clip(np.rint((xy[..., 0] - ox) / res).astype(np.intp) + self._pad, 0, nx - 1)
        j = np.clip(np.rint((xy[..., 1] - oy) / res).astype(np.intp) + self._pad, 0, ny - 1)
        return self._trav_pad[j, i] > 0.5, self._z_pad[j, i]

    def toe(self, ctx: PlanContext) -> float:
        """The foot sphere's radius the footholds' heights add [m]."""
        return self._toe(ctx)

    def search(
        self, p_nom: np.ndarray, p_prev: np.ndarray, ctx: PlanContext | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """On the heading grid (``grid``, the default): the cheapest safe cell of
        policies.cells, feasible for the guards where one is; without it Quad-SDK's search.
        Only for the legs whose Raibert foothold is on an invalid cell (in or
        on the rim of a hole, on a step edge); the others keep it (the guard-aware search
        would otherwise move footholds the workspace guard clamps, e.g. on 13 cm stairs,
        where that made the teacher fall 2/2 while Raibert through the same guards walks)."""
        if self.grid is not None:
            return self._grid_search(p_nom, ctx)
        best, found, masked = super().search(p_nom, p_prev, ctx)
        tmap = self._map
        assert tmap is not None
        res, (ox, oy) = tmap.resolution, tmap.origin
        i = np.rint((p_nom[:, 0] - ox) / res).astype(np.intp) + self._pad
        j = np.rint((p_nom[:, 1] - oy) / res).astype(np.intp) + self._pad
        ny, nx = self._trav_pad.shape
        safe = self._trav_pad[np.clip(j, 0, ny - 1), np.clip(i, 0, nx - 1)] > 0.5
        best[safe] = p_nom[safe]
        found[safe] = True
        masked[safe] = False
        return best, found, masked

    def _grid_search(
        self, p_nom: np.ndarray, ctx: PlanContext | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        grid = self.grid
        assert grid is not None
        yaw = float(ctx.state.rpy[2]) if ctx is not None else 0.0
        xy = grid.world(p_nom, yaw)
        safe, z = self.lookup(xy)
        if ctx is not None and self.guards is not None and self.cfg.guard_search:
            cand = np.concatenate([xy, (z + self._toe(ctx))[..., None]], axis=-1)
            feasible = self.guards.feasible(ctx, cand)
        else:
            feasible = np.ones(safe.shape, dtype=bool)
        k, found, masked = grid.choose(safe, feasible)
        best = xy[np.arange(len(k)), k]
        best[~found] = p_nom[~found]
        return best, found, masked


def teacher_action(
    footholds: np.ndarray, nominal: np.ndarray, yaw: float, action: ActionConfig
) -> np.ndarray:
    """Normalised action (12,) in [-1, 1] that moves ``nominal`` (4, 3) onto ``footholds``
    (4, 3) in x and y (heading frame, through ``action``'s scale and dead zone); z residual 0."""
    d = np.asarray(footholds, dtype=float)[:, 0:2] - np.asarray(nominal, dtype=float)[:, 0:2]
    c, s = math.cos(yaw), math.sin(yaw)
    heading = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    return action.action(heading)


__all__ = ["TeacherPlanner", "teacher_action"]
