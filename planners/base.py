"""The footstep-planner interface.

A planner sees the robot state, the terrain (through the height-query API only), the gait
timing and the command, and returns one foothold (x, y, z) per leg: the leg's NEXT touchdown
point (for a leg in stance, the touchdown after its next swing). Planners know nothing of the
MPC or WBC that consume the footholds.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from sim.state import Command, RobotState


class TerrainQuery(Protocol):
    """What a planner may ask of the terrain (sim.terrain.Heightfield implements it)."""

    def height(self, x, y): ...

    def patch(self, x: float, y: float, half_size: float, n: int, yaw: float = 0.0): ...

    def normal(self, x, y): ...


@dataclass(frozen=True, slots=True)
class PlanContext:
    """Everything a planner may use at one control tick."""

    state: RobotState
    terrain: TerrainQuery
    command: Command
    contact: np.ndarray
    """(4,) scheduled contact."""
    time_to_touchdown: np.ndarray
    """(4,) time until each leg's next touchdown [s]."""
    stance_time: float
    """Stance duration [s]."""
    swing_time: float
    """Swing duration [s]."""
    hips_body: np.ndarray
    """(4, 3) nominal foot positions under the hips, base frame [m]."""
    body_height: float
    """Nominal base height above the terrain [m]."""
    foot_radius: float
    """Foot sphere radius [m]: a foothold is the sphere centre, radius above the surface."""
    robot: str = "go2"
    """Robot registry name (sim.robot.ROBOTS): the guards read its kinematics."""


class GaitTimingLike(Protocol):
    """Gait timing as the low level reports it (controllers.stack.GaitTiming)."""

    @property
    def contact(self) -> np.ndarray: ...

    @property
    def time_to_touchdown(self) -> np.ndarray: ...

    @property
    def stance_time(self) -> float: ...

    @property
    def swing_time(self) -> float: ...


def make_context(
    state: RobotState,
    terrain: TerrainQuery,
    command: Command,
    timing: GaitTimingLike,
    hips_body: np.ndarray,
    body_height: float,
    foot_radius: float,
    robot: str = "go2",
) -> PlanContext:
    """The PlanContext of one tick (the same for the benchmark and the policy's env)."""
    return PlanContext(
        state=state,
        terrain=terrain,
        command=command,
        contact=timing.contact,
        time_to_touchdown=timing.time_to_touchdown,
        stance_time=timing.stance_time,
        swing_time=timing.swing_time,
        hips_body=hips_body,
        body_height=body_height,
        foot_radius=foot_radius,
        robot=robot,
    )


@dataclass(frozen=True, slots=True)
class FootholdPlan:
    """Next touchdown point of each leg (4, 3), world [m], and planner counters."""

    footholds: np.ndarray
    residual: np.ndarray = field(default_factory=lambda: np.zeros((4, 3)))
    """Correction added to the prior (residual planner), world [m]."""
    counters: dict[str, int] = field(default_factory=dict)
    """Per-tick event counts (guard clamps, failed searches...)."""


class FootstepPlanner(ABC):
    """Maps a PlanContext to a FootholdPlan."""

    name: str = "?"

    def reset(self, seed: int = 0) -> None:  # noqa: B027 - optional hook
        """Forget any per-trial state."""

    @abstractmethod
    def plan(self, ctx: PlanContext) -> FootholdPlan: ...


def yaw_rotation(yaw: float) -> np.ndarray:
    """2-D rotation matrix of `yaw`."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def late_swing(ctx: PlanContext, after: float) -> np.ndarray:
    """(4,) legs in swing whose swing progress (0 at lift-off, 1 at touchdown) is >= after."""
    swing = max(ctx.swing_time, 1e-9)
    contact = np.asarray(ctx.contact, dtype=bool).tolist()
    ttd = np.asarray(ctx.time_to_touchdown, dtype=float).tolist()
    # per leg in Python floats: the array expression's operations, a third of its cost
    return np.array([not c and 1.0 - t / swing >= after for c, t in zip(contact, ttd, strict=True)])


def predicted_hips(ctx: PlanContext) -> np.ndarray:
    """World xy (4, 2) of each leg's nominal foot point under its hip at touchdown time,
    predicting the base motion with the commanded velocity and yaw rate."""
    st, cmd = ctx.state, ctx.command
    yaw = st.rpy[2]
    t = ctx.time_to_touchdown
    yaw_td = yaw + cmd.yaw_rate * t
    v_w = cmd.world_velocity(yaw)[0:2]
    base_td = st.pos[None, 0:2] + t[:, None] * v_w[None, :]
    c, s = np.cos(yaw_td), np.sin(yaw_td)
    hx, hy = ctx.hips_body[:, 0], ctx.hips_body[:, 1]
    return base_td + np.stack([c * hx - s * hy, s * hx + c * hy], axis=1)
