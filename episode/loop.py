"""The episode loop: sim -> state -> plan context -> planner -> stack -> faults -> sim.

One tick of :meth:`Episode.step`:

1. every ``PLAN_EVERY`` ticks (100 Hz): a path trial's follower updates the command; the
   planner gets the PlanContext of the current state and returns the footholds
   (validated: a FootholdPlan with finite (4, 3) footholds, else ``PlannerError``);
2. the locomotion stack (gait, MPC, swing, WBC) turns state + footholds + command into
   torques, the fault injector changes them (actuator faults, pushes);
3. MuJoCo steps; the commanded course advances; the new state is checked against
   the termination rules (``Limits``), in this order: ``diverged``, ``fall``,
   ``solver_failure``, the path's end (``path_done``), ``off_course`` (every
   ``COURSE_EVERY`` ticks), the field's edge (``field_edge``), the time limit
   (``time_limit``).

The first three and ``off_course`` are failures (``FAILURES``); the others are the ways an
episode ends normally (``ENDINGS``). ``bench.trial`` scores a trial from them,
``policies.env`` turns them into gym terminations and truncations.

``Episode.advance(n)`` is ``step`` called n times, bit for bit; where sim.native is built it
makes a planner tick's plan here and runs that tick and the ones up to the next planner call
in one compiled call (sim/native/episode.cpp), calling the observers back tick by tick and
the stack's MPC solve, its fault detector's judgement and the off-course test where due.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.path import PathFollower, make_path
from controllers.stack import LocomotionStack, StackConfig
from episode.course import CommandCourse
from planners.base import FootholdPlan, FootstepPlanner, PlanContext, make_context
from planners.exceptions import PlannerError
from sim import native as sim_native
from sim.faults import Course, FaultInjector, Push
from sim.start import start_pose
from sim.state import Command, RobotState
from sim.terrain import Heightfield
from sim.world import MAX_TILT, MIN_BASE_CLEARANCE, World, WorldConfig, has_fallen

PLAN_EVERY = 5
"""Simulation ticks between planner calls (100 Hz; Quad-SDK's local planner runs slower)."""
SOLVER_FAILURE_TICKS = 50
"""Consecutive WBC failures (fallback to damping) that end an episode as solver_failure."""
COURSE_EDGE = 0.6
"""A robot this close to the field's edge has reached the end of the course [m]: the episode
ends there (a trial is scored on the commanded distance up to that moment)."""
MAX_CROSS_TRACK = 0.5
"""Largest lateral (cross-track) deviation from the commanded course, and largest distance
behind the start, before the episode ends as `off_course` [m]."""
COURSE_EVERY = 5
"""Simulation ticks between two course measurements (progress, cross-track) [ticks]."""

FAILURES = ("diverged", "fall", "solver_failure", "off_course")
"""Reasons an episode ends that are a failure of the robot."""
ENDINGS = ("path_done", "field_edge", "time_limit")
"""Reasons an episode ends normally."""


@dataclass(frozen=True)
class Limits:
    """Termination rules of an episode (the defaults are the benchmark's)."""

    min_base_clearance: float = MIN_BASE_CLEARANCE
    """Base height above the terrain under it below which the robot has fallen [m]."""
    max_tilt: float = MAX_TILT
    """|roll| or |pitch| beyond which the robot has fallen [rad]."""
    solver_failure_ticks: int = SOLVER_FAILURE_TICKS
    """Consecutive failing WBC ticks that end the episode."""
    course_edge: float = COURSE_EDGE
    """Distance to the field's edge that ends the episode (field_edge) [m]."""
    max_cross_track: float | None = MAX_CROSS_TRACK
    """Cross-track / behind-start distance that ends it as off_course [m]; None: never."""
    course_every: int = COURSE_EVERY
    """Ticks between two off-course checks."""


def episode_start(seed: int, path: str | None = None) -> tuple[tuple[float, float], float]:
    """Start (xy [m], yaw [rad]) of an episode: sim.start.start_pose of its seed (every seed
    of every family, flat included, is a different trial); path episodes start on the path."""
    if path is not None:
        return (0.0, 0.0), 0.0
    return start_pose(seed)


def check_plan(plan: object, name: str) -> FootholdPlan:
    """``plan`` if it is a FootholdPlan with finite (4, 3) footholds; else PlannerError."""
    if not isinstance(plan, FootholdPlan):
        raise PlannerError(
            f"planner {name!r} returned {type(plan).__name__}, not a planners.base.FootholdPlan"
        )
    fh = np.asarray(plan.footholds)
    if fh.shape != (4, 3):
        raise PlannerError(f"planner {name!r} returned footholds of shape {fh.shape}, not (4, 3)")
    # a finite sum has no NaN or inf among its terms (the full test only where it is not)
    if not math.isfinite(fh.sum()) and not np.all(np.isfinite(fh)):
        raise PlannerError(f"planner {name!r} returned non-finite footholds {fh.tolist()}")
    return plan


class Episode:
    """One episode on ``terrain``: world, stack, planner, faults, command or path, course.

    Call :meth:`step` until it returns a reason (or :meth:`advance` / :meth:`run`).
    ``on_plan(ctx, plan)`` is called after each planner call and may end the episode before
    the stack steps by returning a reason; ``on_step(state, command, plan, tau)`` sees each
    tick's torques before MuJoCo steps (bench's observers). ``drive`` maps the scored command
    to the one given to the planner and the stack (tests make the robot do something else).
    """

    def __init__(
        self,
        terrain: Heightfield,
        planner: FootstepPlanner,
        *,
        seed: int,
        duration: float,
        command: Command | None = None,
        path: str | None = None,
        path_speed: float = 0.25,
        stack_cfg: StackConfig | None = None,
        world_cfg: WorldConfig | None = None,
        faults: Sequence[str] = (),
        disturbances: Sequence[Push] = (),
        rng_for: Callable[[str], np.random.Generator] | None = None,
        limits: Limits = Limits(),
        drive: Callable[[Command], Command] | None = None,
        on_plan: Callable[[PlanContext, FootholdPlan], str] | None = None,
        on_step: Callable[[RobotState, Command, FootholdPlan, np.ndarray], None] | None = None,
    ) -> None:
        self.terrain = terrain
        self.limits = limits
        self.world = World(terrain, world_cfg or WorldConfig())
        self.start_xy, self.start_yaw = episode_start(seed, path)
        self.state = self.world.reset(self.world.stand_configuration(self.start_xy, self.start_yaw))
        if faults and rng_for is None:
            raise ValueError("Episode: faults need rng_for (a per-stream Generator factory)")
        self.faults = FaultInjector.for_trial(
            faults,
            rng_for or _no_rng,
            Course(tuple(self.state.pos[0:2]), terrain.extent),
            self.world.dt,
            disturbances,
        )
        self.faults.start(self.world)
        self.stack_cfg = stack_cfg or StackConfig()
        self.stack = LocomotionStack(self.world.robot, self.world.dt, self.stack_cfg)
        self.stack.terrain = terrain
        command = command or Command(0.0, 0.0, 0.0)
        self.planner = planner
        planner.reset(seed)
        self.follower: PathFollower | None = None
        self.course: CommandCourse | None = None
        if path is not None:
            self.follower = PathFollower(make_path(path))
            self.follower.cfg = self.follower.cfg.__class__(speed=path_speed)
        else:
            self.course = CommandCourse(
                self.state.pos[0:2],
                self.start_yaw,
                command.vx,
                command.vy,
                command.yaw_rate,
                self.stack_cfg.stand_time,
            )
        self.drive = drive
        self.on_plan = on_plan
        self.on_step = on_step
        self.command = command
        """The command the episode is scored against (the follower's, for a path)."""
        self.driven = command if drive is None else drive(command)
        """The command given to the planner and the stack."""
        self.n_ticks = int(round(duration / self.world.dt))
        self.tick = 0
        self.plan: FootholdPlan | None = None
        self.reason = ""
        """Why the episode ended ("" while it runs)."""
        self._field: tuple[tuple[Heightfield, Limits], float, float, float, float] | None = None
        """The terrain and the field's inner bounds (its extent less course_edge)."""
        self._native_checks: tuple[tuple[Heightfield, Limits], Any] | None = None
        """The compiled fall and field tests of a terrain and limits (`_checks`)."""
        self.compiled_stretches = True
        """Run a planner call's tick and the ticks up to the next in one compiled call each
        (`advance`); tools that hook the stack's or the world's methods per tick switch it
        off."""

    # -- the loop ------------------------------------------------------------------------------
    def context(self) -> PlanContext:
        """The PlanContext of the current state and driven command."""
        st = self.state
        return make_context(
            st,
            self.terrain,
            self.stack.plan_command(self.driven),
            self.stack.timing(st.t),
            self.stack.plan_hips_body,
            self.stack_cfg.reference.com_height,
            self.stack.foot_radius,
            self.world.cfg.robot,
        )

    def step(self) -> str:
        """One simulation tick; "" while the episode goes on, else the reason it ended.
        Raises PlannerError when the planner raises or returns an invalid plan."""
        return self._head() or self._tail()

    def _head(self) -> str:
        """The start of a tick: the end of the episode, else on a planner tick the follower's
        command and the plan (`on_plan` may end the episode); the reason or ""."""
        if self.reason:
            return self.reason
        if self.tick >= self.n_ticks:
            self.reason = "time_limit"
            return self.reason
        tick, state = self.tick, self.state
        replan = tick % PLAN_EVERY == 0
        if self.follower is not None and replan:
            self.command = self.follower.command(state.pos[0:2], state.rpy[2])
            self.driven = self.command if self.drive is None else self.drive(self.command)
        if replan or self.plan is None:
            ctx = self.context()
            name = getattr(self.planner, "name", type(self.planner).__name__)
            try:
                plan = self.planner.plan(ctx)
            except PlannerError:
                raise
            except Exception as exc:  # noqa: BLE001 - any planner bug is the planner's error
                raise PlannerError(
                    f"planner {name!r} raised {type(exc).__name__} at t={state.t:.3f} s: {exc}"
                ) from exc
            self.plan = check_plan(plan, name)
            if self.on_plan is not None:
                reason = self.on_plan(ctx, self.plan)
                if reason:
                    self.reason = reason
                    return reason
        return ""

    def _tail(self) -> str:
        """The rest of a tick whose `_head` was done: the stack's torques, then `_finish`."""
        tick, state, plan = self.tick, self.state, self.plan
        assert plan is not None
        return self._finish(tick, state, plan, self.stack.step(state, plan.footholds, self.driven))

    def _finish(self, tick: int, state: RobotState, plan: FootholdPlan, tau: np.ndarray) -> str:
        """The rest of tick `tick` once the stack gave its torques: faults, observers, MuJoCo's
        step, the course, the new state and the terminations."""
        tau = self.faults.apply(self.world, state, tau)
        if self.on_step is not None:
            self.on_step(state, self.command, plan, tau)
        self.world.step(tau)
        if self.course is not None:
            self.course.advance(state.t, self.world.dt)
        self.state = self.world.state()
        self.tick += 1
        self.reason = self._check(tick, self.state)
        return self.reason

    def advance(self, n: int) -> str:
        """Up to `n` ticks, fewer where the episode ends: its reason ("" while it goes on).

        The same as :meth:`step` called `n` times, bit for bit; a planner call's tick and the
        ticks up to the next one run in one compiled call (`_stretch`) where sim.native is
        built and they need nothing but the compiled parts (the plan is made here first)."""
        left = n
        while left > 0 and not self._head():
            done = self._stretch(left)
            if done == 0:  # a tick of the Python path: a fault, the detector's judgement, ...
                self._tail()
                done = 1
            left -= done
        return self.reason

    def run(self) -> str:
        """Step until the episode ends; the reason."""
        while not self.advance(self.n_ticks + 1):
            pass
        return self.reason

    def _stretch(self, left: int) -> int:
        """Run up to `left` ticks from this one (its `_head` done) through sim.native's
        `run_ticks`, stopping before the next planner call; the ticks done (0: this tick needs
        the Python path). MPC solves and the fault detector's judgements are the stack's own
        Python, called back; a tick whose whole-body QP fails is finished here. What the loop
        reads of the stack, detector, world and course is read once per stretch (an observer
        that changed it mid-stretch would be seen from the next one; none does), the stack's
        plan and the detector's flags again after each call back."""
        module = sim_native.module()
        tick, stack, world = self.tick, self.stack, self.world
        if module is None or not self.compiled_stretches or self.reason or self.plan is None:
            return 0
        plan_mpc = stack._plan
        if (
            not isinstance(stack._fast, module.NominalTick)
            or not isinstance(world._native, module.WorldStep)
            or plan_mpc is None
            or stack.three is not None
            or stack.detector.detected is not None
            or stack.wbc._override is not None
            or world.friction_patch is not None
        ):
            return 0
        quiet = self.faults.quiet_until()  # the faults leave the ticks before it alone
        if not self.state.t < quiet:
            return 0
        lim = self.limits
        n = min(left, PLAN_EVERY - tick % PLAN_EVERY, self.n_ticks - tick)
        checks = self._checks()
        if checks is None or n <= 0:
            return 0
        cmd = self.driven
        done, status = module.run_ticks(
            self, stack, stack.detector, world, self.course, checks, plan_mpc.forces_horizon,
            stack.wbc._tau_max, stack.counters, cmd.vx, cmd.vy, cmd.yaw_rate, world.dt,
            self.n_ticks, lim.solver_failure_ticks,
            self.follower is not None and self.follower.done, quiet, stack.cfg.mpc_every,
            lim.course_every, lim.max_cross_track is not None, n,
        )  # fmt: skip
        if status == 2:  # the next tick's WBC failed: its fallback, then the rest of it
            state, plan = self.state, self.plan
            self._finish(self.tick, state, plan, stack._after_fast(state, plan.footholds, None))
            done += 1
        return done

    # -- terminations --------------------------------------------------------------------------
    def _check(self, tick: int, state: RobotState) -> str:
        lim = self.limits
        if self.world.diverged:
            return "diverged"
        checks = self._checks()
        flags = None if checks is None else checks.check(state)  # 1: fallen, 2: outside
        if flags is None:
            fallen = has_fallen(state, self.terrain, lim.min_base_clearance, lim.max_tilt)
        else:
            fallen = bool(flags & 1)
        if fallen:
            return "fall"
        if self.stack.failing_ticks >= lim.solver_failure_ticks:
            return "solver_failure"
        if self.follower is not None and self.follower.done:
            return "path_done"
        if tick % lim.course_every == 0 and self.off_course(state):
            return "off_course"
        if not self.inside_field(state) if flags is None else flags & 2:
            return "field_edge"
        if self.tick >= self.n_ticks:
            return "time_limit"
        return ""

    def _checks(self) -> Any:
        """sim.native's Checks (has_fallen and inside_field in one compiled call, bit for bit)
        for the current terrain and limits; None where the module is not built."""
        key = (self.terrain, self.limits)
        if self._native_checks is None or self._native_checks[0] != key:
            module = sim_native.module()
            made = None
            if module is not None:
                x_lo, x_hi, y_lo, y_hi = self._inner_bounds()
                t, lim = self.terrain, self.limits
                made = module.Checks(
                    t.heights, t.origin[0], t.origin[1], t.resolution, lim.min_base_clearance,
                    lim.max_tilt, x_lo, x_hi, y_lo, y_hi,
                )  # fmt: skip
            self._native_checks = (key, made)
        return self._native_checks[1]

    def _inner_bounds(self) -> tuple[float, float, float, float]:
        """(x_lo, x_hi, y_lo, y_hi): the field's extent less course_edge (kept per terrain and
        limits)."""
        key = (self.terrain, self.limits)
        if self._field is None or self._field[0] != key:
            xmin, xmax, ymin, ymax = self.terrain.extent
            edge = self.limits.course_edge
            self._field = (key, xmin + edge, xmax - edge, ymin + edge, ymax - edge)
        return self._field[1:]

    def inside_field(self, state: RobotState) -> bool:
        """Farther than ``course_edge`` from every edge of the field."""
        x_lo, x_hi, y_lo, y_hi = self._inner_bounds()
        px, py = state.pos[0], state.pos[1]
        return bool(x_lo < px < x_hi and y_lo < py < y_hi)

    def off_course(self, state: RobotState | None = None) -> bool:
        """Farther than ``max_cross_track`` from the commanded course, sideways or behind the
        start (never, with max_cross_track None)."""
        limit = self.limits.max_cross_track
        if limit is None:
            return False
        st = self.state if state is None else state
        if self.follower is not None:
            return abs(self.follower.cross_track) > limit
        assert self.course is not None
        along, cross = self.course.measure(float(st.pos[0]), float(st.pos[1]))
        return abs(cross) > limit or along < -limit


def _no_rng(stream: str) -> np.random.Generator:  # pragma: no cover - no faults, never drawn
    raise ValueError(f"no random stream {stream!r}: this episode has no faults")


__all__ = [
    "COURSE_EDGE",
    "COURSE_EVERY",
    "ENDINGS",
    "FAILURES",
    "MAX_CROSS_TRACK",
    "PLAN_EVERY",
    "SOLVER_FAILURE_TICKS",
    "Episode",
    "Limits",
    "check_plan",
    "episode_start",
]
