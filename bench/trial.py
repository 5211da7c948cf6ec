"""Run one trial and print its row as JSON.

    python -m bench.trial --planner raibert --terrain flat --difficulty 0 --seed 0 \
        --duration 20 --vx 0.5 [--vy 0.3] [--yaw-rate 0.5] [--path square|circle|figure8] \
        [--faults calf_loss,push]

The benchmark suite calls `run_trial` for every trial of its grid: the row printed here is
the row it records.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bench.course import CommandCourse
from bench.observers import CoreMetrics, Observer
from bench.spec import GAIT_NAMES, PATH_NAMES, TrialSpec
from controllers.path import PathFollower, make_path
from controllers.stack import LocomotionStack, StackConfig
from planners import LEARNED_PLANNERS, PLANNERS, make_planner
from planners.base import PlanContext, make_context
from sim.exceptions import ConfigError, StepbenchError
from sim.faults import FAULTS, Course, FaultInjector
from sim.start import start_pose as seeded_start_pose
from sim.state import Command
from sim.terrain import Heightfield, load_npy
from sim.terrain_families import TerrainConfig, make_terrain
from sim.world import MAX_TILT, MIN_BASE_CLEARANCE, World, WorldConfig, has_fallen

OUTCOMES = (
    "success",
    "fall",
    "diverged",
    "solver_failure",
    "off_course",
    "no_progress",
    "crashed",
    "timeout",
)
SOLVER_FAILURE_TICKS = 50
"""Consecutive WBC failures (fallback to damping) that end a trial as solver_failure."""
COURSE_EDGE = 0.6
"""A robot this close to the field's edge has reached the end of the course [m]: the trial
ends there and is scored on the commanded distance up to that moment."""
PLAN_EVERY = 5
"""Simulation ticks between planner calls (100 Hz; Quad-SDK's local planner runs slower)."""
SUCCESS_PROGRESS = 0.8
"""Fraction of the commanded distance, measured along the commanded motion, that a success
must cover (less is `no_progress`)."""
MAX_CROSS_TRACK = 0.5
"""Largest lateral (cross-track) deviation from the commanded course, and largest distance
behind the start, before the trial ends as `off_course` [m]."""
COURSE_EVERY = 5
"""Simulation ticks between two course measurements (progress, cross-track) [ticks]."""


def start_pose(spec: TrialSpec) -> tuple[tuple[float, float], float]:
    """Seeded start (xy, yaw) of a trial (sim.start.start_pose of its seed: every seed of
    every family, flat included, is a different trial); path trials start on the path."""
    if spec.path is not None:
        return (0.0, 0.0), 0.0
    return seeded_start_pose(spec.seed)


@dataclass
class TrialContext:
    """What observers can see while a trial runs."""

    spec: TrialSpec
    world: World
    stack: LocomotionStack
    follower: PathFollower | None
    course: CommandCourse | None = None
    """The commanded course of a velocity-mode trial (None for path trials)."""
    extras: dict[str, Any] = field(default_factory=dict)


def terrain_for(spec: TrialSpec) -> Heightfield:
    """The trial's heightfield (sized to the path for path trials)."""
    if spec.terrain_file is not None:
        return load_npy(spec.terrain_file, float(spec.terrain_resolution or 0.0))
    cfg = TerrainConfig()
    if spec.path is None and spec.vy != 0.0:
        # Lateral walking: widen the field to the lateral distance the command covers.
        cfg = TerrainConfig(width=2 * (abs(spec.vy) * spec.duration + 1.5))
    if spec.path is not None:
        pts = make_path(spec.path)
        ymax = float(np.abs(pts[:, 1]).max()) + 1.5
        cfg = TerrainConfig(
            width=2 * ymax,
            pad_start=float(pts[:, 0].min()) - 1.5,
            length=float(pts[:, 0].max()) + 1.5 - cfg.pad_end,
        )
    return make_terrain(spec.terrain, spec.difficulty, spec.seed, cfg)


def _off_course(ctx: TrialContext, state) -> bool:
    """Farther than MAX_CROSS_TRACK from the commanded course, sideways or behind the start."""
    if ctx.follower is not None:
        return abs(ctx.follower.cross_track) > MAX_CROSS_TRACK
    assert ctx.course is not None
    along, cross = ctx.course.measure(float(state.pos[0]), float(state.pos[1]))
    return abs(cross) > MAX_CROSS_TRACK or along < -MAX_CROSS_TRACK


def _plan_context(
    state, terrain: Heightfield, cmd: Command, stack: LocomotionStack, body_h: float
) -> PlanContext:
    return make_context(
        state, terrain, cmd, stack.timing(state.t), stack.hips_body, body_h, stack.foot_radius
    )


def run_trial(
    spec: TrialSpec,
    *,
    stack_cfg: StackConfig | None = None,
    observers: Sequence[Observer] = (),
    planner_factory: Callable[[TrialSpec], Any] | None = None,
    setup: Callable[[TrialContext], None] | None = None,
    drive: Callable[[Command], Command] | None = None,
) -> dict[str, Any]:
    """Simulate one trial; return its row (outcome + metrics). Never raises on a fall.

    setup: called with the trial context once the world, stack and planner exist (tools use
    it to instrument a trial, e.g. bench.perf records the controllers' inputs).
    drive: maps the trial's command to the one given to the planner and the stack (tests
    use it to make the robot do something other than what it is scored against); the
    scoring always uses the spec's command.
    """
    spec.validate(tuple(PLANNERS))
    wall0 = time.perf_counter()
    terrain = terrain_for(spec)
    world = World(terrain, WorldConfig())
    xy0, yaw0 = start_pose(spec)
    state = world.reset(world.stand_configuration(xy0, yaw0))
    faults = FaultInjector.for_trial(
        spec.faults, spec.rng, Course(tuple(state.pos[0:2]), terrain.extent), world.dt
    )
    faults.start(world)
    cfg = stack_cfg or StackConfig(gait=spec.gait)
    stack = LocomotionStack(world.robot, world.dt, cfg)
    if planner_factory is not None:
        planner = planner_factory(spec)
    else:
        learned = spec.checkpoint and spec.planner in LEARNED_PLANNERS
        opts = {"checkpoint": spec.checkpoint} if learned else {}
        planner = make_planner(spec.planner, **opts)
    planner.reset(spec.seed)
    follower = PathFollower(make_path(spec.path)) if spec.path else None
    if follower is not None:
        follower.cfg = follower.cfg.__class__(speed=spec.path_speed)
    course = None
    if follower is None:
        course = CommandCourse(
            state.pos[0:2], yaw0, spec.vx, spec.vy, spec.yaw_rate, cfg.stand_time
        )
    ctx = TrialContext(spec, world, stack, follower, course, extras={"faults": faults})
    if setup is not None:
        setup(ctx)
    core = CoreMetrics()
    obs: list[Observer] = [core, *observers]
    for o in obs:
        o.start(ctx, state)
    fixed_cmd = Command(spec.vx, spec.vy, spec.yaw_rate)
    n_ticks = int(round(spec.duration / world.dt))
    xmin, xmax, ymin, ymax = terrain.extent
    edge = COURSE_EDGE
    outcome = "success"
    body_h = cfg.reference.com_height
    plan = None
    cmd = fixed_cmd
    driven = fixed_cmd if drive is None else drive(fixed_cmd)
    for tick in range(n_ticks):
        replan = tick % PLAN_EVERY == 0
        if follower is not None and replan:
            cmd = follower.command(state.pos[0:2], state.rpy[2])
            driven = cmd if drive is None else drive(cmd)
        if replan:
            plan = planner.plan(_plan_context(state, terrain, driven, stack, body_h))
        assert plan is not None
        tau = stack.step(state, plan.footholds, driven)
        tau = faults.apply(world, state, tau)
        for o in obs:
            o.on_step(ctx, state, cmd, plan, tau)
        world.step(tau)
        if course is not None:
            course.advance(state.t, world.dt)
        state = world.state()
        if world.diverged:
            outcome = "diverged"
            break
        if has_fallen(state, terrain):
            outcome = "fall"
            break
        if stack.failing_ticks >= SOLVER_FAILURE_TICKS:
            outcome = "solver_failure"
            break
        if follower is not None and follower.done:
            break
        if tick % COURSE_EVERY == 0 and _off_course(ctx, state):
            outcome = "off_course"
            break
        px, py = state.pos[0], state.pos[1]
        if not (xmin + edge < px < xmax - edge and ymin + edge < py < ymax - edge):
            break
    if outcome == "success" and _off_course(ctx, state):
        outcome = "off_course"
    row: dict[str, Any] = {"trial_id": spec.trial_id, **spec.to_dict()}
    row.update(core.summary(ctx, state))
    if outcome == "success" and row["progress"] < SUCCESS_PROGRESS:
        outcome = "no_progress"
    for o in obs[1:]:
        row.update(o.summary(ctx, state))
    wall = time.perf_counter() - wall0
    row.update(
        outcome=outcome,
        success=outcome == "success",
        wall_s=wall,
        rtf=row["duration_s"] / wall if wall > 0 else float("nan"),
    )
    row.update(faults.summary(row["duration_s"], row["success"]))
    return row


def parse_args(argv: Sequence[str] | None) -> TrialSpec:
    p = argparse.ArgumentParser(prog="python -m bench.trial", description=__doc__.split("\n")[0])
    p.add_argument("--planner", default="raibert", help=f"one of {', '.join(PLANNERS)}")
    p.add_argument("--terrain", default="flat")
    p.add_argument("--difficulty", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--vx", type=float, default=0.5)
    p.add_argument("--vy", type=float, default=0.0)
    p.add_argument("--yaw-rate", type=float, default=0.0)
    p.add_argument("--path", default=None, help=f"one of {', '.join(PATH_NAMES)}")
    p.add_argument("--path-speed", type=float, default=0.25)
    p.add_argument("--gait", default="trot", help=f"one of {', '.join(GAIT_NAMES)}")
    p.add_argument("--terrain-file", default=None)
    p.add_argument("--terrain-resolution", type=float, default=None)
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--faults", default="", help=f"comma list of {', '.join(FAULTS)}")
    a = p.parse_args(argv)
    return TrialSpec(
        planner=a.planner,
        terrain="file" if a.terrain_file else a.terrain,
        difficulty=a.difficulty,
        seed=a.seed,
        duration=a.duration,
        vx=a.vx,
        vy=a.vy,
        yaw_rate=a.yaw_rate,
        path=a.path,
        path_speed=a.path_speed,
        gait=a.gait,
        terrain_file=a.terrain_file,
        terrain_resolution=a.terrain_resolution,
        checkpoint=a.checkpoint,
        faults=tuple(f.strip() for f in a.faults.split(",") if f.strip()),
    ).validate(tuple(PLANNERS))


def main(argv: Sequence[str] | None = None) -> int:
    try:
        spec = parse_args(argv)
        row = run_trial(spec)
    except StepbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(_finite_or_none(row), default=_json_default))
    return 0


def _finite_or_none(row: dict[str, Any]) -> dict[str, Any]:
    """NaN and inf become null: the output is strict JSON."""
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in row.items()}


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = [
    "MAX_TILT",
    "MIN_BASE_CLEARANCE",
    "OUTCOMES",
    "SUCCESS_PROGRESS",
    "ConfigError",
    "TrialContext",
    "main",
    "run_trial",
    "start_pose",
    "terrain_for",
]
