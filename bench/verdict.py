"""The benchmark's answer as markdown tables: successes per family, mean ‖a‖, paired tests.

    python -m bench.verdict results/reference [--planner residual_100hz] [--before OLD_trials.csv]
    python -m bench.verdict NEW_RUN --baselines results/heldout   (a folder of one planner)

Reads ``trials.csv`` of a results directory (bench.compare's) and prints, for the README:

1. successes per family and planner (trials of the family in brackets), with the learned
   planner's mean ‖a‖ (12-D residual, per family and over the grid); with ``--before`` the
   learned planner's successes and ‖a‖ of an earlier run of the same trials beside them;
2. the learned planner against each other planner, paired by trial (exact McNemar on the
   seed-paired trials): the whole grid's discordant counts ("only A walked : only B walked")
   and p, the families where p < 0.05, and whether it is significantly worse nowhere.

``--baselines DIR`` takes the other planners' rows from another results directory (the
trials the learned planner ran, e.g. its held-out rows beside the baselines' held-out grid).
Everything is computed from the CSVs (bench.stats); nothing is typed in by hand.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

from bench.compare import OneLineParser
from bench.schema import read_csv
from bench.stats import PAIR_COLUMNS, mcnemar_exact, pair_frame
from planners.registry import DEFAULT_LEARNED
from sim.exceptions import ConfigError, StepbenchError

ALPHA = 0.05
"""Significance level of the paired tests."""


def family_order(df: pd.DataFrame) -> list[str]:
    """The frame's families, the registry's first (sim.terrain_families.TERRAINS)."""
    from sim.terrain_families import TERRAINS

    present = list(dict.fromkeys(df.terrain))
    return [t for t in TERRAINS if t in present] + [t for t in present if t not in TERRAINS]


def discordant(df: pd.DataFrame, a: str, b: str) -> tuple[int, int, float]:
    """(trials only a walked, only b walked, exact McNemar p) over the trials both ran."""
    p = pair_frame(df, a, b, "success")
    sa, sb = p.success_a.to_numpy(bool), p.success_b.to_numpy(bool)
    a_only, b_only = int((sa & ~sb).sum()), int((~sa & sb).sum())
    return a_only, b_only, mcnemar_exact(a_only, b_only)


def success_table(df: pd.DataFrame, learned: str, before: pd.DataFrame | None = None) -> str:
    """Markdown: successes per family and planner, the learned planner's mean ‖a‖ [cm]."""
    planners = [p for p in dict.fromkeys(df.planner) if p != learned] + [learned]
    fams = family_order(df)
    head = [*planners, f"mean ‖a‖ of {learned}"]
    if before is not None:
        head[len(planners) - 1] = f"{learned} (before)"
        head[-1] += " (before)"
    lines = ["| family | " + " | ".join(head) + " |", "|---" * (len(head) + 1) + "|"]

    def cells(sel, sel_before) -> list[str]:
        out = []
        for p in planners:
            k = int(sel[sel.planner == p].success.sum())
            if p == learned and sel_before is not None:
                k0 = int(sel_before[sel_before.planner == p].success.sum())
                out.append(f"{k} ({k0})")
            else:
                out.append(str(k))
        a = 100 * sel[sel.planner == learned].residual_norm_mean.mean()
        if sel_before is not None:
            a0 = 100 * sel_before[sel_before.planner == learned].residual_norm_mean.mean()
            out.append(f"{a:.1f} cm ({a0:.1f})")
        else:
            out.append(f"{a:.1f} cm")
        return out

    for f in fams:
        sel = df[df.terrain == f]
        n = int((sel.planner == learned).sum())
        sb = before[before.terrain == f] if before is not None else None
        lines.append(f"| {f} ({n}) | " + " | ".join(cells(sel, sb)) + " |")
    n = int((df.planner == learned).sum())
    bold = [f"**{c}**" for c in cells(df, before)]
    lines.append(f"| **all {n}** | " + " | ".join(bold) + " |")
    return "\n".join(lines)


def paired_table(df: pd.DataFrame, learned: str) -> str:
    """Markdown: the learned planner against each other planner, whole grid and families."""
    lines = [
        "| | whole grid (only A : only B) | families where p < 0.05 | nowhere significantly "
        "worse? |",
        "|---|---|---|---|",
    ]
    for b in [p for p in dict.fromkeys(df.planner) if p != learned]:
        ao, bo, p = discordant(df, learned, b)
        sig, worse = [], []
        for f in family_order(df):
            fa, fb, fp = discordant(df[df.terrain == f], learned, b)
            if fp < ALPHA:
                sig.append(f"{f} {fa} : {fb} (p = {fp:.2g})")
                if fb > fa:
                    worse.append(f)
        verdict = "yes" if not worse else "no: worse on " + ", ".join(worse)
        lines.append(
            f"| {learned} vs {b} | {ao} : {bo}, p = {p:.2g} | {'; '.join(sig) or '—'} | {verdict} |"
        )
    return "\n".join(lines)


def with_baselines(df: pd.DataFrame, other: pd.DataFrame, learned: str) -> pd.DataFrame:
    """``df``'s rows of ``learned`` and ``other``'s rows of every other planner, on the
    trials ``learned`` ran."""
    mine = df[df.planner == learned]
    keys = list(PAIR_COLUMNS)
    theirs = other[other.planner != learned].merge(mine[keys], on=keys, how="inner")
    return pd.concat([theirs, mine], ignore_index=True)


def load_trials(path: Path) -> pd.DataFrame:
    """A results directory's (or a file's) validated trials.csv. Raises ConfigError."""
    csv = path / "trials.csv" if path.is_dir() else path
    if not csv.is_file():
        raise ConfigError(f"no trials.csv at {path}")
    df = read_csv(csv)
    missing = [c for c in (*PAIR_COLUMNS, "planner", "success") if c not in df.columns]
    if missing:
        raise ConfigError(f"{csv}: not a bench.compare trials.csv (missing {', '.join(missing)})")
    return df


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog="python -m bench.verdict", description=__doc__.split("\n")[0])
    p.add_argument("results", type=Path, help="a results directory (or its trials.csv)")
    p.add_argument(
        "--planner",
        default=DEFAULT_LEARNED,
        help=f"the learned planner (default {DEFAULT_LEARNED}, the default grid's)",
    )
    p.add_argument("--before", type=Path, default=None, help="an earlier trials.csv to compare")
    p.add_argument(
        "--baselines", type=Path, default=None, help="the other planners' rows from here"
    )
    a = p.parse_args(argv)
    try:
        df = load_trials(a.results)
        if a.baselines is not None:
            df = with_baselines(df, load_trials(a.baselines), a.planner)
        if a.planner not in set(df.planner):
            valid = ", ".join(dict.fromkeys(df.planner))
            raise ConfigError(f"planner {a.planner!r} not in {a.results}; valid: {valid}")
        before = load_trials(a.before) if a.before is not None else None
        if before is not None:
            keys = list(PAIR_COLUMNS)
            mine = df[df.planner == a.planner][keys]
            before = before.merge(mine, on=keys, how="inner")
    except StepbenchError as exc:
        print(f"bench.verdict: {exc}", file=sys.stderr)
        return 2
    print(success_table(df, a.planner, before))
    print()
    print(paired_table(df, a.planner))
    return 0


if __name__ == "__main__":
    sys.exit(main())
