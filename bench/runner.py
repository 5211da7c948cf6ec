"""Run a grid of trials into a results directory: trials.csv + manifest.json.

Rows are appended, flushed and synced as each trial finishes, so Ctrl-C or a kill loses no
finished row and leaves a CSV that parses. When the run ends (or is interrupted) the file is
rewritten in grid order; `resume` runs only the trials the CSV lacks, so an interrupted run
resumed gives the same file as an uninterrupted one. Every input is checked before anything
is written: bad input raises ConfigError with nothing on disk.
"""

from __future__ import annotations

import csv
import math
import os
import shutil
import tempfile
from collections import Counter
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from tqdm import tqdm

from bench.executors import (
    EXECUTORS,
    HOOK_ENV,
    TrialTask,
    make_executor,
    parse_hook,
    start_local_server,
)
from bench.grid import GridConfig, build_grid
from bench.manifest import (
    MANIFEST,
    build_manifest,
    check_same_config,
    read_manifest,
    write_manifest,
)
from bench.schema import NAMES, CsvAppender, SchemaError, header, read_lines, write_lines
from bench.stability import MetricsConfig
from planners import LEARNED_PLANNERS
from sim.exceptions import ConfigError

CSV_NAME = "trials.csv"
OUTPUTS = (CSV_NAME, MANIFEST, "report.md", "plots")
"""What a results directory holds (what --overwrite removes)."""


@dataclass(frozen=True)
class RunConfig:
    """How to run a grid (none of it changes a trial's result)."""

    out: Path = Path("results/run")
    """Results directory."""
    workers: int = 1
    """Trials run at once."""
    executor: str = "local"
    """bench.executors.EXECUTORS name."""
    address: str | None = None
    """Ray cluster address (executor "ray"); None starts a local instance."""
    resume: bool = False
    """Keep the rows already in `out` and run only the missing trials."""
    overwrite: bool = False
    """Replace the results already in `out`."""
    rerun_planners: tuple[str, ...] = ()
    """With `resume`: planners whose rows in `out` are dropped and run again (after their
    checkpoint changed: the checkpoint's hash may then differ from the manifest's, nothing
    else may)."""
    trial_timeout: float | None = None
    """Wall-clock limit per trial [s]; None = 60 + 10 × duration."""
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    progress: bool = True
    """Show a tqdm bar on stderr."""
    test_hook: str | None = None
    """Test-only misbehaviour (bench.executors.parse_hook); None reads STEPBENCH_TEST_HOOK."""


@dataclass(frozen=True)
class RunResult:
    csv: Path
    n_trials: int
    n_run: int
    """Trials run by this call (the rest were already in the CSV)."""
    outcomes: dict[str, int]
    """Outcome counts of the trials run by this call."""


def _metrics_key(metrics: MetricsConfig, out: Path) -> dict:
    """The metrics settings as the manifest records them: a trace folder inside ``out`` as a
    path relative to it, so a results folder resumes from any checkout or working directory;
    `native` left out (either engine gives the same numbers)."""
    d = asdict(metrics)
    d.pop("native")  # the compiled or the Python sample: the same numbers, not a setting
    trace = d.get("trace_dir")
    if trace:
        t, o = Path(trace).resolve(), out.resolve()
        if t.is_relative_to(o):
            d["trace_dir"] = t.relative_to(o).as_posix()
    return d


def _timeout(run: RunConfig, grid: GridConfig) -> float:
    t = run.trial_timeout if run.trial_timeout is not None else 60.0 + 10.0 * grid.duration
    if not (math.isfinite(t) and t > 0):
        raise ConfigError(f"--trial-timeout must be > 0 [s], got {t}")
    return float(t)


