"""report.md and plots/*.png of a results directory, regenerated from trials.csv alone.

    python -m bench.report DIR

Sections: outcomes, success rate per terrain and difficulty (95 % Wilson intervals), with
Quad-SDK's fixed worlds (sim.quadsdk_worlds) their own table of successes and distance, paired
comparisons of planners on the same trials (exact McNemar, paired bootstrap), interquartile
means of the stability margins (stratified bootstrap intervals), probability of improvement,
what predicts a fall (bench.predict: ROC AUC and lead time of every stability column), failure
modes and solver-failure totals; with faults, a faults section (success and time to
failure after the fault per planner and fault set, detection latency, recovery time and
distance after the fault, the drawn faults of each seed, and the margin traces of a
representative trial per planner from traces/<trial_id>.npz).
manifest.json, when present, only adds provenance.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from bench import levels, predict, stats
from bench.manifest import read_manifest
from bench.plots import FAULT_PLOTS, PLOTS, fault_sets, fault_traces, plot_all
from bench.schema import OUTCOMES, PAIR_COLUMNS, SchemaError, read_csv
from sim.exceptions import StepbenchError
from sim.quadsdk_worlds import WORLDS

CSV_NAME = "trials.csv"
REPORT = "report.md"
PLOTS_DIR = "plots"
TRACES_DIR = "traces"
FAULT_TRACES = "fault_traces"
MAX_FAULT_ROWS = 24
"""Pairings listed in the drawn-faults table."""
MARGINS = (
    "margin_min",
    "margin_mean",
    "margin_p05",
    "zmp_margin_min",
    "cop_margin_min",
    "zmp_cop_dist_max",
    "cop_ip_tilt_max",
)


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


def _worlds_section(df: pd.DataFrame, planners: list[str]) -> str:
    """Successes / trials and median distance per Quad-SDK world and planner."""
    out = [
        "## Quad-SDK's test worlds\n",
        "Fixed terrains after Quad-SDK's gazebo worlds (sim.quadsdk_worlds): one feature 3 m "
        "ahead of the spawn, the same for every seed (the seed varies the start pose). Cells: "
        "successes/trials and the median distance walked along the command [m].\n",
    ]
    rows = []
    for world in (w for w in WORLDS if w in set(df.terrain)):
        t = df[df.terrain == world]
        cells: list[object] = [world, WORLDS[world].summary]
        for p in planners:
            r = t[t.planner == p]
            if r.empty:
                cells.append("–")
                continue
            dist = float(r.distance_m.median())
            cells.append(f"{int(r.success.sum())}/{len(r)}, {_f(dist, 2)} m")
        rows.append(cells)
    out.append(md_table(["world", "geometry", *planners], rows))
    return "\n".join(out)


def _pair_row(label: str, r) -> list:
    """One row of the paired-comparison table."""
    return [
        label,
        f"{r.a} vs {r.b}",
        r.pairs,
        r.both,
        r.a_only,
        r.b_only,
        r.neither,
        f"{_f(r['diff'], 2)} [{_f(r.diff_lo, 2)}, {_f(r.diff_hi, 2)}]",
        _p(r.p_mcnemar),
    ]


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
        rows = [
            _pair_row(f"{r.difficulty:g}", r) for _, r in per[per.terrain == terrain].iterrows()
        ]
        rows += [_pair_row("all", r) for _, r in pooled[pooled.terrain == terrain].iterrows()]
        header = ["difficulty", "pair", "pairs", "both", "a_only", "b_only", "neither", "diff", "p"]
        out.append(f"### {terrain}\n\n" + md_table(header, rows))
    if df.terrain.nunique() > 1:
        whole = stats.paired_success(df, by=())
        rows = [_pair_row("all", r) for _, r in whole.iterrows()]
        out.append(
            "### whole grid (every terrain and difficulty pooled)\n\n" + md_table(header, rows)
        )
    return "\n".join(out)


def _margin_section(df: pd.DataFrame, planners: list[str]) -> str:
    out = [
        "## Stability criteria: interquartile mean [95% stratified bootstrap]\n",
        "Margins: signed distances [m] to the support region (all four feet, swing feet "
        "projected to the ground; > 0 inside) of the COM, the filtered ZMP and the COP; "
        "zmp_cop_dist_max: largest ZMP-COP distance [m]; cop_ip_tilt_max: largest tilt of the "
        "COP-COM pendulum [rad] (bench.stability). Strata: the difficulties of each terrain. "
        "n: trials with a value.\n",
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


def _ttf(v: pd.Series) -> str:
    v = v.dropna().to_numpy(float)
    if not len(v):
        return "–"
    return f"{float(np.median(v)):.2f} [{v.min():.2f}, {v.max():.2f}]"


def representative(df: pd.DataFrame, traces: Path | None = None) -> pd.DataFrame:
    """One trial per planner of the same pairing (terrain, difficulty, seed, command, faults):
    the first in grid order where every planner's trial has a trace (when `traces` is given),
    preferring pairings whose planners' outcomes differ, then those where the fault took
    effect for every planner. Empty when there is none."""
    planners = stats.planners_of(df)
    best, best_key = None, None
    for i, (_, g) in enumerate(df.groupby(list(PAIR_COLUMNS), sort=False, dropna=False)):
        if sorted(g.planner) != sorted(planners):
            continue
        if traces is not None and not all((traces / f"{t}.npz").is_file() for t in g.trial_id):
            continue
        occurred = g.faults_occurred.fillna(0).astype(int)
        key = (g.outcome.nunique() > 1, bool((occurred > 0).all()), -i)
        if best_key is None or key > best_key:
            best, best_key = g, key
    if best is None:
        return df.iloc[0:0]
    return best.set_index("planner").loc[planners].reset_index()[df.columns]


def _faults_section(df: pd.DataFrame, planners: list[str], traced: pd.DataFrame | None) -> str:
    out = [
        "## Faults\n",
        "Fault scenarios (sim.faults.FAULTS) drawn from the trial seed: every planner meets the "
        "same fault at the same time. *took effect*: trials that reached a fault's onset "
        "(ice: a foot in contact on the patch). *failed after*: failed after the onset of a "
        "fault; time to failure is counted from the onset of the last fault before the end. "
        "Feasible: static feasible region (bench.feasible) checked every 0.1 s, swing feet "
        "projected to the ground; margin in m (> 0 inside).\n",
    ]
    rows = []
    for fs in fault_sets(df):
        t = df[df.faults == fs]
        for p in planners:
            r = t[t.planner == p]
            if r.empty:
                continue
            n, k = len(r), int(r.success.sum())
            lo, hi = stats.wilson(k, n)
            occurred = r.faults_occurred.fillna(0).astype(int) > 0
            failed = ~r.success
            rows.append(
                [
                    fs,
                    p,
                    n,
                    int(occurred.sum()),
                    f"{k}/{n} = {_f(k / n, 2)} [{_f(lo, 2)}, {_f(hi, 2)}]",
                    int((failed & ~occurred).sum()),
                    int((failed & occurred).sum()),
                    _ttf(r.time_to_failure_after_fault_s),
                    _f(float(r.feasible_fraction.mean()), 2),
                    _f(float(r.feasible_margin_min.median())),
                ]
            )
    header = [
        "faults",
        "planner",
        "trials",
        "took effect",
        "success (95% Wilson)",
        "failed before fault",
        "failed after",
        "time to failure after fault [s]: median [min, max]",
        "feasible fraction (mean)",
        "feasible margin min (median)",
    ]
    out.append(md_table(header, rows))
    out.append(_fault_response(df, planners))
    multi = [fs for fs in fault_sets(df) if "," in fs]
    if multi:
        out.append("\n### Failures by the last fault before the end\n")
        rows = []
        for fs in multi:
            t = df[(df.faults == fs) & ~df.success & df.fault_last.ne("")]
            for (p, last), g in t.groupby(["planner", "fault_last"], sort=False):
                rows.append([fs, p, last, len(g), _ttf(g.time_to_failure_after_fault_s)])
        out.append(
            md_table(["faults", "planner", "last fault", "failures", "time to failure [s]"], rows)
        )
    out.append("\n### Drawn faults per trial\n")
    rows = []
    groups = df[df.faults != ""].groupby(list(PAIR_COLUMNS), sort=False, dropna=False)
    for i, (_, g) in enumerate(groups):
        if i == MAX_FAULT_ROWS:
            rows.append(["…", "", "", "", f"{groups.ngroups - MAX_FAULT_ROWS} more pairings"])
            break
        first = g.iloc[0]
        cells = [first.terrain, f"{first.difficulty:g}", first.seed, first.fault_desc or "–"]
        res = []
        for p in planners:
            r = g[g.planner == p]
            if len(r):
                r = r.iloc[0]
                res.append(f"{p}: {r.outcome} at {_f(float(r.duration_s), 2)} s")
        rows.append([*cells, "; ".join(res)])
    out.append(md_table(["terrain", "difficulty", "seed", "faults drawn", "outcomes"], rows))
    out.append("\n### Margin traces of a representative trial per planner\n")
    if traced is not None and len(traced):
        first = traced.iloc[0]
        outcomes = "; ".join(
            f"{r.planner}: {r.outcome} at {_f(float(r.duration_s), 2)} s"
            for _, r in traced.iterrows()
        )
        out.append(
            f"{first.terrain}, difficulty {first.difficulty:g}, seed {first.seed} ({outcomes}): "
            "the first pairing whose outcomes differ between planners, else the first where "
            "the fault took effect for all. Signed distance to the support polygon of the "
            "COM, COP and ZMP ground points, and of the COM to the feasible region (dots); "
            "red lines: fault onsets.\n"
        )
        out.append(f"![{FAULT_TRACES}]({PLOTS_DIR}/{FAULT_TRACES}.png)\n")
    else:
        out.append(f"No trace files ({TRACES_DIR}/<trial_id>.npz) for these trials.\n")
    out.append("\n".join(f"![{n}]({PLOTS_DIR}/{n}.png)" for n in FAULT_PLOTS) + "\n")
    return "\n".join(out)


def _median(v: pd.Series, scale: float = 1.0, digits: int = 2) -> str:
    v = v.dropna().to_numpy(float)
    return _f(float(np.median(v)) * scale, digits) if len(v) else "–"


def _fault_response(df: pd.DataFrame, planners: list[str]) -> str:
    """Detection, recovery and distance after the fault per fault set and planner, over the
    trials where a fault took effect (bench.fault_metrics)."""
    rows = []
    for fs in fault_sets(df):
        for p in planners:
            r = df[(df.faults == fs) & (df.planner == p) & df.fault_time_s.notna()]
            if r.empty:
                continue
            n = len(r)
            rows.append(
                [
                    fs,
                    p,
                    n,
                    f"{int(r.detection_time_s.notna().sum())}/{n}",
                    _median(r.detection_latency_s, 1e3, 0),
                    f"{int(r.recovery_time_s.notna().sum())}/{n}",
                    _median(r.recovery_time_s),
                    _median(r.distance_after_fault_m),
                    _median(r.cop_ip_tilt_max_after_fault),
                    _median(r.zmp_cop_dist_max_after_fault, digits=3),
                ]
            )
    header = [
        "faults",
        "planner",
        "took effect",
        "detected",
        "detection latency [ms]",
        "stood on 3 legs",
        "recovery time [s]",
        "distance after fault [m]",
        "COP-IP tilt max, 1 s after [rad]",
        "ZMP-COP max, 1 s after [m]",
    ]
    return (
        "\n### Detection, recovery and distance after the fault\n\n"
        "Trials where a fault took effect; medians. *stood on 3 legs*: base height back within "
        "5 cm of the three-legged stand height and held 0.5 s (recovery time from the onset).\n\n"
        + md_table(header, rows)
    )


def render(
    df: pd.DataFrame,
    manifest: dict | None = None,
    title: str = "results",
    traced: pd.DataFrame | None = None,
) -> str:
    """The markdown report of a trials frame (`traced`: the trials plotted in
    plots/fault_traces.png, if any)."""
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
            *([_worlds_section(df, planners)] if df.terrain.isin(list(WORLDS)).any() else []),
            _paired_section(df, planners),
            levels.section(df, md_table),
            _margin_section(df, planners),
            predict.section(df, md_table),
            _failure_section(df),
            *([_faults_section(df, planners, traced)] if fault_sets(df) else []),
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
    traced = None
    if fault_sets(df):
        for name, fn in FAULT_PLOTS.items():
            fn(df, directory / PLOTS_DIR / f"{name}.png")
        traces = directory / TRACES_DIR
        rows = representative(df[df.faults != ""], traces)
        png = directory / PLOTS_DIR / f"{FAULT_TRACES}.png"
        if len(rows) and fault_traces(rows, traces, png) is not None:
            traced = rows
    path = directory / REPORT
    text = render(df, read_manifest(directory), directory.name, traced)
    path.write_text(text, encoding="utf-8")
    return path


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.report", description=__doc__.split("\n")[0])
    p.add_argument("directory", help="results directory holding trials.csv")
    a = p.parse_args(argv)
    from bench.manifest import warn_version_mismatches

    try:
        warn_version_mismatches(Path(a.directory))
        path = generate(a.directory)
    except StepbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["generate", "main", "md_table", "render", "representative"]
