"""Statistics of a trials frame (REFERENCE.md §8, rliable): functions of a DataFrame.

- Success rates with 95 % Wilson score intervals.
- Paired comparisons of two planners on the same trials (same terrain, difficulty, seed and
  command): exact McNemar test (two-sided binomial test on the discordant pairs) and a
  paired-bootstrap interval of the success-rate difference.
- Interquartile means (IQM) of margins with stratified bootstrap intervals (strata: the
  difficulties of a terrain) and the paired probability of improvement.

Every bootstrap draws from an explicit Generator seeded by `seed`, so reports are
reproducible. Failed trials are never dropped; only trials without a value (crashed,
timeout) are left out of a metric, and the tables count them.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
from scipy import stats as sps

from bench.schema import PAIR_COLUMNS

N_BOOT = 2000
CONF = 0.95


def wilson(k: int, n: int, conf: float = CONF) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (NaN, NaN for n = 0)."""
    if n <= 0:
        return float("nan"), float("nan")
    z = float(sps.norm.ppf(0.5 + conf / 2))
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def planners_of(df: pd.DataFrame) -> list[str]:
    """Planners in order of first appearance (grid order)."""
    return list(dict.fromkeys(df.planner))


def success_table(
    df: pd.DataFrame, by: tuple[str, ...] = ("terrain", "difficulty")
) -> pd.DataFrame:
    """n, successes, rate and Wilson interval per `by` + planner."""
    rows = []
    for key, g in df.groupby([*by, "planner"], sort=False):
        n, k = len(g), int(g.success.sum())
        lo, hi = wilson(k, n)
        rows.append(
            {
                **dict(zip([*by, "planner"], key, strict=True)),
                "n": n,
                "successes": k,
                "rate": k / n if n else float("nan"),
                "lo": lo,
                "hi": hi,
            }
        )
    return pd.DataFrame(rows)


def mcnemar_exact(a_only: int, b_only: int) -> float:
    """Two-sided exact McNemar p-value from the discordant counts (1 when there are none)."""
    n = a_only + b_only
    if n == 0:
        return 1.0
    return float(sps.binomtest(a_only, n, 0.5).pvalue)


def pair_frame(df: pd.DataFrame, a: str, b: str, value: str) -> pd.DataFrame:
    """Trials run by both planners, side by side: PAIR_COLUMNS + value_a + value_b."""
    left = df[df.planner == a][[*PAIR_COLUMNS, value]]
    right = df[df.planner == b][[*PAIR_COLUMNS, value]]
    return left.merge(right, on=list(PAIR_COLUMNS), suffixes=("_a", "_b"))


def _bootstrap_mean_diff(
    d: np.ndarray, rng: np.random.Generator, n_boot: int
) -> tuple[float, float]:
    if len(d) == 0:
        return float("nan"), float("nan")
    idx = rng.integers(0, len(d), size=(n_boot, len(d)))
    means = d[idx].mean(axis=1)
    alpha = (1 - CONF) / 2
    return float(np.quantile(means, alpha)), float(np.quantile(means, 1 - alpha))


def paired_success(
    df: pd.DataFrame,
    by: tuple[str, ...] = ("terrain", "difficulty"),
    n_boot: int = N_BOOT,
    seed: int = 0,
) -> pd.DataFrame:
    """Every planner pair per `by`: discordant counts, McNemar p, rate difference + CI."""
    rows = []
    planners = planners_of(df)
    groups = df.groupby(list(by), sort=False) if by else [((), df)]
    for key, g in groups:
        key = key if isinstance(key, tuple) else (key,)
        for a, b in itertools.combinations(planners, 2):
            p = pair_frame(g, a, b, "success")
            sa = p.success_a.to_numpy(bool)
            sb = p.success_b.to_numpy(bool)
            a_only, b_only = int((sa & ~sb).sum()), int((~sa & sb).sum())
            d = sa.astype(float) - sb.astype(float)
            rng = np.random.default_rng(seed)
            lo, hi = _bootstrap_mean_diff(d, rng, n_boot)
            rows.append(
                {
                    **dict(zip(by, key, strict=True)),
                    "a": a,
                    "b": b,
                    "pairs": len(p),
                    "both": int((sa & sb).sum()),
                    "a_only": a_only,
                    "b_only": b_only,
                    "neither": int((~sa & ~sb).sum()),
                    "diff": float(d.mean()) if len(d) else float("nan"),
                    "diff_lo": lo,
                    "diff_hi": hi,
                    "p_mcnemar": mcnemar_exact(a_only, b_only),
                }
            )
    return pd.DataFrame(rows)


