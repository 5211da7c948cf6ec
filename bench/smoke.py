"""Smoke benchmark: a small grid run end to end, then its invariants checked.

    python -m bench.smoke [--out results/smoke] [--workers 2]
    python -m bench.compare --smoke [...]                      (the same)

Grid: raibert and quadsdk (no checkpoint needed) × flat, rough × difficulty 0.5 × 2 seeds × 5 s
(8 trials, about a minute on 2 cores). Invariants: one row per trial in grid order, schema
valid on read, a finite number wherever one is due, no crashed or timed-out trial, every
planner met the same trials, report.md and every plot written. Exit code 1 on a violation
(each printed), 2 on bad input.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from bench.grid import GridConfig, available_planners, build_grid
from bench.plots import PLOTS
from bench.schema import NOT_SIMULATED, PAIR_COLUMNS, SchemaError, nan_violations, read_csv
from bench.spec import TrialSpec
from sim.exceptions import StepbenchError

SMOKE_OUT = Path("results/smoke")


SMOKE_PLANNERS = ("raibert", "quadsdk")
"""Planners that need no trained checkpoint (the default set's first two if these are absent)."""


def smoke_planners() -> tuple[str, ...]:
    known = available_planners()
    chosen = tuple(p for p in SMOKE_PLANNERS if p in known)
    return chosen if len(chosen) == 2 else known[:2]


def smoke_grid(duration: float = 5.0) -> GridConfig:
    return GridConfig(
        planners=smoke_planners(),
        terrains=("flat", "rough"),
        difficulties=(0.5,),
        seeds=2,
        duration=duration,
    )


def check_invariants(directory: Path, specs: Sequence[TrialSpec]) -> list[str]:
    """Every violated invariant of a results directory made from `specs` (empty: all hold)."""
    directory = Path(directory)
    try:
        df = read_csv(directory / "trials.csv")
    except SchemaError as exc:
        return [f"schema: {exc}"]
    bad: list[str] = []
    want = [s.trial_id for s in specs]
    got = df.trial_id.tolist()
    if len(got) != len(want):
        bad.append(f"rows: {len(got)} rows for {len(want)} trials")
    if got != want:
        missing = sorted(set(want) - set(got))
        extra = sorted(set(got) - set(want))
        bad.append(f"rows: not the grid in order (missing {missing[:3]}, extra {extra[:3]})")
    bad += nan_violations(df)
    for _, r in df[df.outcome.isin(NOT_SIMULATED)].iterrows():
        bad.append(f"{r.trial_id}: {r.outcome} ({r.error})")
    keys = {
        p: set(map(tuple, g[list(PAIR_COLUMNS)].astype(str).to_numpy().tolist()))
        for p, g in df.groupby("planner")
    }
    if len({frozenset(k) for k in keys.values()}) > 1:
        bad.append("pairing: the planners did not meet the same trials")
    if not (directory / "report.md").is_file():
        bad.append("report: report.md missing")
    for name in PLOTS:
        if not (directory / "plots" / f"{name}.png").is_file():
            bad.append(f"report: plots/{name}.png missing")
    return bad


def main(argv: Sequence[str] | None = None) -> int:
    from bench.compare import OneLineParser, add_run_arguments, run_and_report
    from bench.runner import RunConfig

    p = OneLineParser(prog="python -m bench.smoke", description=__doc__.split("\n")[0])
    p.add_argument("--out", default=str(SMOKE_OUT), help="results directory (replaced)")
    p.add_argument("--duration", type=float, default=5.0, help="[s] per trial")
    add_run_arguments(p, workers=2)
    a = p.parse_args(argv)
    grid = smoke_grid(a.duration)
    run = RunConfig(
        out=Path(a.out),
        workers=a.workers,
        executor=a.executor,
        address=a.address,
        overwrite=True,
        trial_timeout=a.trial_timeout,
        progress=not a.no_progress,
    )
    try:
        specs = build_grid(grid)
        run_and_report(grid, run)
    except StepbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    bad = check_invariants(run.out, specs)
    df = pd.read_csv(run.out / "trials.csv")
    outcomes = ", ".join(f"{k} {v}" for k, v in df.outcome.value_counts().sort_index().items())
    if bad:
        for line in bad:
            print(f"smoke violation: {line}", file=sys.stderr)
        print(f"smoke: FAILED, {len(bad)} violations ({outcomes}) in {run.out}")
        return 1
    print(f"smoke: OK, {len(df)} trials ({outcomes}), invariants hold; results in {run.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["check_invariants", "main", "smoke_grid"]
