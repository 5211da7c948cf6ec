"""Control-stack timings, side by side in one run (a benchmark, not a test).

    python -m bench.perf [--duration 4] [--json]

1. Runs a rough-terrain trial (difficulty 0.3, Raibert, 0.4 m/s) and records every MPC and
   WBC input on the way, the whole control step (planner + stack) per tick, and the closed-
   loop real-time factor.
2. Replays the recorded MPC problems through every MPC backend (build + solve) and the
   recorded WBC inputs through every WBC backend, and times bare mj_step on the recorded
   states.
3. Runs the trial again with the benchmark suite's observers and a clock around every part of
   the tick (`Breakdown`): physics (mj_step1 + mj_step2), state readout (contact forces,
   checks, `World.state`), planner, reference, MPC, swing, WBC terms, WBC QP, the stack's and
   the trial loop's bookkeeping, the observers; per tick, in µs (the clocks add ~0.2 µs per
   timed call).
`loop_cost_over_mj_step` is the closed loop's wall time per tick over the bare mj_step median
(a ratio that carries across machines). Medians and p99 are printed; compare figures only
within one run (machines are noisy).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import mujoco
import numpy as np

import bench.trial
from bench.observers import CoreMetrics
from bench.spec import TrialSpec
from bench.stability import suite_observers
from bench.trial import run_trial, terrain_for
from controllers.mpc import ConvexMPC
from controllers.stack import LocomotionStack, StackConfig
from controllers.swing import SwingConfig, swing_targets
from controllers.wbc import WBCReference, WholeBodyController
from episode.loop import Episode
from planners import make_planner
from sim import native as sim_native
from sim.robot import body_inertia
from sim.state import rpy_to_rot
from sim.world import World

MPC_BACKENDS = ("quadprog", "daqp", "proxsuite", "osqp", "casadi", "qpsolvers:daqp")
WBC_BACKENDS = ("daqp", "proxsuite", "qpsolvers:quadprog", "osqp")
PYTHON_SETUP = "/python set-up"
"""Suffix of a WBC (MPC) backend replayed with the QP set up in Python (WBCConfig.native,
MPCConfig.native False), beside the same backend with the compiled set-up (sim.native), in
one run."""

LOOP_REPEATS = 3
"""Closed-loop runs timed per variant (plain, suite observers); the median is reported."""

WBC_REPLAY_TICKS = 600
"""Consecutive recorded ticks replayed per WBC backend (warm starts see a real sequence)."""

TARGETS = {
    "mpc_tick_ms_median": 0.5,
    "wbc_tick_us_median": 150.0,
    "loop_rtf": 15.0,
    "loop_cost_over_mj_step": 8.0,
}
"""Issue 15's targets (loop_rtf and loop_cost_over_mj_step; the first two are the old ones)."""
AT_LEAST = ("loop_rtf",)
"""Targets that are floors (the others are ceilings)."""


