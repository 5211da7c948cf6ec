"""report.md and plots/*.png of a results directory, regenerated from trials.csv alone.

    python -m bench.report DIR

Sections: outcomes, success rate per terrain and difficulty (95 % Wilson intervals), paired
comparisons of planners on the same trials (exact McNemar, paired bootstrap), interquartile
means of the stability margins (stratified bootstrap intervals), probability of improvement,
failure modes and solver-failure totals. manifest.json, when present, only adds provenance.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from bench import stats
from bench.manifest import read_manifest
from bench.plots import PLOTS, plot_all
from bench.schema import OUTCOMES, SchemaError, read_csv
from sim.exceptions import StepbenchError

CSV_NAME = "trials.csv"
REPORT = "report.md"
PLOTS_DIR = "plots"
MARGINS = ("margin_min", "margin_mean", "margin_p05", "zmp_margin_min", "cop_margin_min")


def _f(x: float, digits: int = 3) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _p(x: float) -> str:
    if math.isnan(x):
        return "–"
    return f"{x:.2g}" if x < 0.001 else f"{x:.3f}"


def md_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A GitHub markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _success_section(df: pd.DataFrame, planners: list[str]) -> str:
    out = [
        "## Success rate (95% Wilson interval)\n",
        "Every trial counts: crashed and timed-out trials are failures (listed below).\n",
    ]
    table = stats.success_table(df)
    for terrain in dict.fromkeys(df.terrain):
        t = table[table.terrain == terrain]
        rows = []
        for d in sorted(t.difficulty.unique()):
            cells = [f"{d:g}"]
            for p in planners:
                r = t[(t.difficulty == d) & (t.planner == p)]
                if r.empty:
                    cells.append("–")
                    continue
                r = r.iloc[0]
                cells.append(
                    f"{r.successes}/{r.n} = {_f(r.rate, 2)} [{_f(r.lo, 2)}, {_f(r.hi, 2)}]"
                )
            rows.append(cells)
        out.append(f"### {terrain}\n\n" + md_table(["difficulty", *planners], rows))
    return "\n".join(out)


def _paired_section(df: pd.DataFrame, planners: list[str]) -> str:
    if len(planners) < 2:
        return "## Paired comparison\n\nOne planner only: nothing to pair.\n"
    out = [
        "## Paired comparison (same terrain, difficulty, seed and command)\n",
        "a_only / b_only: trials only a / only b survived (the discordant pairs). p: exact "
        "McNemar (two-sided binomial test on the discordant pairs). diff: success rate a − b "
        "with a 95% paired-bootstrap interval.\n",
    ]
    per = stats.paired_success(df)
    pooled = stats.paired_success(df, by=("terrain",))
    for terrain in dict.fromkeys(df.terrain):
        rows = []
        for _, r in per[per.terrain == terrain].iterrows():
            rows.append(
                [
                    f"{r.difficulty:g}",
                    f"{r.a} vs {r.b}",
                    r.pairs,
                    r.both,
                    r.a_only,
                    r.b_only,
                    r.neither,
                    f"{_f(r['diff'], 2)} [{_f(r.diff_lo, 2)}, {_f(r.diff_hi, 2)}]",
                    _p(r.p_mcnemar),
                ]
            )
        for _, r in pooled[pooled.terrain == terrain].iterrows():
            rows.append(
                [
                    "all",
                    f"{r.a} vs {r.b}",
                    r.pairs,
                    r.both,
                    r.a_only,
                    r.b_only,
                    r.neither,
                    f"{_f(r['diff'], 2)} [{_f(r.diff_lo, 2)}, {_f(r.diff_hi, 2)}]",
                    _p(r.p_mcnemar),
                ]
            )
        header = ["difficulty", "pair", "pairs", "both", "a_only", "b_only", "neither", "diff", "p"]
        out.append(f"### {terrain}\n\n" + md_table(header, rows))
    return "\n".join(out)


def _margin_section(df: pd.DataFrame, planners: list[str]) -> str:
    out = [
        "## Stability margins: interquartile mean [95% stratified bootstrap]\n",
        "Signed distances to the support polygon [m] (> 0 inside; a two-foot stance is a "
        "segment, so ≤ 0). Strata: the difficulties of each terrain. n: trials with a value.\n",
    ]
    table = stats.margin_table(df, metrics=MARGINS)
    rows = []
    for _, r in table.iterrows():
        cells = [r.terrain, r.planner]
        for m in MARGINS:
            cells.append(f"{_f(r[m])} [{_f(r[m + '_lo'])}, {_f(r[m + '_hi'])}]")
        cells.append(f"{r['margin_min_n']}/{r.trials}")
        rows.append(cells)
    out.append(md_table(["terrain", "planner", *MARGINS, "n"], rows))
    if len(planners) >= 2:
        out.append("\n### Probability of improvement (paired, ties ½)\n")
        rows = []
        for terrain in dict.fromkeys(df.terrain):
            t = df[df.terrain == terrain]
            for a, b in itertools.combinations(planners, 2):
                cells = [terrain, f"P({a} > {b})"]
                for m in ("margin_min", "margin_mean", "progress"):
                    p, n = stats.probability_of_improvement(t, a, b, m)
                    cells.append(f"{_f(p, 2)} (n={n})")
                rows.append(cells)
        out.append(md_table(["terrain", "pair", "margin_min", "margin_mean", "progress"], rows))
    return "\n".join(out)


def _failure_section(df: pd.DataFrame) -> str:
    out = ["## Failure modes\n"]
    counts = stats.outcome_counts(df, by=("planner", "terrain"))
    cols = [o for o in OUTCOMES if o in counts.columns]
    rows = [[r.planner, r.terrain, *(int(r[o]) for o in cols)] for _, r in counts.iterrows()]
    out.append(md_table(["planner", "terrain", *cols], rows))
    out.append("\n## Solver failures\n")
    sf = stats.solver_failures(df)
    rows = [
        [
            r.planner,
            r.terrain,
            r.trials,
            r.solver_failure,
            int(r.mpc_fail),
            int(r.wbc_fail),
            int(r.fallback_ticks),
            r.crashed,
        ]
        for _, r in sf.iterrows()
    ]
    out.append(
        md_table(
            [
                "planner",
                "terrain",
                "trials",
                "solver_failure outcomes",
                "failed MPC solves",
                "failed WBC solves",
                "fallback ticks",
                "crashed / timeout",
            ],
            rows,
        )
    )
    broken = df[df.outcome.isin(("crashed", "timeout"))]
    if len(broken):
        out.append("\n### Crashed and timed-out trials\n")
        out.append(
            md_table(
                ["trial_id", "outcome", "error"],
                [[r.trial_id, r.outcome, r.error] for _, r in broken.iterrows()],
            )
        )
    return "\n".join(out)


def render(df: pd.DataFrame, manifest: dict | None = None, title: str = "results") -> str:
    """The markdown report of a trials frame."""
    planners = stats.planners_of(df)
    counts = df.outcome.value_counts()
    head = [f"# stepbench: {title}\n"]
    if manifest:
        git = manifest.get("git", {})
        grid = manifest.get("config", {}).get("grid", {})
        head.append(
            f"Created {manifest.get('created', '?')}, commit {git.get('commit') or '?'}"
            f"{' (dirty)' if git.get('dirty') else ''}; duration {grid.get('duration', '?')} s, "
            f"seeds {grid.get('first_seed', '?')}..+{grid.get('seeds', '?')}.\n"
        )
    head.append(
        f"{len(df)} trials; planners: {', '.join(planners)}; terrains: "
        f"{', '.join(dict.fromkeys(df.terrain))}. Outcomes: "
        + ", ".join(f"{o} {int(counts.get(o, 0))}" for o in OUTCOMES if counts.get(o, 0))
        + ".\n"
    )
    plots = "\n".join(f"![{n}]({PLOTS_DIR}/{n}.png)" for n in PLOTS)
    return "\n".join(
        [
            *head,
            _success_section(df, planners),
            _paired_section(df, planners),
            _margin_section(df, planners),
            _failure_section(df),
            "## Plots\n",
            plots + "\n",
        ]
    )


def generate(directory: str | Path) -> Path:
    """Write DIR/report.md and DIR/plots/*.png from DIR/trials.csv; return the report path."""
    directory = Path(directory)
    df = read_csv(directory / CSV_NAME)
    if df.empty:
        raise SchemaError(f"{directory / CSV_NAME}: no trials")
    plot_all(df, directory / PLOTS_DIR)
    path = directory / REPORT
    path.write_text(render(df, read_manifest(directory), directory.name), encoding="utf-8")
    return path


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.report", description=__doc__.split("\n")[0])
    p.add_argument("directory", help="results directory holding trials.csv")
    a = p.parse_args(argv)
    try:
        path = generate(a.directory)
    except StepbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["generate", "main", "md_table", "render"]
