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
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bench.fault_metrics import FaultObserver
from bench.observers import CoreMetrics, Observer
from bench.schema import OUTCOMES
from bench.spec import GAIT_NAMES, PATH_NAMES, TrialSpec
from controllers.path import PathFollower, make_path
from controllers.stack import LocomotionStack, StackConfig
from episode import (
    COURSE_EDGE,
    COURSE_EVERY,
    FAILURES,
    MAX_CROSS_TRACK,
    PLAN_EVERY,
    SOLVER_FAILURE_TICKS,
    CommandCourse,
    Episode,
)
from planners import LEARNED_PLANNERS, make_planner, planner_names
from planners.exceptions import PlannerError
from sim.disturbances import disturbances_for
from sim.exceptions import ConfigError, StepbenchError
from sim.faults import FAULTS
from sim.robot import ROBOTS
from sim.state import Command
from sim.terrain import Heightfield, load_npy
from sim.terrain_families import TerrainConfig, make_terrain
from sim.world import MAX_TILT, MIN_BASE_CLEARANCE, World, WorldConfig

SUCCESS_PROGRESS = 0.8
"""Fraction of the commanded distance, measured along the commanded motion, that a success
must cover (less is `no_progress`)."""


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
    episode: Episode | None = None
    """The episode loop that runs the trial (episode.Episode)."""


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
    key = (spec.terrain, spec.difficulty, spec.seed, cfg)
    made = _TERRAINS.get(key)
    if made is None:
        made = make_terrain(spec.terrain, spec.difficulty, spec.seed, cfg)
        _TERRAINS[key] = made
        while len(_TERRAINS) > TERRAIN_CACHE:
            _TERRAINS.popitem(last=False)
    else:
        _TERRAINS.move_to_end(key)
    return made


TERRAIN_CACHE = 4
"""Generated terrains a process keeps (a grid runs every planner on the same terrain, and a
benchmark worker takes a terrain's trials one after the other: bench.executors). A
Heightfield is frozen, its arrays read-only: trials share it safely."""
_TERRAINS: OrderedDict[tuple[Any, ...], Heightfield] = OrderedDict()


def run_trial(
    spec: TrialSpec,
    *,
    stack_cfg: StackConfig | None = None,
    observers: Sequence[Observer] = (),
    planner_factory: Callable[[TrialSpec], Any] | None = None,
    setup: Callable[[TrialContext], None] | None = None,
    drive: Callable[[Command], Command] | None = None,
) -> dict[str, Any]:
    """Simulate one trial; return its row (outcome + metrics). Never raises on a fall, nor
    on a planner that raises or returns an invalid plan (outcome ``planner_error``).

    The loop is episode.Episode's; this function builds the trial from its spec, hooks the
    observers into the loop and scores the result.

    setup: called with the trial context once the world, stack and planner exist (tools use
    it to instrument a trial, e.g. bench.perf records the controllers' inputs).
    drive: maps the trial's command to the one given to the planner and the stack (tests
    use it to make the robot do something other than what it is scored against); the
    scoring always uses the spec's command.
    """
    spec.validate(planner_names())
    wall0 = time.perf_counter()
    terrain = terrain_for(spec)
    error = ""
    try:
        planner = _build_planner(spec, planner_factory)
    except PlannerError as exc:
        planner, error = _NoPlanner(), str(exc)
    ep = Episode(
        terrain,
        planner,
        seed=spec.seed,
        duration=spec.duration,
        command=Command(spec.vx, spec.vy, spec.yaw_rate),
        path=spec.path,
        path_speed=spec.path_speed,
        stack_cfg=stack_cfg or StackConfig(gait=spec.gait),
        world_cfg=WorldConfig(robot=spec.robot),
        faults=spec.faults,
        disturbances=disturbances_for(spec.terrain, spec.difficulty, spec.rng, spec.duration),
        rng_for=spec.rng,
        drive=drive,
    )
    ctx = TrialContext(
        spec,
        ep.world,
        ep.stack,
        ep.follower,
        ep.course,
        extras={"faults": ep.faults},
        episode=ep,
    )
    if setup is not None:
        setup(ctx)
    core = CoreMetrics()
    obs: list[Observer] = [core, FaultObserver(), *observers]
    for o in obs:
        o.start(ctx, ep.state)

    def on_step(state, cmd, plan, tau) -> None:
        for o in obs:
            o.on_step(ctx, state, cmd, plan, tau)

    ep.on_step = on_step
    reason = "planner_error" if error else ""
    while not reason:
        try:
            reason = ep.advance(ep.n_ticks + 1)
        except PlannerError as exc:
            reason, error = "planner_error", str(exc)
    state = ep.state
    outcome = reason if reason in FAILURES or reason == "planner_error" else "success"
    if outcome == "success" and ep.off_course(state):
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
    if error:
        row["error"] = error
    row.update(ep.faults.summary(row["duration_s"], row["success"]))
    return row


def _build_planner(spec: TrialSpec, factory: Callable[[TrialSpec], Any] | None) -> Any:
    if factory is not None:
        return factory(spec)
    learned = spec.checkpoint and spec.planner in LEARNED_PLANNERS
    opts = {"checkpoint": spec.checkpoint} if learned else {}
    return make_planner(spec.planner, **opts)


class _NoPlanner:
    """Stands in for a planner that could not be built (the trial ends before its 1st tick)."""

    name = "unbuilt"

    def reset(self, seed: int = 0) -> None:
        pass


def parse_args(argv: Sequence[str] | None) -> TrialSpec:
    p = argparse.ArgumentParser(prog="python -m bench.trial", description=__doc__.split("\n")[0])
    p.add_argument(
        "--planner",
        default="raibert",
        help=f"one of {', '.join(planner_names())}, or package.module:Class, or file.py:Class",
    )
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
    p.add_argument("--robot", default="go2", help=f"one of {', '.join(ROBOTS)}")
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
        robot=a.robot,
    ).validate(planner_names())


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
    "COURSE_EDGE",
    "COURSE_EVERY",
    "MAX_CROSS_TRACK",
    "MAX_TILT",
    "MIN_BASE_CLEARANCE",
    "OUTCOMES",
    "PLAN_EVERY",
    "SOLVER_FAILURE_TICKS",
    "SUCCESS_PROGRESS",
    "ConfigError",
    "TrialContext",
    "main",
    "run_trial",
    "terrain_for",
]