@contextlib.contextmanager
def _stdout_to_stderr():
    """Send fd 1 to stderr (qpOASES prints a banner from C on every construction)."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


BREAKDOWN_ROWS = (
    ("physics", "mj_step1 + mj_step2"),
    ("state_readout", "contact forces, checks, World.state"),
    ("planner", "plan context + planner.plan (every 5th tick)"),
    ("reference", "BodyReference.update"),
    ("mpc", "MPC build + solve (every 15th tick)"),
    ("swing", "swing references + WBC reference (compiled: and the WBC call's overhead)"),
    ("wbc_terms", "WBC: Pinocchio terms + QP assembly"),
    ("wbc_qp", "WBC: QP solve"),
    ("stack_bookkeeping", "rest of LocomotionStack.step"),
    ("observers_core", "CoreMetrics.on_step"),
    ("observers_suite", "suite observers' on_step"),
    ("loop_bookkeeping", "rest of the trial loop (faults, course, fall checks)"),
)
"""(key, what it covers) of the per-tick breakdown, in the order of the tick."""


class _Clock:
    """Accumulated wall time of wrapped callables, per key [s]."""

    def __init__(self) -> None:
        self.s: defaultdict[str, float] = defaultdict(float)

    def wrap(self, key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        acc, clock = self.s, time.perf_counter

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                acc[key] += clock() - t0

        return timed


class _TimedObserver:
    """An observer whose on_step is clocked under `key`."""

    def __init__(self, inner: Any, clock: _Clock, key: str) -> None:
        self._inner = inner
        self.start, self.summary = inner.start, inner.summary
        self.on_step = clock.wrap(key, inner.on_step)


@contextlib.contextmanager
def _patched(obj: Any, name: str, value: Any) -> Iterator[None]:
    saved = getattr(obj, name)
    setattr(obj, name, value)
    try:
        yield
    finally:
        setattr(obj, name, saved)


def breakdown(spec: TrialSpec, stack_cfg: StackConfig) -> dict[str, Any]:
    """Per-tick cost of every part of the closed loop, suite observers included [µs/tick]."""
    clock = _Clock()
    marks: dict[str, float] = {}
    holder: dict[str, Any] = {}

    def planner_factory(s: TrialSpec) -> Any:
        planner = make_planner(s.planner)
        planner.plan = clock.wrap("planner", planner.plan)
        return planner

    def setup(ctx) -> None:
        stack, world = ctx.stack, ctx.world
        world.step = clock.wrap("world_step", world.step)
        world.state = clock.wrap("state", world.state)
        stack.step = clock.wrap("stack", stack.step)
        stack.reference.update = clock.wrap("reference", stack.reference.update)
        stack._solve_mpc = clock.wrap("mpc", stack._solve_mpc)
        stack._wbc_reference = clock.wrap("swing", stack._wbc_reference)
        compute = clock.wrap("wbc", stack.wbc.compute)

        def wbc_compute(*args: Any) -> Any:
            out = compute(*args)
            clock.s["wbc_qp"] += out.solve_time_s  # the solve (compiled or not), its checks
            return out

        stack.wbc.compute = wbc_compute
        wbc_tick = stack._wbc_tick

        def timed_tick(*args: Any) -> Any:  # the compiled tick: swing + WBC in one call
            t0 = time.perf_counter()
            out = wbc_tick(*args)
            wall = time.perf_counter() - t0
            _, _, seconds, solve_s = out
            clock.s["swing"] += wall - seconds  # swing references, rotation, the call
            clock.s["wbc"] += seconds
            clock.s["wbc_qp"] += solve_s
            return out

        stack._wbc_tick = timed_tick
        holder["world"] = world
        holder["stack"] = stack
        holder["stretch0"] = _stretch_clock()
        marks["dt"] = world.dt
        marks["start"] = time.perf_counter()

    def core_metrics() -> _TimedObserver:
        return _TimedObserver(CoreMetrics(), clock, "observers_core")

    suite = [_TimedObserver(o, clock, "observers_suite") for o in suite_observers()]
    with contextlib.ExitStack() as es:
        es.enter_context(_patched(mujoco, "mj_step1", clock.wrap("physics", mujoco.mj_step1)))
        es.enter_context(_patched(mujoco, "mj_step2", clock.wrap("physics", mujoco.mj_step2)))
        es.enter_context(_patched(bench.trial, "CoreMetrics", core_metrics))
        ctx_fn = Episode.context
        es.enter_context(_patched(Episode, "context", clock.wrap("planner", ctx_fn)))
        row = run_trial(
            spec,
            stack_cfg=stack_cfg,
            observers=suite,
            planner_factory=planner_factory,
            setup=setup,
        )
        wall = time.perf_counter() - marks["start"]
    s = clock.s
    fast = holder["stack"]._fast
    if fast is not None:  # the compiled nominal tick clocks its parts
        for key, seconds in zip(("reference", "swing", "wbc", "wbc_qp"), fast.clock, strict=True):
            s[key] += seconds
    native_world = holder["world"]._native
    if native_world is not None:  # the compiled step clocks its own mj_step2 + mj_step1
        s["physics"] += native_world.physics_s
    # the compiled stretches (a planner tick and those up to the next) clock their stack
    # ticks, steps and states
    parts = zip(("stack", "world_step", "state"), holder["stretch0"], _stretch_clock(), strict=True)
    for key, a, b in parts:
        s[key] += b - a
    ticks = max(1, int(round(row["duration_s"] / marks["dt"])))
    us = {
        "physics": s["physics"],
        "state_readout": s["state"] + s["world_step"] - s["physics"],
        "planner": s["planner"],
        "reference": s["reference"],
        "mpc": s["mpc"],
        "swing": s["swing"],
        "wbc_terms": s["wbc"] - s["wbc_qp"],
        "wbc_qp": s["wbc_qp"],
        "stack_bookkeeping": s["stack"] - s["reference"] - s["mpc"] - s["swing"] - s["wbc"],
        "observers_core": s["observers_core"],
        "observers_suite": s["observers_suite"],
    }
    us["loop_bookkeeping"] = wall - sum(us.values())
    out = {k: v * 1e6 / ticks for k, v in us.items()}
    out["total"] = wall * 1e6 / ticks
    return {"us_per_tick": out, "ticks": ticks, "outcome": row["outcome"]}


def _stretch_clock() -> tuple[float, float, float]:
    """sim.native's seconds in the episode's compiled stretches (stack, world step, state)."""
    module = sim_native.module()
    return (0.0, 0.0, 0.0) if module is None else tuple(module.stretch_clock()[:3])


def _stats(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples, dtype=float)
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "n": int(a.size)}


class _Recorder:
    """Wraps a stack's MPC and WBC to record their inputs and time the whole step."""

    def __init__(self) -> None:
        self.mpc_inputs: list[tuple[np.ndarray, ...]] = []
        self.wbc_inputs: list[tuple[Any, ...]] = []
        self.step_us: list[float] = []
        self.states: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def install(self, stack: LocomotionStack, world: World) -> None:
        mpc_solve, wbc_compute, step = stack.mpc.solve, stack.wbc.compute, stack.step

        def rec_mpc(x0, x_ref, feet, contact):
            self.mpc_inputs.append((x0.copy(), x_ref.copy(), feet.copy(), contact.copy()))
            return mpc_solve(x0, x_ref, feet, contact)

        def rec_wbc(q, v, ref, foot_pos, R):
            self.wbc_inputs.append((q.copy(), v.copy(), ref, foot_pos.copy(), R.copy()))
            return wbc_compute(q, v, ref, foot_pos, R)

        def timed_step(state, footholds, command):
            d = world.data
            self.states.append((d.qpos.copy(), d.qvel.copy(), d.ctrl.copy()))
            t0 = time.perf_counter()
            tau = step(state, footholds, command)
            self.step_us.append((time.perf_counter() - t0) * 1e6)
            return tau

        wbc_tick = stack._wbc_tick

        def rec_tick(tick, q, v, R, foot_pos, contact, forces, *rest):
            """The compiled tick's inputs as compute's: its WBCReference rebuilt (bit for
            bit what the tick computes, tests/sim/test_native.py)."""
            t_pos, t_vel, t_rpy, t_omega, phase, duty, swing_time, liftoff, feet = rest[:9]
            base_z, clearance, max_apex = rest[9:12]
            if contact.all():
                pos = vel = acc = np.zeros((4, 3))
            else:
                cfg = SwingConfig(clearance, max_apex)
                pos, vel, acc = swing_targets(phase, duty, swing_time, liftoff, feet, base_z, cfg)
            ref = WBCReference(
                com_pos=t_pos, com_vel=t_vel, com_acc=np.zeros(3), R=rpy_to_rot(t_rpy),
                omega=t_omega, ang_acc=np.zeros(3), stance=contact.copy(), forces=forces,
                foot_pos=pos, foot_vel=vel, foot_acc=acc,
            )  # fmt: skip
            self.wbc_inputs.append((q.copy(), v.copy(), ref, foot_pos.copy(), R.copy()))
            return wbc_tick(tick, q, v, R, foot_pos, contact, forces, *rest)

        stack.mpc.solve = rec_mpc
        stack.wbc.compute = rec_wbc
        stack._wbc_tick = rec_tick
        stack.step = timed_step