def iqm(x: np.ndarray, axis: int | None = None) -> float | np.ndarray:
    """Interquartile mean: mean of the middle 50 % (scipy trim_mean, 25 % cut each side)."""
    return sps.trim_mean(x, 0.25, axis=axis)


def stratified_iqm(
    values: np.ndarray,
    strata: np.ndarray,
    n_boot: int = N_BOOT,
    seed: int = 0,
) -> tuple[float, float, float]:
    """IQM of `values` and its stratified bootstrap interval (resampling within each stratum)."""
    ok = np.isfinite(values)
    values, strata = values[ok], strata[ok]
    if len(values) == 0:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    draws = []
    for s in dict.fromkeys(strata.tolist()):
        v = values[strata == s]
        draws.append(v[rng.integers(0, len(v), size=(n_boot, len(v)))])
    boot = iqm(np.concatenate(draws, axis=1), axis=1)
    alpha = (1 - CONF) / 2
    return float(iqm(values)), float(np.quantile(boot, alpha)), float(np.quantile(boot, 1 - alpha))


def margin_table(
    df: pd.DataFrame,
    metrics: tuple[str, ...] = ("margin_min", "margin_mean", "zmp_margin_min", "cop_margin_min"),
    by: tuple[str, ...] = ("terrain",),
    strata: str = "difficulty",
    n_boot: int = N_BOOT,
    seed: int = 0,
) -> pd.DataFrame:
    """IQM [stratified bootstrap CI] of each metric per `by` + planner, with the count used."""
    rows = []
    for key, g in df.groupby([*by, "planner"], sort=False):
        row = dict(zip([*by, "planner"], key, strict=True))
        for m in metrics:
            v = g[m].to_numpy(dtype=float)
            mid, lo, hi = stratified_iqm(v, g[strata].to_numpy(), n_boot, seed)
            row.update(
                {f"{m}": mid, f"{m}_lo": lo, f"{m}_hi": hi, f"{m}_n": int(np.isfinite(v).sum())}
            )
        row["trials"] = len(g)
        rows.append(row)
    return pd.DataFrame(rows)


def probability_of_improvement(df: pd.DataFrame, a: str, b: str, metric: str) -> tuple[float, int]:
    """P(metric of a > metric of b) over paired trials (ties count 1/2), and the pair count."""
    p = pair_frame(df, a, b, metric)
    va = p[f"{metric}_a"].to_numpy(dtype=float)
    vb = p[f"{metric}_b"].to_numpy(dtype=float)
    ok = np.isfinite(va) & np.isfinite(vb)
    if not ok.any():
        return float("nan"), 0
    va, vb = va[ok], vb[ok]
    return float(np.mean((va > vb) + 0.5 * (va == vb))), int(ok.sum())


def outcome_counts(df: pd.DataFrame, by: tuple[str, ...] = ("planner",)) -> pd.DataFrame:
    """Trials per outcome (columns) per `by`."""
    return df.groupby([*by, "outcome"], sort=False).size().unstack(fill_value=0).reset_index()


def solver_failures(df: pd.DataFrame) -> pd.DataFrame:
    """Per planner and terrain: solver_failure outcomes, failed MPC / WBC solves, fallback ticks."""
    g = df.groupby(["planner", "terrain"], sort=False)
    out = g.agg(
        trials=("trial_id", "size"),
        solver_failure=("outcome", lambda s: int((s == "solver_failure").sum())),
        mpc_fail=("mpc_fail", "sum"),
        wbc_fail=("wbc_fail", "sum"),
        fallback_ticks=("fallback_ticks", "sum"),
        crashed=("outcome", lambda s: int(s.isin(("crashed", "timeout")).sum())),
    )
    return out.reset_index()


__all__ = [
    "iqm",
    "margin_table",
    "mcnemar_exact",
    "outcome_counts",
    "paired_success",
    "planners_of",
    "probability_of_improvement",
    "solver_failures",
    "stratified_iqm",
    "success_table",
    "wilson",
]
