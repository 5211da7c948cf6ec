"""What predicts a fall: how well each stability column separates falls from successes.

For every stability column of trials.csv, over the simulated trials whose outcome is a fall
(`FALLS`) or a success:

- auc: the ROC AUC of the column's per-trial extreme as a fall score (the probability that a
  random fall scores worse than a random success, ties counting half; 0.5 = no information,
  1 = perfect separation). "Worse" is the column's `direction`: lower for margins, higher for
  distances, tilts and accelerations.
- falls_flagged / successes_flagged: the fraction of falls, and of successes (false alarms),
  in which the criterion was violated (bench.stability.VIOLATION thresholds, read from the
  `stability_violations` JSON; feasibility: `feasible_first_fail_s`).
- lead_s: the median time from the criterion's first violation to the fall, over the falls
  in which it was violated.

The extremes include the fall itself (a trial ends when the robot is down), so a high AUC
alone does not make an early warning: the lead time and the false-alarm fraction say whether
a criterion warns in time without crying wolf.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pandas as pd

FALLS = ("fall", "diverged", "solver_failure")
"""Outcomes counted as falls."""


@dataclass(frozen=True)
class Criterion:
    column: str
    """Per-trial extreme in trials.csv."""
    direction: str
    """"low": a lower value is worse; "high": a higher value is worse."""
    violation: str | None
    """Key in stability_violations (None: no threshold)."""
    doc: str
    per_second: bool = False
    """Score the column divided by the trial's duration: a sum over the trial (slip) is
    smaller in a trial that ended early, which would make it predict the opposite."""


CRITERIA: tuple[Criterion, ...] = (
    Criterion("margin_min", "low", "margin", "COM to the support region"),
    Criterion("cop_margin_min", "low", "cop_margin", "COP to the support region"),
    Criterion("zmp_margin_min", "low", "zmp_margin", "filtered ZMP to the support region"),
    Criterion("zmp_cop_dist_max", "high", "zmp_cop_dist", "ZMP-COP distance"),
    Criterion("cop_ip_tilt_max", "high", "cop_ip_tilt", "COP-IP tilt"),
    Criterion("cop_ip_angacc_max", "high", "cop_ip_angacc", "COP-IP angular acceleration"),
    Criterion("feasible_margin_min", "low", "feasible", "COM to the feasible region"),
    Criterion("feasible_fraction", "low", None, "fraction of feasible checks"),
    Criterion("support_edge_min", "low", None, "shortest stance-polygon edge"),
    Criterion("support_area_ratio_min", "low", None, "stance area / nominal"),
    Criterion("foot_slip_m", "high", None, "foot sliding per second", per_second=True),
)


def roc_auc(falls: np.ndarray, successes: np.ndarray) -> float:
    """P(fall score > success score) + ½ P(tie): the Mann-Whitney form of the ROC AUC."""
    falls = np.asarray(falls, dtype=float)
    successes = np.asarray(successes, dtype=float)
    falls, successes = falls[np.isfinite(falls)], successes[np.isfinite(successes)]
    if not len(falls) or not len(successes):
        return float("nan")
    greater = (falls[:, None] > successes[None, :]).sum()
    ties = (falls[:, None] == successes[None, :]).sum()
    return float((greater + 0.5 * ties) / (len(falls) * len(successes)))


def _first_times(df: pd.DataFrame, key: str) -> np.ndarray:
    if key == "feasible":
        return df.feasible_first_fail_s.to_numpy(dtype=float)
    out = np.full(len(df), np.nan)
    for i, text in enumerate(df.stability_violations):
        if text:
            out[i] = float(json.loads(text).get(key, np.nan))
    return out


def fall_prediction(df: pd.DataFrame) -> pd.DataFrame:
    """One row per criterion: auc, falls, successes, flagged fractions and median lead [s]."""
    sim = df[df.outcome.isin((*FALLS, "success"))]
    fell = sim.outcome.isin(FALLS).to_numpy()
    rows = []
    for c in CRITERIA:
        values = sim[c.column].to_numpy(dtype=float)
        if c.per_second:
            values = values / np.maximum(sim.duration_s.to_numpy(dtype=float), 1e-9)
        score = -values if c.direction == "low" else values
        row = {
            "criterion": c.doc,
            "column": c.column,
            "auc": roc_auc(score[fell], score[~fell]),
            "falls": int(fell.sum()),
            "successes": int((~fell).sum()),
            "falls_flagged": np.nan,
            "successes_flagged": np.nan,
            "lead_s": np.nan,
        }
        if c.violation is not None:
            first = _first_times(sim, c.violation)
            hit = np.isfinite(first)
            if fell.any():
                row["falls_flagged"] = float(hit[fell].mean())
                lead = sim.duration_s.to_numpy(dtype=float)[fell & hit] - first[fell & hit]
                row["lead_s"] = float(np.median(lead)) if len(lead) else np.nan
            if (~fell).any():
                row["successes_flagged"] = float(hit[~fell].mean())
        rows.append(row)
    return pd.DataFrame(rows)


def _fmt(x: float, digits: int = 2) -> str:
    return "–" if not np.isfinite(x) else f"{x:.{digits}f}"


def section(df: pd.DataFrame, md_table) -> str:
    """The report's "What predicts a fall" section."""
    t = fall_prediction(df)
    out = ["## What predicts a fall\n"]
    if t.empty or not t.falls.iloc[0] or not t.successes.iloc[0]:
        out.append("Needs both falls and successes; this grid has not both.\n")
        return "\n".join(out)
    out.append(
        f"Per-trial extreme of each stability column, {int(t.falls.iloc[0])} falls "
        f"({', '.join(FALLS)}) against {int(t.successes.iloc[0])} successes. AUC: the ROC "
        "AUC of the extreme as a fall score (0.5: no information). flagged: the fraction of "
        "falls / successes in which the criterion's threshold (bench.stability.VIOLATION) "
        "was crossed; lead: the median time from its first crossing to the fall.\n"
    )
    rows = [
        [
            r.criterion,
            f"`{r.column}`",
            _fmt(r.auc),
            _fmt(r.falls_flagged),
            _fmt(r.successes_flagged),
            _fmt(r.lead_s),
        ]
        for r in t.itertuples()
    ]
    out.append(
        md_table(
            ["criterion", "column", "AUC", "falls flagged", "successes flagged", "lead [s]"],
            rows,
        )
    )
    return "\n".join(out)


__all__ = ["CRITERIA", "FALLS", "Criterion", "fall_prediction", "roc_auc", "section"]