def _replay(label: str, names, build, inputs, call, unit: str, scale: float):
    """Time `call(controller, inputs)` for a controller built per backend name.

    Returns {name: {"tick_<unit>": stats, "solve_<unit>": stats, "failures": n}}.
    """
    out: dict[str, Any] = {}
    for name in names:
        print(f"timing {label} backend {name} ...", file=sys.stderr)
        ctrl = build(name)
        ticks, solves, fails = [], [], 0
        for inp in inputs:
            t0 = time.perf_counter()
            res = call(ctrl, inp)
            ticks.append((time.perf_counter() - t0) * scale)
            solves.append(res.solve_time_s * scale)
            fails += not res.ok
        out[name] = {
            f"tick_{unit}": _stats(ticks),
            f"solve_{unit}": _stats(solves),
            "failures": fails,
        }
    return out


def _time_mpc(stack_cfg: StackConfig, rec: _Recorder, mass: float, inertia: np.ndarray):
    def build(name: str) -> ConvexMPC:
        backend, python = name.removesuffix(PYTHON_SETUP), name.endswith(PYTHON_SETUP)
        cfg = replace(stack_cfg.mpc, backend=backend, native=stack_cfg.mpc.native and not python)
        return ConvexMPC(cfg, mass, inertia)

    return _replay(
        "MPC",
        (*MPC_BACKENDS, stack_cfg.mpc.backend + PYTHON_SETUP),
        build,
        rec.mpc_inputs,
        lambda mpc, inp: mpc.solve(*inp),
        "ms",
        1e3,
    )