def _check_writable(out: Path) -> None:
    """Raise ConfigError unless `out` is (or can be made) a writable directory. Writes nothing."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"--out {out}: {probe} is not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {out}: {probe} is not writable")


def _make_dir(out: Path) -> None:
    """Create `out` and prove it writable; undo on failure."""
    created = []
    p = out
    while not p.exists():
        created.append(p)
        p = p.parent
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".probe"):
            pass
    except OSError as exc:
        for d in created:
            shutil.rmtree(d, ignore_errors=True)
        raise ConfigError(f"--out {out}: not writable ({exc.strerror})") from None


def check_learned_planners(grid: GridConfig) -> None:
    """Build each learned planner of `grid` once, as a trial does (bench.trial), so a bad
    checkpoint (missing, unreadable, hashes or observation / action spaces that do not
    match) raises a one-line ConfigError before anything runs instead of making every trial
    a `crashed` row."""
    from planners import make_planner

    opts = {"checkpoint": grid.checkpoint} if grid.checkpoint else {}
    for name in grid.planners:
        if name not in LEARNED_PLANNERS:
            continue
        try:
            make_planner(name, **opts)
        except ConfigError as exc:
            raise ConfigError(" ".join(str(exc).split())) from None
        except Exception as exc:  # noqa: BLE001 - what a trial would crash on
            why = " ".join(f"{type(exc).__name__}: {exc}".split())
            raise ConfigError(f"planner {name}: cannot be built ({why})") from None


def run_grid(grid_cfg: GridConfig, run: RunConfig) -> RunResult:
    """Run every trial of `grid_cfg` not yet in `run.out`; return what was done."""
    grid = grid_cfg.resolved()
    specs = build_grid(grid)
    if run.workers <= 0:
        raise ConfigError(f"--workers must be >= 1, got {run.workers}")
    if run.executor not in EXECUTORS:
        raise ConfigError(
            f"unknown executor {run.executor!r}; valid executors: {', '.join(EXECUTORS)}"
        )
    if run.metrics.every < 1:
        raise ConfigError(f"metrics.every must be >= 1, got {run.metrics.every}")
    timeout = _timeout(run, grid)
    hook = run.test_hook if run.test_hook is not None else os.environ.get(HOOK_ENV) or None
    parse_hook(hook)
    out = Path(run.out)
    csv_path = out / CSV_NAME
    _check_writable(out)
    if run.executor == "local" and any(p in LEARNED_PLANNERS for p in grid.planners):
        start_local_server()  # its imports and warm-up overlap the checkpoint's load
    check_learned_planners(grid)  # loads the checkpoint: after the cheap checks
    run_info = {
        "workers": run.workers,
        "executor": run.executor,
        "address": run.address,
        "trial_timeout_s": timeout,
    }
    manifest = build_manifest(
        grid.to_dict(), _metrics_key(run.metrics, out), run_info, list(grid.seed_values), len(specs)
    )
    if run.rerun_planners:
        if not run.resume:
            raise ConfigError(
                "--rerun-planner needs --resume (it re-runs rows of a results folder)"
            )
        bad = [p for p in run.rerun_planners if p not in grid.planners]
        if bad:
            raise ConfigError(
                f"--rerun-planner {bad[0]!r} is not in this grid; valid: {', '.join(grid.planners)}"
            )
    has_results = any((out / name).exists() for name in OUTPUTS)
    done: dict[str, str] = {}
    if has_results and run.resume:
        check_same_config(
            out,
            manifest,
            _metrics_key(MetricsConfig(), out),
            ignore_hashes=bool(run.rerun_planners),
        )
        if csv_path.exists():
            try:
                done = read_lines(csv_path)
            except SchemaError as exc:
                raise ConfigError(f"--resume: {exc}") from None
            if done and not csv_path.read_text(encoding="utf-8").startswith(header()):
                write_lines(csv_path, list(done.values()))  # a file from before a new column
        unknown = set(done) - {s.trial_id for s in specs}
        if unknown:
            raise ConfigError(f"--resume: {csv_path} holds trials not in this grid")
        if run.rerun_planners:
            planner_of = {s.trial_id: s.planner for s in specs}
            kept = {k: v for k, v in done.items() if planner_of[k] not in run.rerun_planners}
            if len(kept) != len(done):
                write_lines(csv_path, list(kept.values()))
            done = kept
    elif has_results and not run.overwrite:
        raise ConfigError(
            f"--out {out} already holds results; pass --resume to continue them "
            "or --overwrite to replace them"
        )
    tasks = [
        TrialTask(i, s, run.metrics, hook) for i, s in enumerate(specs) if s.trial_id not in done
    ]
    executor = make_executor(run.executor, run.workers, run.address)
    try:
        _make_dir(out)
        if has_results and not run.resume:
            for name in OUTPUTS:
                p = out / name
                shutil.rmtree(p) if p.is_dir() else p.unlink(missing_ok=True)
        old = read_manifest(out) if run.resume else None
        if old is not None and old.get("complete") and not tasks:
            # nothing to run: the folder's provenance (the command and commit of the runs
            # that made its rows) stays as it is
            return RunResult(csv_path, len(specs), 0, {})
        runs = (old or {}).get("runs", [])
        started = datetime.now(UTC).isoformat(timespec="seconds")
        entry = {"started": started, "trials": len(tasks), **run_info}
        if run.rerun_planners:
            entry["rerun_planners"] = list(run.rerun_planners)
        manifest["runs"] = [*runs, entry]
        if old is not None:
            manifest["created"] = old.get("created", manifest["created"])
        write_manifest(out, manifest)
        return _execute(specs, tasks, done, executor, timeout, csv_path, manifest, run)
    finally:
        executor.close()


def _execute(specs, tasks, done, executor, timeout, csv_path, manifest, run) -> RunResult:
    order = {s.trial_id: i for i, s in enumerate(specs)}
    ok_col = NAMES.index("success")
    failures = sum(1 for line in done.values() if next(csv.reader([line]))[ok_col] != "true")
    bar = tqdm(
        total=len(specs),
        initial=len(done),
        desc="trials",
        unit="trial",
        disable=not run.progress,
        dynamic_ncols=True,
    )
    bar.set_postfix(failures=failures)
    outcomes: Counter[str] = Counter()
    interrupted = False
    appender = CsvAppender(csv_path)
    results = executor.run(tasks, timeout)
    try:
        for _task, row in results:
            appender.append(row)
            outcomes[row["outcome"]] += 1
            if row["outcome"] != "success":
                failures += 1
                bar.set_postfix(failures=failures, last=row["outcome"])
            bar.update(1)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        results.close()  # kills the trials still running (an interrupt, not garbage collection)
        appender.close()
        lines = read_lines(csv_path)
        write_lines(csv_path, [lines[t] for t in sorted(lines, key=order.__getitem__)])
        manifest["runs"][-1]["finished"] = datetime.now(UTC).isoformat(timespec="seconds")
        manifest["runs"][-1]["interrupted"] = interrupted
        manifest["complete"] = len(lines) == len(specs)
        write_manifest(csv_path.parent, manifest)
        try:
            bar.close()
        except OSError:  # stderr gone (closed pipe): the results are already safe
            pass
    return RunResult(csv_path, len(specs), sum(outcomes.values()), dict(outcomes))


__all__ = ["CSV_NAME", "RunConfig", "RunResult", "check_learned_planners", "run_grid"]
