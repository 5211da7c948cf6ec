"""How much of a grid's outcome is the planner and how much is the trial: agreement tables.

    python -m bench.agreement results/teacher_variants_075 [MORE_DIRS ...] [--planners a,b,...]

Reads ``trials.csv`` of one or more results directories (bench.compare's; several: grids of
the same trials, each planner in one of them) and prints, as markdown:

1. per family, the successes of each planner (columns in grid order);
2. how many of the planners walk each trial: the number of trials walked by exactly k of
   the n planners, k = 0 … n, per family and in all, with the trials some planner walks
   ("any") and those every planner walks ("all");
3. every pair of planners on the trials both ran: only A walked : only B walked, the exact
   McNemar p (bench.stats.paired_success) and the disagreement, the share of trials on
   which the two differ;
4. for a grid of several commands (``bench.compare --vx 0.49,0.5,0.51``: replicates of
   each terrain seed), per planner the terrain seeds walked at exactly k of the m commands
   and those whose outcome every command shares.

A grid of near-identical planners on which the counts of (2) pile up at 0 and n says the
trials decide the outcome; counts spread over 1 … n − 1 say small changes of the footholds
decide it, and (3)'s disagreement between two such planners is the floor below which no
difference between them can be resolved. Tables 1 and 2 count the trials every listed
planner ran.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

from bench.compare import OneLineParser
from bench.schema import PAIR_COLUMNS
from bench.stats import paired_success, planners_of
from bench.verdict import family_order, load_trials
from planners.registry import display_name
from sim.exceptions import ConfigError, StepbenchError


def _keys(df: pd.DataFrame, columns: list[str]) -> pd.Series:
    """One string per row of ``columns`` joined: the pairing columns hold NaNs (no path, no
    terrain file), which a pivot's or a groupby's index would drop."""
    return df[columns].astype(str).fillna("").agg("|".join, axis=1)


def common_trials(df: pd.DataFrame, planners: list[str]) -> pd.DataFrame:
    """Success (bool) per trial (rows: terrain and the trial's PAIR_COLUMNS joined) and
    planner (columns), the trials every one of ``planners`` ran."""
    sub = df[df.planner.isin(planners)]
    trial = _keys(sub, list(PAIR_COLUMNS))
    wide = (
        sub.assign(trial=trial)
        .drop_duplicates(["terrain", "trial", "planner"])
        .set_index(["terrain", "trial", "planner"])
        .success.unstack("planner")
    )
    return wide.dropna()[planners].astype(bool)


def walked_by_count(wide: pd.DataFrame) -> pd.DataFrame:
    """Trials walked by exactly k of the planners, k = 0 … n (columns), per family (rows)
    and in all (the last row), with "any" and "all"."""
    n = wide.shape[1]
    k = wide.sum(axis=1).astype(int)
    fam = wide.index.get_level_values("terrain")
    counts = pd.crosstab(fam, k).reindex(columns=range(n + 1), fill_value=0)
    counts.loc["all"] = counts.sum(axis=0)
    counts["any"] = counts[list(range(1, n + 1))].sum(axis=1)
    counts["every"] = counts[n]
    counts["trials"] = counts[list(range(n + 1))].sum(axis=1)
    return counts


def pair_table(df: pd.DataFrame, planners: list[str]) -> pd.DataFrame:
    """Every pair of ``planners`` over the whole frame: the discordant counts, p and the
    share of paired trials on which they differ."""
    t = paired_success(df[df.planner.isin(planners)], by=(), n_boot=1)
    t["disagree"] = (t.a_only + t.b_only) / t.pairs.where(t.pairs > 0, np.nan)
    return t[["a", "b", "pairs", "a_only", "b_only", "p_mcnemar", "disagree"]]


COMMAND_COLUMNS = ("vx", "vy", "yaw_rate")
"""The pairing columns of a trial's command: a grid with several (bench.compare --vx 0.49,0.5)
runs replicates of each terrain seed."""


def replicate_table(df: pd.DataFrame, planners: list[str]) -> pd.DataFrame | None:
    """Per planner (rows), the terrain seeds (trials up to the command) walked at exactly k
    of the grid's m commands, k = 0 … m (columns), and "same": those whose outcome is the
    same at every command (k = 0 or m). None for a grid of one command."""
    keys = [c for c in PAIR_COLUMNS if c not in COMMAND_COLUMNS]
    sub = df[df.planner.isin(planners)]
    m = len(sub[list(COMMAND_COLUMNS)].drop_duplicates())
    if m < 2:
        return None
    seed = _keys(sub, keys)
    per = sub.assign(seed_key=seed).groupby(["planner", "seed_key"], sort=False).success
    k = per.sum()[per.count() == m].astype(int)  # the seeds run at every command
    table = pd.crosstab(k.index.get_level_values("planner"), k.to_numpy())
    table = table.reindex(index=planners, columns=range(m + 1), fill_value=0)
    table["same"] = table[0] + table[m]
    table["seeds"] = table[list(range(m + 1))].sum(axis=1)
    return table


def _markdown(df: pd.DataFrame, index_name: str) -> str:
    cols = [str(c) for c in df.columns]
    lines = [f"| {index_name} | " + " | ".join(cols) + " |", "|" + "---|" * (len(cols) + 1)]
    for idx, row in df.iterrows():
        lines.append(f"| {idx} | " + " | ".join(str(v) for v in row.to_numpy()) + " |")
    return "\n".join(lines)


def report(df: pd.DataFrame, planners: list[str]) -> str:
    """The three tables of the module docstring as markdown."""
    wide = common_trials(df, planners)
    if wide.empty:
        raise ConfigError("no trial was run by every planner listed")
    order = [t for t in family_order(df) if t in set(wide.index.get_level_values("terrain"))]
    succ = wide.groupby(level="terrain").sum().reindex(order)
    succ.loc["all"] = succ.sum(axis=0)
    counts = walked_by_count(wide).reindex([*order, "all"])
    pairs = pair_table(df, planners)
    pairs = pairs.assign(
        p_mcnemar=pairs.p_mcnemar.map(lambda p: f"{p:.3g}"),
        disagree=pairs.disagree.map(lambda x: f"{x:.2f}"),
        a_only=pairs.a_only.astype(str) + " : " + pairs.b_only.astype(str),
    ).drop(columns="b_only")
    pairs = pairs.rename(columns={"a_only": "only a : only b"}).set_index("a")
    n = len(planners)
    parts = [
        f"Successes of {n} planners on the {len(wide)} trials all of them ran:",
        _markdown(succ.astype(int), "family"),
        f"Trials walked by exactly k of the {n} planners:",
        _markdown(counts.astype(int), "family"),
        "Pairs (exact McNemar; disagree: share of the trials on which the two differ):",
        _markdown(pairs, "a"),
    ]
    reps = replicate_table(df, planners)
    if reps is not None:
        m = max(c for c in reps.columns if isinstance(c, int))
        parts += [
            f"Terrain seeds walked at exactly k of the {m} commands (same: the outcome is the "
            "same at every command):",
            _markdown(reps.astype(int), "planner"),
        ]
    return "\n\n".join(parts)


def combined(frames: list[pd.DataFrame], where: list[Path]) -> pd.DataFrame:
    """The rows of several grids of the same trials; a planner may come from one only."""
    seen: dict[str, Path] = {}
    for df, path in zip(frames, where, strict=True):
        for planner in planners_of(df):
            if planner in seen:
                raise ConfigError(f"planner {planner!r} is in both {seen[planner]} and {path}")
            seen[planner] = path
    return pd.concat(frames, ignore_index=True)


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog="python -m bench.agreement", description=__doc__.split("\n")[0])
    p.add_argument(
        "results",
        type=Path,
        nargs="+",
        help="results directories (or their trials.csv) of the same trials, each planner in one",
    )
    p.add_argument(
        "--planners",
        default=None,
        help="comma list (default: all, grid order); a reference by its class name",
    )
    a = p.parse_args(argv)
    try:
        df = combined([load_trials(r) for r in a.results], a.results)
        df = df.assign(planner=df.planner.map(display_name))  # class names for references
        present = planners_of(df)
        planners = present if a.planners is None else [s for s in a.planners.split(",") if s]
        unknown = [s for s in planners if s not in present]
        if unknown or len(planners) < 2:
            raise ConfigError(
                f"planners must be two or more of {', '.join(present)}"
                + (f" (unknown: {', '.join(unknown)})" if unknown else "")
            )
        text = report(df, planners)
    except StepbenchError as exc:
        print(f"bench.agreement: {exc}", file=sys.stderr)
        return 2
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
