"""Terrain level, performance profiles and probability of improvement over a grid (rliable).

- Terrain level (what curricula report): per planner, family and seed, the highest difficulty
  whose trial succeeded (0 where none did: below the grid's lowest difficulty). Per planner
  and family: its median over the seeds and a 95 % bootstrap interval of that median.
- Performance profile (Agarwal et al., NeurIPS 2021, "Deep RL at the edge of the statistical
  precipice"): the fraction of runs scoring above τ, as a function of τ. A run is one
  (family, seed) and its score the terrain level; the band is a stratified bootstrap (runs
  resampled within each family) 95 % interval.
- Probability of improvement P(A > B): per family (a "task"), the Mann-Whitney statistic
  of A's run scores against B's (P(x > y) + ½ P(x = y) over all pairs of runs), averaged
  over the families, with a stratified bootstrap 95 % interval; the score is the terrain
  level. Above 0.5 with its interval: A tends to reach harder terrain than B.

Every bootstrap draws from ``numpy.random.default_rng(seed)``: the same frame gives the same
figures.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd

from bench.schema import PAIR_COLUMNS

CONF = 0.95
N_BOOT = 2000
TAUS = np.linspace(0.0, 1.0, 101)
"""Thresholds of the performance profile (the difficulty axis)."""

_RUN = tuple(c for c in PAIR_COLUMNS if c != "difficulty")
"""The columns that make one run: a trial's pairing key except its difficulty."""


def terrain_levels(df: pd.DataFrame) -> pd.DataFrame:
    """One row per planner and run: its terrain level (highest difficulty with a success)."""
    keys = ["planner", *[c for c in _RUN if c in df.columns]]
    ok = df.assign(_d=np.where(df.outcome == "success", df.difficulty.astype(float), 0.0))
    return ok.groupby(keys, sort=False, dropna=False)._d.max().rename("level").reset_index()


def _median_ci(x: np.ndarray, rng: np.random.Generator, n_boot: int) -> tuple[float, float]:
    boot = np.median(x[rng.integers(0, len(x), size=(n_boot, len(x)))], axis=1)
    a = (1.0 - CONF) / 2.0
    return float(np.quantile(boot, a)), float(np.quantile(boot, 1.0 - a))


def level_table(df: pd.DataFrame, n_boot: int = N_BOOT, seed: int = 0) -> pd.DataFrame:
    """Per planner and family: runs, median terrain level and its bootstrap interval."""
    rows = []
    for (planner, terrain), g in terrain_levels(df).groupby(["planner", "terrain"], sort=False):
        x = g.level.to_numpy(float)
        lo, hi = _median_ci(x, np.random.default_rng(seed), n_boot)
        rows.append(
            {
                "planner": planner,
                "terrain": terrain,
                "runs": len(x),
                "median": float(np.median(x)),
                "lo": lo,
                "hi": hi,
            }
        )
    return pd.DataFrame(rows)


def _by_task(levels: pd.DataFrame, planner: str) -> dict[str, np.ndarray]:
    g = levels[levels.planner == planner]
    return {t: v.level.to_numpy(float) for t, v in g.groupby("terrain", sort=False)}


def _resample(tasks: dict[str, np.ndarray], rng: np.random.Generator, n_boot: int):
    return {t: x[rng.integers(0, len(x), size=(n_boot, len(x)))] for t, x in tasks.items()}


def performance_profile(
    df: pd.DataFrame, taus: np.ndarray = TAUS, n_boot: int = N_BOOT, seed: int = 0
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per planner: (fraction of runs with level > τ, its lower and upper band), over `taus`."""
    levels = terrain_levels(df)
    out = {}
    for planner in dict.fromkeys(levels.planner):
        tasks = _by_task(levels, planner)
        runs = np.concatenate(list(tasks.values()))
        frac = (runs[:, None] > taus[None, :]).mean(axis=0)
        boot = np.concatenate(
            list(_resample(tasks, np.random.default_rng(seed), n_boot).values()), axis=1
        )
        fb = (boot[:, :, None] > taus[None, None, :]).mean(axis=1)
        a = (1.0 - CONF) / 2.0
        out[planner] = (frac, np.quantile(fb, a, axis=0), np.quantile(fb, 1.0 - a, axis=0))
    return out


def _mann_whitney(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(x > y) + ½ P(x = y) over all pairs; x (..., n), y (..., m) -> (...)."""
    gt = (x[..., :, None] > y[..., None, :]).mean(axis=(-2, -1))
    eq = (x[..., :, None] == y[..., None, :]).mean(axis=(-2, -1))
    return gt + 0.5 * eq


def probability_of_improvement(
    df: pd.DataFrame, a: str, b: str, n_boot: int = N_BOOT, seed: int = 0
) -> tuple[float, float, float]:
    """P(a > b) on terrain level, averaged over the families both ran; (value, lo, hi)."""
    levels = terrain_levels(df)
    ta, tb = _by_task(levels, a), _by_task(levels, b)
    tasks = [t for t in ta if t in tb]
    if not tasks:
        return float("nan"), float("nan"), float("nan")
    value = float(np.mean([_mann_whitney(ta[t], tb[t]) for t in tasks]))
    rng = np.random.default_rng(seed)
    ra = _resample({t: ta[t] for t in tasks}, rng, n_boot)
    rb = _resample({t: tb[t] for t in tasks}, rng, n_boot)
    boot = np.mean([_mann_whitney(ra[t], rb[t]) for t in tasks], axis=0)
    q = (1.0 - CONF) / 2.0
    return value, float(np.quantile(boot, q)), float(np.quantile(boot, 1.0 - q))


def section(
    df: pd.DataFrame, md_table: Callable[[Sequence[str], Sequence[Sequence[object]]], str]
) -> str:
    """The report's "Terrain level" section (needs two or more difficulties)."""
    out = ["## Terrain level, performance profile, probability of improvement\n"]
    if df.difficulty.nunique() < 2:
        out.append("Needs two or more difficulties; this grid has one.\n")
        return "\n".join(out)
    t = level_table(df)
    planners = list(dict.fromkeys(t.planner))
    terrains = list(dict.fromkeys(t.terrain))
    out.append(
        "Terrain level: per seed, the highest difficulty whose trial succeeded (0: none did); "
        "the median over the seeds [95 % bootstrap interval].\n"
    )
    rows = []
    for terrain in terrains:
        row: list[object] = [terrain]
        for p in planners:
            r = t[(t.planner == p) & (t.terrain == terrain)]
            row.append(
                "–"
                if r.empty
                else f"{r['median'].iloc[0]:.2f} [{r.lo.iloc[0]:.2f}, {r.hi.iloc[0]:.2f}]"
            )
        rows.append(row)
    out.append(md_table(["terrain", *planners], rows))
    out.append(
        "\nProbability of improvement P(A > B) on terrain level (rliable: per family the "
        "Mann-Whitney statistic over the seeds, averaged over the families) [95 % stratified "
        "bootstrap interval; P(B > A) = 1 − P(A > B)); the performance profile is "
        "plots/performance_profile.png.\n"
    )
    pairs = []
    for a, b in itertools.combinations(planners, 2):
        v, lo, hi = probability_of_improvement(df, a, b)
        pairs.append([a, b, f"{v:.2f} [{lo:.2f}, {hi:.2f}]"])
    out.append(md_table(["A", "B", "P(A > B)"], pairs))
    return "\n".join(out) + "\n"


__all__ = [
    "TAUS",
    "level_table",
    "performance_profile",
    "probability_of_improvement",
    "section",
    "terrain_levels",
]
