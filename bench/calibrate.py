"""Difficulty calibration: does each family's difficulty axis span the planners' range?

A family is calibrated when, measured on VALIDATION seeds (sim.seeds; never reference or
held-out ones, which nothing may be tuned on):

- at its lowest difficulty every planner succeeds in >= 90 % of the trials (`EASY`);
- at its highest difficulty the best planner succeeds in <= 20 % (`HARD`);
- the best planner's 50 % point lies in [0.3, 0.9] (`MIDPOINT`): the first difficulty at
  which its success rate, linearly interpolated between the grid's difficulties, falls to
  0.5. The best planner is the one with the highest mean success over the difficulties.

Usage: run a grid on validation seeds, then analyse it::

    .venv/bin/python -m bench.compare --terrain all --difficulties 0,0.2,0.4,0.6,0.8,1 \\
        --seeds 10 --first-seed 500 --duration 15 --out results/calibration --resume
    .venv/bin/python -m bench.calibrate results/calibration    # prints + writes calibration.md

Exit code 2, one line, nothing written, when the directory is unreadable or any of its trials
ran on a seed outside VALIDATION.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from bench.schema import SchemaError, read_csv
from sim.exceptions import StepbenchError
from sim.seeds import VALIDATION

EASY = 0.9
"""Every planner's success rate at the lowest difficulty, at least."""
HARD = 0.2
"""The best planner's success rate at the highest difficulty, at most."""
MIDPOINT = (0.3, 0.9)
"""Where the best planner's 50 % point must lie."""
REPORT = "calibration.md"


def half_point(difficulty: np.ndarray, rate: np.ndarray) -> float:
    """First difficulty where the piecewise-linear success curve falls to 0.5 (NaN: never
    below 0.5 on the grid; the lowest difficulty if it starts below)."""
    order = np.argsort(difficulty)
    d, r = np.asarray(difficulty, float)[order], np.asarray(rate, float)[order]
    if r[0] <= 0.5:
        return float(d[0])
    for i in range(1, len(d)):
        if r[i] <= 0.5:
            return float(d[i - 1] + (r[i - 1] - 0.5) / (r[i - 1] - r[i]) * (d[i] - d[i - 1]))
    return math.nan


def calibration_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per family: the success rates at both ends, the best planner, its 50 % point, the
    three checks and whether all pass."""
    rows = []
    sim = df.assign(success=df.outcome == "success")
    for terrain, g in sim.groupby("terrain", sort=False):
        rates = g.groupby(["planner", "difficulty"]).success.mean().unstack("difficulty")
        lo, hi = float(rates.columns.min()), float(rates.columns.max())
        best = str(rates.mean(axis=1).idxmax())
        mid = half_point(rates.columns.to_numpy(float), rates.loc[best].to_numpy(float))
        easy_min = float(rates[lo].min())
        hard_best = float(rates.loc[best, hi])
        checks = {
            "easy_ok": easy_min >= EASY,
            "hard_ok": hard_best <= HARD,
            "mid_ok": bool(MIDPOINT[0] <= mid <= MIDPOINT[1]),
        }
        rows.append(
            {
                "terrain": terrain,
                "d_lo": lo,
                "d_hi": hi,
                "easy_min": easy_min,
                "easy_worst": str(rates[lo].idxmin()),
                "best": best,
                "hard_best": hard_best,
                "half_point": mid,
                **checks,
                "calibrated": all(checks.values()),
            }
        )
    return pd.DataFrame(rows)


def rates_table(df: pd.DataFrame) -> pd.DataFrame:
    """Success rate per family, difficulty and planner (planners as columns)."""
    sim = df.assign(success=df.outcome == "success")
    return sim.groupby(["terrain", "difficulty", "planner"], sort=False).success.mean().unstack()


def render(df: pd.DataFrame, title: str = "calibration") -> str:
    from bench.axes import axes
    from bench.report import md_table

    axis = axes()
    t = calibration_table(df)
    rates = rates_table(df)
    planners = list(rates.columns)
    n = df.groupby(["terrain", "difficulty", "planner"]).size()
    out = [
        f"# stepbench: {title}\n",
        f"{len(df)} trials on validation seeds {int(df.seed.min())}–{int(df.seed.max())}. "
        f"Rule: at the lowest difficulty every planner ≥ {EASY:.0%}; at the highest the best "
        f"planner ≤ {HARD:.0%}; the best planner's 50 % point in [{MIDPOINT[0]}, "
        f"{MIDPOINT[1]}].\n",
        md_table(
            [
                "terrain",
                "difficulty 0 → 1",
                "easy: worst planner",
                "hard: best planner",
                "50 % point",
                "calibrated",
            ],
            [
                [
                    r.terrain,
                    axis.get(r.terrain, ""),
                    f"{r.easy_worst} {r.easy_min:.0%} {'ok' if r.easy_ok else 'FAILS'}",
                    f"{r.best} {r.hard_best:.0%} {'ok' if r.hard_ok else 'FAILS'}",
                    f"{r.half_point:.2f} {'ok' if r.mid_ok else 'FAILS'}",
                    "yes" if r.calibrated else "no",
                ]
                for r in t.itertuples()
            ],
        ),
        "\nSuccess rate per family and difficulty (trials per cell in brackets):\n",
        md_table(
            ["terrain", "difficulty", *planners],
            [
                [
                    terrain,
                    f"{d:.2f}",
                    *[
                        f"{rates.loc[(terrain, d), p]:.0%} ({int(n[(terrain, d, p)])})"
                        for p in planners
                    ],
                ]
                for terrain, d in rates.index
            ],
        ),
    ]
    return "\n".join(out) + "\n"


def load_validation_trials(directory: Path) -> pd.DataFrame:
    """The trials of DIR/trials.csv; ConfigError-like StepbenchError when any seed is not a
    validation seed or there are none."""
    df = read_csv(directory / "trials.csv")
    if df.empty:
        raise SchemaError(f"{directory}/trials.csv: no trials")
    bad = sorted({int(s) for s in df.seed if int(s) not in VALIDATION})
    if bad:
        raise SchemaError(
            f"calibration uses validation seeds only ({VALIDATION.start}-{VALIDATION.stop - 1}); "
            f"{directory} has seeds {bad[:5]}{' ...' if len(bad) > 5 else ''}"
        )
    if df.difficulty.nunique() < 2:
        raise SchemaError(f"{directory}: calibration needs two or more difficulties")
    return df


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m bench.calibrate", description=__doc__.split("\n")[0]
    )
    p.add_argument("directory", help="results directory of a grid on validation seeds")
    a = p.parse_args(argv)
    directory = Path(a.directory)
    try:
        df = load_validation_trials(directory)
    except (StepbenchError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    text = render(df, directory.name)
    (directory / REPORT).write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["EASY", "HARD", "MIDPOINT", "calibration_table", "half_point", "main", "render"]