def _time_wbc(robot, stack_cfg: StackConfig, rec: _Recorder):
    def build(name: str) -> WholeBodyController:
        backend, python = name.removesuffix(PYTHON_SETUP), name.endswith(PYTHON_SETUP)
        cfg = replace(stack_cfg.wbc, backend=backend, native=stack_cfg.wbc.native and not python)
        return WholeBodyController(robot, cfg)

    default = stack_cfg.wbc.backend
    return _replay(
        "WBC",
        (*WBC_BACKENDS, default + PYTHON_SETUP),
        build,
        rec.wbc_inputs[:WBC_REPLAY_TICKS],
        lambda wbc, inp: wbc.compute(*inp),
        "us",
        1e6,
    )


def _time_mj_step(spec: TrialSpec, rec: _Recorder) -> dict[str, float]:
    world = World(terrain_for(spec))
    m, d = world.model, world.data
    samples = []
    for qpos, qvel, ctrl in rec.states[::5]:
        d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, qvel, ctrl
        t0 = time.perf_counter()
        mujoco.mj_step(m, d)
        samples.append((time.perf_counter() - t0) * 1e6)
    return _stats(samples)


def measure(duration: float = 4.0) -> dict[str, Any]:
    spec = TrialSpec(terrain="rough", difficulty=0.3, seed=0, duration=duration, vx=0.4)
    stack_cfg = StackConfig()
    rec = _Recorder()
    marks: dict[str, float] = {}

    def mark_start(ctx) -> None:
        marks["loop_start"] = time.perf_counter()

    # A short warm-up trial first: the first calls of a process load the compiled kernels
    # (numba's cache) and the solvers' libraries, which no later trial pays again.
    run_trial(replace(spec, duration=0.5), stack_cfg=stack_cfg, observers=suite_observers())
    # The clean closed loop: no recording; the clock starts once world, stack and planner exist.
    # LOOP_REPEATS runs each, with and without the suite's observers, alternated: medians.
    loop_walls, suite_walls = [], []
    for _ in range(LOOP_REPEATS):
        row_clean = run_trial(spec, stack_cfg=stack_cfg, setup=mark_start)
        loop_walls.append(time.perf_counter() - marks["loop_start"])
        # The same with the benchmark suite's observers (what every grid trial runs).
        row_suite = run_trial(
            spec, stack_cfg=stack_cfg, observers=suite_observers(), setup=mark_start
        )
        suite_walls.append(time.perf_counter() - marks["loop_start"])
    loop_wall = float(np.median(loop_walls))
    suite_wall = float(np.median(suite_walls))
    parts = breakdown(spec, stack_cfg)
    holder: dict[str, Any] = {}

    def instrument(ctx) -> None:
        ctx.episode.compiled_stretches = False  # every tick through the recorded stack.step
        holder["stack"] = ctx.stack
        rec.install(ctx.stack, ctx.world)

    row = run_trial(spec, stack_cfg=stack_cfg, setup=instrument)
    # The WBC's inputs: the compiled nominal tick does its WBC tick inside, so they are taken
    # from a second run of the same trial through the stack's Python path (the same compiled
    # WBC tick, called from Python), spread over the whole trial.
    through_python = _Recorder()

    def python_path(ctx) -> None:
        ctx.episode.compiled_stretches = False
        ctx.stack._fast = None
        through_python.install(ctx.stack, ctx.world)

    run_trial(spec, stack_cfg=stack_cfg, setup=python_path)
    every = max(1, len(through_python.wbc_inputs) // WBC_REPLAY_TICKS)
    rec.wbc_inputs = through_python.wbc_inputs[::every]
    stack: LocomotionStack = holder["stack"]
    inertia, _ = body_inertia(stack.robot)
    mpc = _time_mpc(stack_cfg, rec, stack.mass, inertia)
    wbc = _time_wbc(stack.robot, stack_cfg, rec)
    mj = _time_mj_step(spec, rec)
    default_mpc, default_wbc = stack_cfg.mpc.backend, stack_cfg.wbc.backend
    ticks = parts["ticks"]
    return {
        "trial": {"outcome": row_clean["outcome"], "duration_s": row_clean["duration_s"]},
        "mj_step_us_median": mj["median"],
        "mj_step_us": mj,
        "mpc_default_backend": default_mpc,
        "mpc_tick_ms_median": mpc[default_mpc]["tick_ms"]["median"],
        "mpc": mpc,
        "wbc_default_backend": default_wbc,
        "wbc_engine": stack.wbc.engine,
        "mpc_engine": stack.mpc.engine,
        "wbc_tick_us_median": wbc[default_wbc]["tick_us"]["median"],
        "wbc": wbc,
        "control_step_us": _stats(rec.step_us),
        "loop_rtf": row_clean["duration_s"] / loop_wall,
        "loop_us_per_tick": loop_wall * 1e6 / ticks,
        "loop_cost_over_mj_step": loop_wall * 1e6 / ticks / mj["median"],
        "loop_rtf_suite_observers": row_suite["duration_s"] / suite_wall,
        "loop_suite_cost_over_mj_step": suite_wall * 1e6 / ticks / mj["median"],
        "trial_rtf_incl_setup": row_clean["rtf"],
        "recorded_run_outcome": row["outcome"],
        "breakdown": parts,
    }


def _print_table(res: dict[str, Any]) -> None:
    print(
        f"rough terrain d=0.3, raibert, 0.4 m/s, {res['trial']['duration_s']:.1f} s: "
        f"{res['trial']['outcome']}"
    )
    m = res["mj_step_us"]
    print(f"{'bare mj_step':<34}{m['median']:>10.1f} us {m['p99']:>10.1f} us (p99)")
    print(f"MPC tick (build + solve), per backend (QP set-up: {res['mpc_engine']}):")
    for name, r in res["mpc"].items():
        star = " *" if name == res["mpc_default_backend"] else ""
        t, s = r["tick_ms"], r["solve_ms"]
        print(
            f"  {name + star:<32}{t['median']:>10.3f} ms {t['p99']:>10.3f} ms (p99)   "
            f"solve {s['median']:.3f} ms   failures {r['failures']}"
        )
    print(f"WBC tick, per backend (QP set-up: {res['wbc_engine']}):")
    for name, r in res["wbc"].items():
        star = " *" if name == res["wbc_default_backend"] else ""
        t, s = r["tick_us"], r["solve_us"]
        print(
            f"  {name + star:<32}{t['median']:>10.1f} us {t['p99']:>10.1f} us (p99)   "
            f"solve {s['median']:.1f} us   failures {r['failures']}"
        )
    c = res["control_step_us"]
    print(f"{'whole control step (stack)':<34}{c['median']:>10.1f} us {c['p99']:>10.1f} us (p99)")
    print(f"{'closed-loop real-time factor':<34}{res['loop_rtf']:>10.2f} x")
    print(f"{'  incl. terrain + world + stack build':<34}{res['trial_rtf_incl_setup']:>10.2f} x")
    print(f"{'  with the suite observers':<34}{res['loop_rtf_suite_observers']:>10.2f} x")
    print(f"{'closed loop per tick':<34}{res['loop_us_per_tick']:>10.1f} us")
    print(f"{'loop_cost_over_mj_step':<34}{res['loop_cost_over_mj_step']:>10.2f}")
    print(f"{'  with the suite observers':<34}{res['loop_suite_cost_over_mj_step']:>10.2f}")
    b = res["breakdown"]["us_per_tick"]
    print("per-tick breakdown, suite observers on (us per tick, clocked run):")
    for key, what in BREAKDOWN_ROWS:
        print(f"  {key:<22}{b[key]:>8.1f} us {100 * b[key] / b['total']:>5.1f} %   {what}")
    print(f"  {'total':<22}{b['total']:>8.1f} us")
    print("targets (* = default backend):")
    for key, target in TARGETS.items():
        val = res[key]
        ok = val >= target if key in AT_LEAST else val <= target
        print(f"  {key:<24}{val:>10.3f}  {'meets' if ok else 'MISSES'} target {target}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.perf", description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=4.0, help="simulated seconds [s]")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    if not a.duration > 0:
        print("error: --duration must be > 0", file=sys.stderr)
        return 2
    with _stdout_to_stderr():
        res = measure(a.duration)
    if a.json:
        print(json.dumps(res))
    else:
        _print_table(res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
