"""Compare footstep planners on a grid of trials and write a report.

    python -m bench.compare --terrain rough                 # default grid for one family
    python -m bench.compare --terrain all --workers 2 --resume
    python -m bench.compare --terrain quadsdk_worlds --seeds 10 --duration 15  # Quad-SDK's worlds
    python -m bench.compare --terrain-file my.npy --terrain-resolution 0.04
    python -m bench.compare --smoke                         # small grid + invariant checks

    python -m bench.compare --terrain rough --faults calf_loss,push   # fault scenarios

Writes OUT/trials.csv, OUT/manifest.json, OUT/report.md and OUT/plots/*.png (OUT defaults
to results/<terrain>); with --faults also OUT/traces/<trial_id>.npz (margin traces for the
report's faults section). Bad input: a one-line error naming the valid choices, exit code 2,
nothing written. Ctrl-C keeps every finished row; rerun with --resume to finish.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from bench.grid import (
    DEFAULT_DIFFICULTIES,
    DEFAULT_DURATION,
    DEFAULT_SEEDS,
    GridConfig,
    terrain_names,
)
from bench.runner import RunConfig, RunResult, run_grid
from bench.stability import MetricsConfig
from sim.exceptions import StepbenchError
from sim.faults import FAULTS, check_fault_names
from sim.robot import ROBOTS


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line on stderr and exit code 2."""

    def error(self, message: str) -> NoReturn:
        print(f"error: {message}", file=sys.stderr)
        raise SystemExit(2)


def comma_list(kind: Callable[[str], Any], what: str) -> Callable[[str], tuple]:
    def parse(text: str) -> tuple:
        items = [s.strip() for s in text.split(",") if s.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"empty {what} list")
        try:
            return tuple(kind(s) for s in items)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a comma list of {what}: {text!r}") from None

    return parse


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def add_run_arguments(p: argparse.ArgumentParser, workers: int | None = None) -> None:
    """Options of how to run (shared with bench.smoke)."""
    p.add_argument(
        "--workers",
        type=int,
        default=workers or default_workers(),
        help="trials at once (default: available CPUs)",
    )
    p.add_argument("--executor", default="local", help="local (default) or ray")
    p.add_argument("--address", default=None, help="Ray cluster address (--executor ray)")
    p.add_argument(
        "--trial-timeout",
        type=float,
        default=None,
        help="wall-clock limit per trial [s] (default 60 + 10 x duration)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def parser() -> OneLineParser:
    p = OneLineParser(prog="python -m bench.compare", description=__doc__.split("\n")[0])
    p.add_argument(
        "--smoke",
        action="store_true",
        help="run the smoke grid and check its invariants (see bench.smoke)",
    )
    p.add_argument(
        "--terrain",
        default="rough",
        help="a family or world, a comma list, 'all' (the seven families) or 'quadsdk_worlds' "
        f"(Quad-SDK's test worlds, one difficulty each): {', '.join(terrain_names())} "
        "(default rough)",
    )
    p.add_argument(
        "--planners",
        type=comma_list(str, "planner names"),
        default=(),
        help="comma list (default: raibert,quadsdk,residual_100hz, planners.registry."
        "DEFAULT_PLANNERS); a name may be a built-in (raibert, quadsdk, residual, "
        "residual_100hz), a plugin "
        "(entry point stepbench.planners), package.module:ClassName or path/to/file.py:ClassName",
    )
    p.add_argument(
        "--planner",
        action="append",
        default=[],
        help="one more planner (repeatable), e.g. examples/lookahead_planner.py:LookaheadPlanner",
    )
    p.add_argument(
        "--difficulties",
        type=comma_list(float, "numbers"),
        default=DEFAULT_DIFFICULTIES,
        help="comma list in [0, 1]",
    )
    p.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, help="how many seeds")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=DEFAULT_DURATION, help="[s] per trial")
    p.add_argument(
        "--vx",
        type=comma_list(float, "numbers"),
        default=(0.5,),
        help="[m/s]; a comma list runs every trial at each speed (e.g. 0.49,0.5,0.51: "
        "replicates of each terrain seed, whose outcomes differ at high difficulty)",
    )
    p.add_argument("--vy", type=float, default=0.0, help="[m/s]")
    p.add_argument("--yaw-rate", type=float, default=0.0, help="[rad/s]")
    p.add_argument("--path", default=None, help="reference path instead of a velocity")
    p.add_argument("--gait", default="trot")
    p.add_argument("--terrain-file", default=None, help="a heightfield .npy to run instead")
    p.add_argument("--terrain-resolution", type=float, default=None, help="its spacing [m]")
    p.add_argument(
        "--faults",
        type=comma_list(str, "fault names"),
        default=(),
        help=f"comma list carried into every trial: {', '.join(FAULTS)}",
    )
    p.add_argument("--checkpoint", default=None, help="residual-policy checkpoint")
    p.add_argument("--robot", default="go2", help=f"one of {', '.join(ROBOTS)} (default go2)")
    p.add_argument("--out", default=None, help="results directory (default results/<terrain>)")
    p.add_argument("--resume", action="store_true", help="run only the trials OUT lacks")
    p.add_argument(
        "--rerun-planner",
        action="append",
        default=[],
        help="with --resume: run this planner's rows again (e.g. after its checkpoint changed)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace the results in OUT")
    p.add_argument("--no-report", action="store_true", help="skip report.md and plots")
    add_run_arguments(p)
    return p


