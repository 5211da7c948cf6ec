"""Control-stack timings, side by side in one run (a benchmark, not a test).

    python -m bench.perf [--duration 4] [--json]

1. Runs a rough-terrain trial (difficulty 0.3, Raibert, 0.4 m/s) and records every MPC and
   WBC input on the way, the whole control step (planner + stack) per tick, and the closed-
   loop real-time factor.
2. Replays the recorded MPC problems through every MPC backend (build + solve) and the
   recorded WBC inputs through every WBC backend, and times bare mj_step on the recorded
   states.
Medians and p99 are printed; compare figures only within one run (machines are noisy).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from dataclasses import replace
from typing import Any

import mujoco
import numpy as np

from bench.spec import TrialSpec
from bench.trial import run_trial, terrain_for
from controllers.mpc import ConvexMPC
from controllers.stack import LocomotionStack, StackConfig
from controllers.wbc import WholeBodyController
from sim.robot import body_inertia
from sim.world import World

MPC_BACKENDS = ("quadprog", "daqp", "proxsuite", "osqp", "casadi", "qpsolvers:daqp")
WBC_BACKENDS = ("daqp", "proxsuite", "qpsolvers:quadprog", "osqp")

WBC_REPLAY_TICKS = 600
"""Consecutive recorded ticks replayed per WBC backend (warm starts see a real sequence)."""

TARGETS = {"mpc_tick_ms_median": 0.5, "wbc_tick_us_median": 150.0, "loop_rtf": 5.0}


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

        stack.mpc.solve = rec_mpc
        stack.wbc.compute = rec_wbc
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
    return _replay(
        "MPC",
        MPC_BACKENDS,
        lambda name: ConvexMPC(replace(stack_cfg.mpc, backend=name), mass, inertia),
        rec.mpc_inputs,
        lambda mpc, inp: mpc.solve(*inp),
        "ms",
        1e3,
    )


def _time_wbc(robot, stack_cfg: StackConfig, rec: _Recorder):
    return _replay(
        "WBC",
        WBC_BACKENDS,
        lambda name: WholeBodyController(robot, replace(stack_cfg.wbc, backend=name)),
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

    # The clean closed loop: no recording; the clock starts once world, stack and planner exist.
    row_clean = run_trial(spec, stack_cfg=stack_cfg, setup=mark_start)
    loop_wall = time.perf_counter() - marks["loop_start"]
    holder: dict[str, Any] = {}

    def instrument(ctx) -> None:
        holder["stack"] = ctx.stack
        rec.install(ctx.stack, ctx.world)

    row = run_trial(spec, stack_cfg=stack_cfg, setup=instrument)
    stack: LocomotionStack = holder["stack"]
    inertia, _ = body_inertia(stack.robot)
    mpc = _time_mpc(stack_cfg, rec, stack.mass, inertia)
    wbc = _time_wbc(stack.robot, stack_cfg, rec)
    mj = _time_mj_step(spec, rec)
    default_mpc, default_wbc = stack_cfg.mpc.backend, stack_cfg.wbc.backend
    return {
        "trial": {"outcome": row_clean["outcome"], "duration_s": row_clean["duration_s"]},
        "mj_step_us_median": mj["median"],
        "mj_step_us": mj,
        "mpc_default_backend": default_mpc,
        "mpc_tick_ms_median": mpc[default_mpc]["tick_ms"]["median"],
        "mpc": mpc,
        "wbc_default_backend": default_wbc,
        "wbc_tick_us_median": wbc[default_wbc]["tick_us"]["median"],
        "wbc": wbc,
        "control_step_us": _stats(rec.step_us),
        "loop_rtf": row_clean["duration_s"] / loop_wall,
        "trial_rtf_incl_setup": row_clean["rtf"],
        "recorded_run_outcome": row["outcome"],
    }


def _print_table(res: dict[str, Any]) -> None:
    print(
        f"rough terrain d=0.3, raibert, 0.4 m/s, {res['trial']['duration_s']:.1f} s: "
        f"{res['trial']['outcome']}"
    )
    m = res["mj_step_us"]
    print(f"{'bare mj_step':<34}{m['median']:>10.1f} us {m['p99']:>10.1f} us (p99)")
    print("MPC tick (build + solve), per backend:")
    for name, r in res["mpc"].items():
        star = " *" if name == res["mpc_default_backend"] else ""
        t, s = r["tick_ms"], r["solve_ms"]
        print(
            f"  {name + star:<32}{t['median']:>10.3f} ms {t['p99']:>10.3f} ms (p99)   "
            f"solve {s['median']:.3f} ms   failures {r['failures']}"
        )
    print("WBC tick, per backend:")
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
    print("targets: MPC <= 0.5 ms, WBC <= 150 us, loop >= 5x   (* = default backend)")
    for key, target in TARGETS.items():
        val = res[key]
        ok = val >= target if key == "loop_rtf" else val <= target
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
