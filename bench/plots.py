"""Plots of a trials frame: each a function (df, path) -> path, headless (matplotlib Agg).

One panel per terrain in each figure (success vs difficulty: a grid of three columns);
planners keep the same colour everywhere. The fault
plots (`FAULT_PLOTS`, `fault_traces`) are drawn only for results with faults: one panel per
fault set; `fault_traces` also reads the trial's traces/<trial_id>.npz.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from bench.schema import OUTCOMES  # noqa: E402
from bench.stats import planners_of, success_table, wilson  # noqa: E402

OUTCOME_COLOURS = {  # one per bench.schema.OUTCOMES (tested)
    "success": "#4caf50",
    "fall": "#e53935",
    "diverged": "#8e24aa",
    "solver_failure": "#fb8c00",
    "off_course": "#1e88e5",
    "no_progress": "#fdd835",
    "planner_error": "#6d4c41",
    "crashed": "#424242",
    "timeout": "#9e9e9e",
}


def _colours(planners: list[str]) -> dict[str, str]:
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return {p: cycle[i % len(cycle)] for i, p in enumerate(planners)}


def _panels(n: int, height: float = 3.2, rows: int = 1):
    fig, axes = plt.subplots(rows, n, figsize=(max(4.0, 3.6 * n), height * rows), squeeze=False)
    return fig, axes


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def success_vs_difficulty(df: pd.DataFrame, path: str | Path) -> Path:
    """Success rate vs difficulty per planner, 95 % Wilson intervals, one panel per terrain."""
    terrains = list(dict.fromkeys(df.terrain))
    planners = planners_of(df)
    colours = _colours(planners)
    table = success_table(df)
    cols = min(3, len(terrains))
    rows = -(-len(terrains) // cols)
    fig, grid = plt.subplots(rows, cols, figsize=(3.8 * cols, 3.0 * rows), squeeze=False)
    axes = grid.reshape(-1)
    for ax in axes[len(terrains) :]:
        ax.set_visible(False)
    width = 0.015 * (len(planners) - 1)
    for ax, terrain in zip(axes, terrains, strict=False):
        t = table[table.terrain == terrain]
        for i, p in enumerate(planners):
            r = t[t.planner == p].sort_values("difficulty")
            if r.empty:
                continue
            x = r.difficulty.to_numpy(float) + (i * 0.015 - width / 2)
            y = r.rate.to_numpy(float)
            # Clipped at 0: Wilson bounds can miss k/n by rounding at k = 0 or k = n.
            err = np.clip(np.vstack([y - r.lo.to_numpy(float), r.hi.to_numpy(float) - y]), 0, None)
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=p, color=colours[p])
        ax.set_title(terrain)
        ax.set_xlabel("difficulty")
        ax.set_xlim(-0.06, 1.06)
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    for r in range(rows):
        grid[r][0].set_ylabel("success rate (95% Wilson)")
    axes[0].legend(fontsize=8)
    return _save(fig, path)


def performance_profile(df: pd.DataFrame, path: str | Path) -> Path:
    """Fraction of runs (family, seed) whose terrain level exceeds τ, with its bootstrap band
    (bench.levels)."""
    from bench.levels import TAUS
    from bench.levels import performance_profile as profile

    prof = profile(df)
    colours = _colours(list(prof))
    fig, axes = _panels(1, height=3.6)
    ax = axes[0][0]
    for planner, (frac, lo, hi) in prof.items():
        ax.step(TAUS, frac, where="post", label=planner, color=colours[planner])
        ax.fill_between(TAUS, lo, hi, step="post", alpha=0.2, color=colours[planner])
    ax.set_xlabel("difficulty τ")
    ax.set_ylabel("fraction of runs with terrain level > τ")
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def margin_distributions(
    df: pd.DataFrame,
    path: str | Path,
    metrics: tuple[str, ...] = ("margin_min", "margin_mean", "zmp_margin_min"),
) -> Path:
    """Box plots of stability margins per planner: rows = metrics, columns = terrains."""
    terrains = list(dict.fromkeys(df.terrain))
    planners = planners_of(df)
    colours = _colours(planners)
    fig, axes = _panels(len(terrains), height=2.8, rows=len(metrics))
    for row, metric in enumerate(metrics):
        for ax, terrain in zip(axes[row], terrains, strict=True):
            t = df[df.terrain == terrain]
            data = [t[t.planner == p][metric].dropna().to_numpy(float) for p in planners]
            keep = [i for i, d in enumerate(data) if len(d)]
            if keep:
                box = ax.boxplot(
                    [data[i] for i in keep],
                    tick_labels=[planners[i] for i in keep],
                    patch_artist=True,
                    showfliers=True,
                )
                for patch, i in zip(box["boxes"], keep, strict=True):
                    patch.set_facecolor(colours[planners[i]])
                    patch.set_alpha(0.6)
            ax.axhline(0.0, color="k", lw=0.6)
            ax.set_title(terrain if row == 0 else "")
            ax.grid(alpha=0.3, axis="y")
        axes[row][0].set_ylabel(f"{metric} [m]")
    return _save(fig, path)


def failure_modes(df: pd.DataFrame, path: str | Path) -> Path:
    """Share of each outcome per planner (stacked bars), one panel per terrain."""
    terrains = list(dict.fromkeys(df.terrain))
    planners = planners_of(df)
    fig, axes = _panels(len(terrains))
    for ax, terrain in zip(axes[0], terrains, strict=True):
        t = df[df.terrain == terrain]
        bottom = np.zeros(len(planners))
        for outcome in OUTCOMES:
            share = np.array(
                [
                    (t[t.planner == p].outcome == outcome).mean() if (t.planner == p).any() else 0.0
                    for p in planners
                ]
            )
            if share.any():
                ax.bar(
                    planners, share, bottom=bottom, label=outcome, color=OUTCOME_COLOURS[outcome]
                )
            bottom += share
        ax.set_title(terrain)
        ax.set_ylim(0, 1)
        ax.set_ylabel("share of trials")
    handles, labels = [], []
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    axes[0][-1].legend(handles, labels, fontsize=8)
    return _save(fig, path)


def residual_magnitude(df: pd.DataFrame, path: str | Path) -> Path:
    """Mean and max residual norm per trial vs difficulty, per planner, one panel per terrain."""
    terrains = list(dict.fromkeys(df.terrain))
    planners = planners_of(df)
    colours = _colours(planners)
    fig, axes = _panels(len(terrains))
    for ax, terrain in zip(axes[0], terrains, strict=True):
        t = df[df.terrain == terrain]
        for p in planners:
            r = t[t.planner == p]
            if r.empty:
                continue
            ax.scatter(
                r.difficulty,
                r.residual_norm_mean,
                s=12,
                color=colours[p],
                alpha=0.6,
                label=f"{p} mean",
            )
            med = r.groupby("difficulty").residual_norm_max.median()
            ax.plot(
                med.index, med.to_numpy(float), color=colours[p], ls="--", label=f"{p} max (median)"
            )
        ax.set_title(terrain)
        ax.set_xlabel("difficulty")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("|residual| [m]")
    axes[0][-1].legend(fontsize=7)
    return _save(fig, path)


def fault_sets(df: pd.DataFrame) -> list[str]:
    """The distinct non-empty `faults` values of a frame, in order of appearance."""
    return [f for f in dict.fromkeys(df.faults) if f]


def fault_outcomes(df: pd.DataFrame, path: str | Path) -> Path:
    """Per fault set: success rate per planner (95 % Wilson) and the time to failure after
    the fault of each failed trial."""
    sets = fault_sets(df) or [""]
    planners = planners_of(df)
    colours = _colours(planners)
    fig, axes = _panels(len(sets), height=2.8, rows=2)
    x = np.arange(len(planners))
    for col, fs in enumerate(sets):
        t = df[df.faults == fs]
        ax = axes[0][col]
        for i, p in enumerate(planners):
            r = t[t.planner == p]
            n, k = len(r), int(r.success.sum())
            if not n:
                continue
            lo, hi = wilson(k, n)
            rate = k / n
            ax.bar(i, rate, color=colours[p], alpha=0.7)
            yerr = [[max(0.0, rate - lo)], [max(0.0, hi - rate)]]
            ax.errorbar(i, rate, yerr=yerr, color="k", capsize=3)
        ax.set_xticks(x, planners)
        ax.set_ylim(0, 1.05)
        ax.set_title(fs or "no faults", fontsize=9)
        ax = axes[1][col]
        for i, p in enumerate(planners):
            v = t[t.planner == p].time_to_failure_after_fault_s.dropna().to_numpy(float)
            if len(v):
                jitter = np.linspace(-0.15, 0.15, len(v)) if len(v) > 1 else np.zeros(1)
                ax.scatter(i + jitter, v, color=colours[p], s=16)
        ax.set_xticks(x, planners)
        ax.set_xlim(-0.6, len(planners) - 0.4)
        ax.grid(alpha=0.3, axis="y")
    axes[0][0].set_ylabel("success rate (95% Wilson)")
    axes[1][0].set_ylabel("time to failure\nafter fault [s]")
    return _save(fig, path)


TRACE_LINES = (
    ("margin", "COM margin", "-", "#1e88e5"),
    ("cop_margin", "COP margin", ":", "#43a047"),
    ("zmp_margin", "ZMP margin", "--", "#fb8c00"),
)
TRACE_BEFORE_S = 2.0
"""Time shown before the first fault onset [s]."""


def fault_traces(rows: pd.DataFrame, traces_dir: str | Path, path: str | Path) -> Path | None:
    """Margin traces (COM, COP, ZMP to the support polygon; COM to the feasible region) of
    the trials in `rows` (one per planner: a representative trial), one panel each, from
    TRACE_BEFORE_S before the first fault onset to the end, with the onsets (red) and the
    failure (black dashed); None when none of them has a trace file."""
    files = [(r, Path(traces_dir) / f"{r.trial_id}.npz") for _, r in rows.iterrows()]
    files = [(r, f) for r, f in files if f.is_file()]
    if not files:
        return None
    fig, axes = plt.subplots(len(files), 1, figsize=(8.0, 2.4 * len(files)), squeeze=False)
    for ax, (r, f) in zip(axes[:, 0], files, strict=True):
        with np.load(f) as z:
            tr = {k: z[k] for k in z.files}
        t = tr["t"]
        for key, label, ls, colour in TRACE_LINES:
            ax.plot(t, tr[key], ls=ls, lw=1.0, color=colour, label=label)
        if len(tr.get("feasible_margin_t", ())):
            ax.plot(
                tr["feasible_margin_t"],
                tr["feasible_margin"],
                "o",
                ms=2.5,
                color="k",
                label="feasible-region margin",
            )
        for name, onset in zip(tr["fault_names"], tr["fault_onsets"], strict=True):
            ax.axvline(float(onset), color="#e53935", lw=1.0)
            ax.annotate(
                str(name),
                (float(onset), 1.0),
                xycoords=("data", "axes fraction"),
                fontsize=7,
                color="#e53935",
                va="top",
                ha="left",
            )
        t_end = float(tr["t_end"])
        if not bool(r.success):
            ax.axvline(t_end, color="k", ls="--", lw=1.0)
        onsets = tr["fault_onsets"]
        t0 = max(0.0, float(onsets.min()) - TRACE_BEFORE_S) if len(onsets) else 0.0
        ax.set_xlim(t0, t_end + 0.1)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylim(-0.25, 0.25)
        ax.set_title(
            f"{r.planner}: {r.outcome} at {float(r.duration_s):.2f} s ({r.trial_id})", fontsize=8
        )
        ax.set_ylabel("margin [m]")
        ax.grid(alpha=0.3)
    axes[-1][0].set_xlabel("time [s]")
    axes[0][0].legend(fontsize=7, ncol=4, loc="lower left")
    return _save(fig, path)


FAULT_PLOTS: dict[str, Callable[[pd.DataFrame, str | Path], Path]] = {
    "fault_outcomes": fault_outcomes,
}
"""Plots of a frame with faults (bench.report draws them only then)."""

PLOTS: dict[str, Callable[[pd.DataFrame, str | Path], Path]] = {
    "success_vs_difficulty": success_vs_difficulty,
    "performance_profile": performance_profile,
    "margins": margin_distributions,
    "failure_modes": failure_modes,
    "residual_magnitude": residual_magnitude,
}


def plot_all(df: pd.DataFrame, directory: str | Path) -> list[Path]:
    """Every plot of PLOTS as DIRECTORY/NAME.png."""
    return [fn(df, Path(directory) / f"{name}.png") for name, fn in PLOTS.items()]


__all__ = [
    "FAULT_PLOTS",
    "PLOTS",
    "failure_modes",
    "fault_outcomes",
    "fault_sets",
    "fault_traces",
    "margin_distributions",
    "performance_profile",
    "plot_all",
    "residual_magnitude",
    "success_vs_difficulty",
]
