"""Why a trial failed: what the feet did before the end, from a replay of the trial.

    python -m bench.why results/validation_075 [--planners a,b] [--all] [--workers 2]

Replays the failed trials of a results directory (with ``--all`` every trial; bench.replay's
way: the row's spec, the manifest's metrics) with a :class:`FootRecorder` observer, which
keeps per tick each leg's planned foothold, scheduled contact, time to touchdown and foot
position, and whether a body other than a foot touches the terrain. From that record each
touchdown (a leg's scheduled contact starting) gives:

- its miss: the horizontal distance of the foot from the foothold planned for it [m];
- its swing's largest switch: the largest move of the planned foothold between two ticks of
  the swing before it, and the swing progress (0 at lift-off, 1 at touchdown) at which it
  came.

A failure's proximate cause (``CAUSES``, the first that applies, over the last
``WhyConfig.window_s`` before the end):

- ``late_switch``: a touchdown missed its foothold, and its foothold had switched by more
  than ``switch_m`` late in the swing (after ``late_progress``): the plan jumped (across a
  trench, to another stone) when too little swing was left to follow it;
- ``touchdown_miss``: a touchdown missed its foothold without such a switch;
- ``body_contact``: a knee, shin or the trunk touched the terrain ``lead_s`` or more before
  the end, every foot on its plan;
- ``drift``: off course (``off_course``) with none of the above;
- ``balance``: none of the above: the robot went down with its feet where they were planned.

Writes ``why.csv`` (one row per replayed trial: the cause, its time and leg, the figures it
was judged on, and over the whole trial the touchdowns, misses and late switches, so that
``--all`` compares failures with successes) and ``why.md`` (causes per planner and family)
into the results directory, and prints the tables. A replay whose outcome differs from the
recorded one is kept, with ``replay_matches`` false.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from bench.compare import OneLineParser
from bench.manifest import read_manifest
from bench.schema import spec_from_row
from bench.stability import MetricsConfig
from bench.verdict import family_order, load_trials
from sim.exceptions import ConfigError, StepbenchError

CAUSES = ("late_switch", "touchdown_miss", "body_contact", "drift", "balance")
"""Failure causes, in the order they are tested."""


@dataclass(frozen=True)
class WhyConfig:
    """Thresholds of the failure causes."""

    window_s: float = 1.0
    """Events within this long before the end count [s]."""
    miss_m: float = 0.04
    """A touchdown farther than this from its planned foothold misses it [m] (the foot
    sphere's radius is 0.022 m, a stone's or a rim's cell 0.04 m)."""
    switch_m: float = 0.10
    """A planned foothold moving more than this between two ticks of a swing switches [m]
    (the base moves ~5 mm a tick at 0.5 m/s)."""
    late_progress: float = 1.0 / 3.0
    """A switch after this swing progress is late (0.1 s before touchdown of a 0.15 s
    swing)."""
    lead_s: float = 0.2
    """A body contact at least this long before the end precedes the fall [s]."""

    def __post_init__(self) -> None:
        if min(self.window_s, self.miss_m, self.switch_m, self.lead_s) <= 0.0:
            raise ConfigError("WhyConfig: window_s, miss_m, switch_m and lead_s must be > 0")
        if not 0.0 <= self.late_progress < 1.0:
            raise ConfigError("WhyConfig.late_progress must lie in [0, 1)")


@dataclass(frozen=True)
class Touchdown:
    """One scheduled touchdown of a leg."""

    t: float
    """Time [s]."""
    leg: int
    """Leg index (FL, FR, RL, RR)."""
    miss: float
    """Horizontal distance of the foot from its planned foothold [m]."""
    switch: float
    """Largest tick-to-tick move of the planned foothold over the swing before it [m]."""
    switch_progress: float
    """Swing progress in [0, 1] at that move (nan: no swing recorded)."""


class FootRecorder:
    """Observer (bench.observers): per tick, the planned footholds, scheduled contact, time
    to touchdown, foot positions and non-foot contact."""

    def start(self, ctx: Any, state: Any) -> None:
        n = int(round(ctx.spec.duration / ctx.world.dt)) + 2
        self.t = np.zeros(n)
        self.plan = np.zeros((n, 4, 2))
        self.foot = np.zeros((n, 4, 2))
        self.sched = np.zeros((n, 4), dtype=bool)
        self.ttd = np.zeros((n, 4))
        self.nonfoot = np.zeros(n, dtype=bool)
        self.swing_time = float("nan")
        self.n = 0

    def on_step(self, ctx: Any, state: Any, cmd: Any, plan: Any, tau: Any) -> None:
        k = self.n
        if k >= self.t.shape[0]:
            return
        timing = ctx.stack.timing(state.t)
        self.swing_time = float(timing.swing_time)
        self.t[k] = state.t
        self.plan[k] = plan.footholds[:, 0:2]
        self.foot[k] = state.foot_pos[:, 0:2]
        self.sched[k] = timing.contact
        self.ttd[k] = timing.time_to_touchdown
        self.nonfoot[k] = bool(state.nonfoot_contact)
        self.n = k + 1

    def summary(self, ctx: Any, state: Any) -> dict[str, Any]:
        return {}

    def record(self) -> Record:
        n = self.n
        return Record(
            self.t[:n],
            self.plan[:n],
            self.foot[:n],
            self.sched[:n],
            self.ttd[:n],
            self.nonfoot[:n],
            self.swing_time,
        )


@dataclass(frozen=True)
class Record:
    """A trial's per-tick record (arrays over ticks; legs FL, FR, RL, RR)."""

    t: np.ndarray
    """(n,) time [s]."""
    plan: np.ndarray
    """(n, 4, 2) planned foothold xy [m]."""
    foot: np.ndarray
    """(n, 4, 2) foot centre xy [m]."""
    sched: np.ndarray
    """(n, 4) scheduled contact."""
    ttd: np.ndarray
    """(n, 4) time to the next touchdown [s]."""
    nonfoot: np.ndarray
    """(n,) a body other than a foot touches the terrain."""
    swing_time: float
    """Swing duration [s]."""


def touchdowns(rec: Record) -> list[Touchdown]:
    """Every scheduled touchdown of the record, in time order."""
    out: list[Touchdown] = []
    n = rec.t.shape[0]
    swing = max(rec.swing_time, 1e-9) if math.isfinite(rec.swing_time) else 1e-9
    for k in range(1, n):
        for leg in np.flatnonzero(rec.sched[k] & ~rec.sched[k - 1]).tolist():
            miss = float(np.hypot(*(rec.foot[k, leg] - rec.plan[k - 1, leg])))
            j = k - 1
            best, prog = 0.0, float("nan")
            while j > 0 and not rec.sched[j, leg]:
                d = float(np.hypot(*(rec.plan[j, leg] - rec.plan[j - 1, leg])))
                if d > best:
                    best, prog = d, 1.0 - float(rec.ttd[j, leg]) / swing
                j -= 1
            out.append(Touchdown(float(rec.t[k]), leg, miss, best, prog))
    return out


def is_late_switch(td: Touchdown, cfg: WhyConfig) -> bool:
    """A switch of more than switch_m after late_progress of the swing."""
    return td.switch > cfg.switch_m and td.switch_progress > cfg.late_progress


def cause(rec: Record, outcome: str, cfg: WhyConfig = WhyConfig()) -> dict[str, Any]:
    """The failure cause of a record that ended with ``outcome`` (module docstring), with the
    time and leg of its event and the figures it was judged on; for a success the cause is
    empty and only the whole-trial counts are filled."""
    tds = touchdowns(rec)
    t_end = float(rec.t[-1]) if rec.t.shape[0] else 0.0
    recent = [td for td in tds if td.t >= t_end - cfg.window_s]
    misses = [td for td in recent if td.miss > cfg.miss_m]
    late = [td for td in misses if is_late_switch(td, cfg)]
    row: dict[str, Any] = {
        "cause": "",
        "cause_t": float("nan"),
        "cause_leg": -1,
        "miss_max_m": max((td.miss for td in recent), default=0.0),
        "late_switch_max_m": max(
            (td.switch for td in recent if td.switch_progress > cfg.late_progress), default=0.0
        ),
        "touchdowns": len(tds),
        "misses": sum(td.miss > cfg.miss_m for td in tds),
        "late_switches": sum(is_late_switch(td, cfg) for td in tds),
        "late_switch_misses": sum(is_late_switch(td, cfg) and td.miss > cfg.miss_m for td in tds),
    }
    if outcome == "success":
        return row
    contact = np.flatnonzero(rec.nonfoot & (rec.t >= t_end - cfg.window_s))
    first_contact = float(rec.t[contact[0]]) if contact.size else math.inf
    event: Touchdown | None = None
    if late:
        row["cause"], event = "late_switch", late[0]
    elif misses:
        row["cause"], event = "touchdown_miss", misses[0]
    elif first_contact <= t_end - cfg.lead_s:
        row["cause"], row["cause_t"] = "body_contact", first_contact
    elif outcome == "off_course":
        row["cause"] = "drift"
    else:
        row["cause"] = "balance"
    if event is not None:
        row["cause_t"], row["cause_leg"] = event.t, event.leg
    return row


# -- replaying --------------------------------------------------------------------------------
def _replay(args: tuple[dict[str, Any], dict[str, Any], WhyConfig]) -> dict[str, Any]:
    from bench.executors import TrialTask, execute

    recorded, settings, cfg = args
    base = {
        k: recorded[k]
        for k in ("trial_id", "planner", "terrain", "difficulty", "seed", "vx", "outcome")
    }
    try:
        spec = spec_from_row(recorded)
        recorder = FootRecorder()
        replayed = execute(TrialTask(0, spec, MetricsConfig(**settings)), [recorder])
        out = str(replayed["outcome"])
        row = cause(recorder.record(), out, cfg)
    except Exception as exc:  # noqa: BLE001 - a replay that fails is a row, not a crash
        out, row = "replay_error", {"cause": "", "error": f"{type(exc).__name__}: {exc}"}
    return {
        **base,
        "replayed_outcome": out,
        "replay_matches": out == recorded["outcome"],
        **row,
    }


def analyse(
    directory: Path,
    planners: Sequence[str] | None = None,
    every: bool = False,
    workers: int = 1,
    cfg: WhyConfig = WhyConfig(),
) -> pd.DataFrame:
    """why.csv's rows for the trials of ``directory`` (its failures; ``every``: all)."""
    df = load_trials(directory)
    present = list(dict.fromkeys(df.planner))
    if planners is not None:
        unknown = [p for p in planners if p not in present]
        if unknown:
            raise ConfigError(
                f"unknown planner(s) {', '.join(unknown)}: expected some of {', '.join(present)}"
            )
        df = df[df.planner.isin(planners)]
    if not every:
        df = df[~df.success.astype(bool)]
    manifest = read_manifest(directory) or {}
    settings = {**manifest.get("config", {}).get("metrics", {}), "trace_dir": None}
    MetricsConfig(**settings)  # a bad manifest fails here, before any replay
    tasks = [(r, settings, cfg) for r in df.to_dict("records")]
    if workers <= 1 or len(tasks) <= 1:
        rows = [_replay(t) for t in tasks]
    else:
        with ProcessPoolExecutor(workers, mp_context=get_context("forkserver")) as pool:
            rows = list(pool.map(_replay, tasks, chunksize=1))
    return pd.DataFrame(rows)


def report(why: pd.DataFrame, cfg: WhyConfig = WhyConfig()) -> str:
    """Markdown: failures per cause for each planner and family; with successes among the
    rows, late switches and misses per 100 touchdowns of successes and failures."""
    lines = [
        "# Why the trials failed (bench.why)",
        "",
        f"Thresholds: {', '.join(f'{k} {v:g}' for k, v in asdict(cfg).items())}.",
        "",
    ]
    failed = why[why.outcome != "success"]
    fams = family_order(failed) if len(failed) else []
    for planner, sub in failed.groupby("planner", sort=False):
        lines += [f"## {planner}", "", "| family | failed | " + " | ".join(CAUSES) + " |"]
        lines.append("|---" * (len(CAUSES) + 2) + "|")
        for fam in [*fams, "all"]:
            part = sub if fam == "all" else sub[sub.terrain == fam]
            if part.empty:
                continue
            counts = [int((part.cause == c).sum()) for c in CAUSES]
            lines.append(f"| {fam} | {len(part)} | " + " | ".join(map(str, counts)) + " |")
        errors = sub[sub.replayed_outcome == "replay_error"]
        bad = int((~sub.replay_matches.astype(bool)).sum()) - len(errors)
        if len(errors):
            first = str(errors["error"].iloc[0]) if "error" in errors else ""
            lines.append(f"\n{len(errors)} replay(s) failed (first: {first}).")
        if bad:
            lines.append(f"\n{bad} replay(s) ended differently from the recorded row.")
        lines.append("")
    if (why.outcome == "success").any():
        lines += [
            "## Per 100 touchdowns, whole trials",
            "",
            "| planner | trials | touchdowns | misses | late switches | late switches that"
            " missed |",
            "|---|---|---|---|---|---|",
        ]
        for (planner, ok), sub in why.groupby(["planner", why.outcome == "success"], sort=False):
            n = max(int(sub.touchdowns.sum()), 1)
            per = [
                100.0 * float(sub[c].sum()) / n
                for c in ("misses", "late_switches", "late_switch_misses")
            ]
            lines.append(
                f"| {planner} ({'walked' if ok else 'failed'}) | {len(sub)} | {n} | "
                + " | ".join(f"{v:.2f}" for v in per)
                + " |"
            )
        lines.append("")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = OneLineParser(prog="python -m bench.why", description=__doc__.split("\n")[0])
    p.add_argument("results", type=Path, help="a results directory (bench.compare's)")
    p.add_argument("--planners", default=None, help="comma list (default: every planner)")
    p.add_argument("--all", action="store_true", help="replay the successes too")
    p.add_argument("--workers", type=int, default=1)
    a = p.parse_args(argv)
    try:
        if a.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {a.workers}")
        if not (a.results / "trials.csv").is_file():
            raise ConfigError(f"no trials.csv in {a.results}")
        planners = None if a.planners is None else [s for s in a.planners.split(",") if s]
        why = analyse(a.results, planners, a.all, a.workers)
    except StepbenchError as exc:
        print(f"bench.why: {exc}", file=sys.stderr)
        return 2
    text = report(why)
    why.to_csv(a.results / "why.csv", index=False)
    (a.results / "why.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