def grid_from_args(a: argparse.Namespace) -> GridConfig:
    terrains = tuple(t.strip() for t in a.terrain.split(",") if t.strip())  # groups: resolved()
    return GridConfig(
        planners=tuple(a.planners) + tuple(p for p in a.planner if p not in a.planners),
        terrains=terrains,
        difficulties=tuple(a.difficulties),
        seeds=a.seeds,
        first_seed=a.first_seed,
        duration=a.duration,
        commands=tuple((vx, a.vy, a.yaw_rate) for vx in a.vx),
        path=a.path,
        gait=a.gait,
        terrain_file=a.terrain_file,
        terrain_resolution=a.terrain_resolution,
        checkpoint=a.checkpoint,
        faults=tuple(a.faults),
        robot=a.robot,
    )


def default_out(a: argparse.Namespace) -> Path:
    name = Path(a.terrain_file).stem if a.terrain_file else a.terrain.replace(",", "-")
    return Path("results") / name


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def run_and_report(grid: GridConfig, run: RunConfig, report: bool = True) -> RunResult:
    """run_grid, then the report; SIGTERM is handled like Ctrl-C (rows kept)."""
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        result = run_grid(grid, run)
    finally:
        signal.signal(signal.SIGTERM, previous)
    if report:
        from bench.report import generate

        generate(run.out)
    return result


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--smoke" in argv:
        from bench import smoke

        return smoke.main([x for x in argv if x != "--smoke"])
    a = parser().parse_args(argv)
    out = Path(a.out) if a.out else default_out(a)
    try:
        check_fault_names(a.faults)
    except StepbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    # fault grids keep each trial's margin traces beside the CSV (the report plots them)
    traces = str(out.resolve() / "traces") if a.faults else None
    run = RunConfig(
        out=out,
        workers=a.workers,
        executor=a.executor,
        address=a.address,
        resume=a.resume,
        overwrite=a.overwrite,
        rerun_planners=tuple(a.rerun_planner),
        trial_timeout=a.trial_timeout,
        metrics=MetricsConfig(trace_dir=traces),
        progress=not a.no_progress,
    )
    try:
        result = run_and_report(grid_from_args(a), run, report=not a.no_report)
    except StepbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"interrupted: finished rows kept in {out}/trials.csv; rerun with --resume",
            file=sys.stderr,
        )
        return 130
    summary = ", ".join(f"{k} {v}" for k, v in sorted(result.outcomes.items())) or "nothing to run"
    print(f"{result.n_run} of {result.n_trials} trials run ({summary}); results in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["OneLineParser", "grid_from_args", "main", "parser", "run_and_report"]
