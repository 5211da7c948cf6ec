"""The typed schema of trials.csv: one row per trial, validated on write and on read.

Every column has a dtype (str, float, int, bool), whether it is `required` (non-empty in
every row), whether it is `due` (a finite number in every row of a trial that was actually
simulated, i.e. not crashed / timeout), and whether it is a `timing` column (wall-clock
figures, the only columns that differ between two runs of the same command).

Values are written deterministically: floats as Python's shortest round-trip `repr`, NaN and
None as the empty field, bools as true / false, faults as a comma-joined list; every record
is one line, so a file cut by a kill is repaired by dropping its last partial line.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from bench.spec import DEFAULT_ROBOT, TrialSpec
from sim.exceptions import StepbenchError

OUTCOMES = (
    "success",
    "fall",
    "diverged",
    "solver_failure",
    "off_course",
    "no_progress",
    "planner_error",
    "crashed",
    "timeout",
)
"""Every outcome a trial can have (bench.trial uses this list)."""
NOT_SIMULATED = ("crashed", "timeout")
"""Outcomes of trials whose worker gave no result: their metrics are empty."""
DTYPES = ("str", "float", "int", "bool")


class SchemaError(StepbenchError, ValueError):
    """A row or a CSV file does not match the schema."""


@dataclass(frozen=True)
class Column:
    """One column of trials.csv."""

    name: str
    dtype: str
    """One of DTYPES."""
    doc: str
    required: bool = False
    """Non-empty in every row."""
    due: bool = False
    """A finite number in every row whose trial was simulated (outcome not in NOT_SIMULATED)."""
    timing: bool = False
    """Wall-clock dependent: excluded from the reproducibility comparison."""


def _c(name: str, dtype: str, doc: str, **kw: bool) -> Column:
    return Column(name, dtype, doc, **kw)


_R = {"required": True}
_D = {"due": True}
_T = {"timing": True}

COLUMNS: tuple[Column, ...] = (
    _c("trial_id", "str", "TrialSpec.trial_id", **_R),
    _c("planner", "str", "planner registry name", **_R),
    _c("terrain", "str", "terrain family or Quad-SDK world, or 'file'", **_R),
    _c("difficulty", "float", "terrain difficulty in [0, 1]", **_R),
    _c("seed", "int", "trial seed (terrain and every random draw)", **_R),
    _c("duration", "float", "simulated time limit [s]", **_R),
    _c("vx", "float", "commanded forward velocity [m/s]", **_R),
    _c("vy", "float", "commanded lateral velocity [m/s]", **_R),
    _c("yaw_rate", "float", "commanded yaw rate [rad/s]", **_R),
    _c("path", "str", "reference path name; empty in velocity mode"),
    _c("path_speed", "float", "path-following speed [m/s]", **_R),
    _c("gait", "str", "gait name", **_R),
    _c("terrain_file", "str", "user heightfield .npy; empty for a family"),
    _c("terrain_resolution", "float", "user heightfield resolution [m]"),
    _c("checkpoint", "str", "residual-policy checkpoint"),
    _c("faults", "str", "comma-joined TrialSpec.faults; empty for none"),
    _c("robot", "str", "robot registry name (sim.robot.ROBOTS); go2 in files written before it"),
    _c(
        "disturbance_desc",
        "str",
        "the terrain family's pushes that took effect (sim.disturbances), '; '-joined",
    ),
    _c("fault_desc", "str", "the drawn fault events (sim.faults), '; '-joined; empty for none"),
    _c("fault_time_s", "float", "onset of the first fault that took effect [s]; empty if none"),
    _c("faults_occurred", "int", "fault events that took effect before the trial ended"),
    _c("fault_last", "str", "name of the last fault that took effect; empty if none"),
    _c("outcome", "str", f"one of {', '.join(OUTCOMES)}", **_R),
    _c("success", "bool", "outcome == success", **_R),
    _c("time_to_failure_s", "float", "duration_s when not success; empty when success"),
    _c(
        "time_to_failure_after_fault_s",
        "float",
        "duration_s - onset of fault_last when not success; empty when success or no fault",
    ),
    _c(
        "detection_time_s",
        "float",
        "when the stack's fault detector declared a fault [s] (without a fault_time_s: a false"
        " alarm); empty: none declared",
    ),
    _c(
        "detection_latency_s",
        "float",
        "detection_time_s - the onset of the trial's actuator fault (in fault_desc) [s]",
    ),
    _c(
        "recovery_time_s",
        "float",
        "fault to a stable three-legged stand (bench.fault_metrics) [s]; empty: none",
    ),
    _c(
        "distance_after_fault_m",
        "float",
        "distance along the commanded course or path from the actuator fault to the end [m]",
    ),
    _c("duration_s", "float", "simulated time reached [s]", **_D),
    _c("distance_m", "float", "distance covered along the commanded course or path [m]", **_D),
    _c("progress", "float", "distance_m / commanded distance so far (<= 1; < 0 backwards)", **_D),
    _c("cross_track_max", "float", "largest |distance| from the commanded course or path [m]"),
    _c("vel_err_mean", "float", "|time-mean planar velocity error| after the transient [m/s]"),
    _c("vel_err_rms", "float", "RMS of the planar velocity error after the transient [m/s]"),
    _c("yaw_rate_err_mean", "float", "|mean yaw-rate error| after the transient [rad/s]"),
    _c("heading_drift_rad", "float", "final yaw - commanded heading (world frame) [rad]"),
    _c("cross_track_rms", "float", "RMS distance from the commanded course or path [m]"),
    _c("margin_min", "float", "min signed COM distance to the support region [m]", **_D),
    _c("margin_mean", "float", "mean signed COM distance to the support region [m]", **_D),
    _c("margin_p05", "float", "5th percentile of the COM margin [m]", **_D),
    _c("support_edge_min", "float", "shortest stance-polygon edge [m]"),
    _c("support_area_ratio_min", "float", "min stance area / nominal, 3-4 feet"),
    _c("cop_margin_min", "float", "min signed COP distance to the support region [m]"),
    _c("zmp_margin_min", "float", "min signed filtered-ZMP distance to the support region [m]"),
    _c("zmp_cop_dist_max", "float", "max distance between the filtered ZMP and the COP [m]"),
    _c("zmp_cop_dist_mean", "float", "mean distance between the filtered ZMP and the COP [m]"),
    _c("cop_ip_tilt_max", "float", "max tilt of the COP-COM inverted pendulum [rad]"),
    _c("cop_ip_angacc_max", "float", "max COM angular acceleration about the COP [rad/s^2]"),
    _c(
        "cop_ip_tilt_max_after_fault",
        "float",
        "cop_ip_tilt_max over [actuator fault onset, + MetricsConfig.fault_window] [rad]",
    ),
    _c(
        "zmp_cop_dist_max_after_fault",
        "float",
        "zmp_cop_dist_max over [actuator fault onset, + MetricsConfig.fault_window] [m]",
    ),
    _c("stability_samples", "int", "samples behind the margins (100 Hz)", **_D),
    _c("zmp_samples", "int", "samples with a defined (load-gated) ZMP"),
    _c("foot_slip_m", "float", "sliding distance of the feet's contact points, summed [m]", **_D),
    _c("stability_violations", "str", "JSON {criterion: first violation time [s]}"),
    _c("feasible_checks", "int", "feasible-region checks (bench.feasible, 50 Hz)"),
    _c("feasible_fraction", "float", "fraction of the checks with the COM feasible"),
    _c("feasible_margin_min", "float", "min signed COM distance to the feasible region [m]"),
    _c("feasible_margin_mean", "float", "mean signed COM distance to the feasible region [m]"),
    _c("feasible_lp_fail", "int", "feasible-region checks whose LP failed numerically"),
    _c("feasible_first_fail_s", "float", "time of the first infeasible check [s]; empty: none"),
    _c("residual_norm_mean", "float", "mean |plan.residual| per plan [m]", **_D),
    _c("residual_norm_max", "float", "max |plan.residual| per plan [m]", **_D),
    _c("guard_clamps", "int", "summed plan.counters['guard_clamps']", **_D),
    _c("guard_scalings", "int", "summed plan.counters['guard_scalings']", **_D),
    _c("planner_counters", "str", "JSON of all summed plan.counters"),
    _c("mpc_fail", "int", "failed MPC solves", **_D),
    _c("wbc_fail", "int", "failed WBC solves", **_D),
    _c("fallback_ticks", "int", "ticks spent in a controller fallback", **_D),
    _c("wall_s", "float", "wall time of the trial [s]", **_T),
    _c("rtf", "float", "real-time factor", **_T),
    _c("mpc_ms_p50", "float", "median MPC time [ms]", **_T),
    _c("mpc_ms_p99", "float", "99th percentile MPC time [ms]", **_T),
    _c("wbc_us_p50", "float", "median WBC time [us]", **_T),
    _c("wbc_us_p99", "float", "99th percentile WBC time [us]", **_T),
    _c(
        "error",
        "str",
        "why a crashed / timeout trial has no result; a planner_error's message; else empty",
    ),
)
SCHEMA: dict[str, Column] = {c.name: c for c in COLUMNS}
NAMES: tuple[str, ...] = tuple(SCHEMA)
TIMING_COLUMNS: tuple[str, ...] = tuple(c.name for c in COLUMNS if c.timing)
DUE_COLUMNS: tuple[str, ...] = tuple(c.name for c in COLUMNS if c.due)
FAULT_COLUMNS: tuple[str, ...] = (
    "detection_time_s",
    "detection_latency_s",
    "recovery_time_s",
    "distance_after_fault_m",
    "cop_ip_tilt_max_after_fault",
    "zmp_cop_dist_max_after_fault",
)
"""The per-trial fault columns (bench.fault_metrics, bench.stability): empty in a trial where
no fault took effect, and in files written before them."""
LEGACY_FILL: dict[str, str] = {
    "robot": DEFAULT_ROBOT,  # before the robot column every trial was go2
    "disturbance_desc": "",  # before the flat family's pushes
    **dict.fromkeys(FAULT_COLUMNS, ""),  # before the per-trial fault columns
}
"""Columns added after results were committed, and the value they read as in a file written
before them."""
SPEC_COLUMNS: tuple[str, ...] = tuple(f for f in TrialSpec.__dataclass_fields__)
PAIR_COLUMNS: tuple[str, ...] = tuple(c for c in SPEC_COLUMNS if c not in ("planner", "checkpoint"))
"""What two planners' trials share when they are the same trial (pairing key)."""


# -- values ----------------------------------------------------------------------------------
def _is_missing(v: Any) -> bool:
    return v is None or (isinstance(v, float | np.floating) and math.isnan(v))


def _coerce(col: Column, v: Any) -> Any:
    """The Python value of `v` for `col`; None when missing. Raises SchemaError."""
    if col.name == "faults" and isinstance(v, list | tuple):
        v = ",".join(str(x) for x in v)
    if _is_missing(v) or (col.dtype == "str" and v == ""):
        if col.required:
            raise SchemaError(f"column {col.name!r} is required, got {v!r}")
        return None
    if col.dtype == "float":
        if isinstance(v, bool | np.bool_) or not isinstance(
            v, int | float | np.integer | np.floating
        ):
            raise SchemaError(f"column {col.name!r} wants a float, got {v!r}")
        return float(v)
    if col.dtype == "int":
        if isinstance(v, bool | np.bool_) or not isinstance(v, int | np.integer):
            raise SchemaError(f"column {col.name!r} wants an int, got {v!r}")
        return int(v)
    if col.dtype == "bool":
        if not isinstance(v, bool | np.bool_):
            raise SchemaError(f"column {col.name!r} wants a bool, got {v!r}")
        return bool(v)
    if not isinstance(v, str):
        raise SchemaError(f"column {col.name!r} wants a str, got {v!r}")
    return " | ".join(v.splitlines()) if "\n" in v or "\r" in v else v


def validate_row(row: Mapping[str, Any]) -> dict[str, Any]:
    """Check one row against the schema; return it with canonical Python values."""
    keys = set(row)
    missing = [n for n in NAMES if n not in keys]
    extra = sorted(keys - set(NAMES))
    if missing or extra:
        raise SchemaError(
            f"row {row.get('trial_id')!r}: missing columns {missing}, extra {extra} "
            "(a new column needs its line in bench.schema.COLUMNS)"
        )
    out = {n: _coerce(SCHEMA[n], row[n]) for n in NAMES}
    _check_semantics(out["trial_id"], out["outcome"], out["success"])
    return out


def _check_semantics(trial_id: str, outcome: str, success: bool) -> None:
    if outcome not in OUTCOMES:
        raise SchemaError(f"row {trial_id!r}: outcome {outcome!r} not in {', '.join(OUTCOMES)}")
    if success != (outcome == "success"):
        raise SchemaError(f"row {trial_id!r}: success={success} but outcome={outcome!r}")


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def format_row(row: Mapping[str, Any]) -> str:
    """One CSV line (with its newline) of a row, validated."""
    clean = validate_row(row)
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_fmt(clean[n]) for n in NAMES])
    return buf.getvalue()


def header() -> str:
    return ",".join(NAMES) + "\n"


# -- files -----------------------------------------------------------------------------------
def repair_partial(path: Path) -> None:
    """Cut a last record left incomplete by a kill (every record ends with a newline)."""
    with open(path, "rb+") as f:
        data = f.read()
        if data and not data.endswith(b"\n"):
            f.truncate(data.rfind(b"\n") + 1)


class CsvAppender:
    """Appends validated rows to a CSV, flushed and synced one by one."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        if self.path.exists():
            repair_partial(self.path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._f = open(self.path, "a", encoding="utf-8", newline="")  # noqa: SIM115
        if new:
            self._write(header())

    def _write(self, text: str) -> None:
        self._f.write(text)
        self._f.flush()
        os.fsync(self._f.fileno())

    def append(self, row: Mapping[str, Any]) -> None:
        self._write(format_row(row))

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> CsvAppender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _complete_records(text: str) -> str:
    """`text` without a last record cut short by a kill (every record ends with a newline)."""
    return text if not text or text.endswith("\n") else text[: text.rfind("\n") + 1]


def read_lines(path: Path) -> dict[str, str]:
    """trial_id -> raw CSV line of a trials.csv (validated; a partial last line is ignored)."""
    text = _complete_records(Path(path).read_text(encoding="utf-8"))
    lines = text.splitlines(keepends=True)
    if not lines:
        return {}
    raw = _frame_from_text(text, str(path))
    if lines[0] != header():
        return _upgraded_lines(raw, str(path))
    validate_frame(raw)
    out: dict[str, str] = {}
    for line in lines[1:]:
        out[next(csv.reader([line]))[0]] = line
    return out


def _upgraded_lines(raw: pd.DataFrame, where: str) -> dict[str, str]:
    """trial_id -> CSV line in today's schema of a file written before a column was added:
    the columns `validate_frame` fills for old files take their fill value, every other field
    is kept as written (SchemaError when the file misses any other column)."""
    validate_frame(raw)  # raises unless only LEGACY_FILL columns are missing
    out: dict[str, str] = {}
    for i in range(len(raw)):
        fields = [str(raw[n].iloc[i]) if n in raw.columns else LEGACY_FILL[n] for n in NAMES]
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(fields)
        out[fields[0]] = buf.getvalue()
    return out


def write_lines(path: Path, lines: Iterable[str]) -> None:
    """Write header + lines atomically (temp file + rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8", newline="") as f:
        f.write(header())
        for line in lines:
            f.write(line)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_csv(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """Validate and write rows (in the given order)."""
    write_lines(path, [format_row(r) for r in rows])


def _frame_from_text(text: str, where: str) -> pd.DataFrame:
    try:
        raw = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False, na_filter=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise SchemaError(f"{where}: not a CSV: {exc}") from None
    raw.attrs["where"] = where
    return raw


def validate_frame(df: pd.DataFrame) -> pd.DataFrame:
    """Check a frame of strings (as read) or typed values; return it typed.

    str columns hold "" for missing, float columns NaN, int columns pandas Int64 (<NA>).
    """
    where = df.attrs.get("where", "frame")
    missing_new = {n: v for n, v in LEGACY_FILL.items() if n not in df.columns}
    if missing_new:  # written before these columns existed
        df = df.assign(**missing_new)
        df.attrs["where"] = where
    cols = list(df.columns)
    if sorted(cols) != sorted(NAMES):
        missing = [n for n in NAMES if n not in cols]
        extra = [c for c in cols if c not in SCHEMA]
        raise SchemaError(f"{where}: missing columns {missing}, extra {extra}")
    out = pd.DataFrame(index=df.index)
    for col in COLUMNS:
        s = df[col.name].astype(object)
        empty = s.map(lambda v: _is_missing(v) or v is pd.NA or v == "").astype(bool)
        if col.required and empty.any():
            raise SchemaError(f"{where}: column {col.name!r} empty in row {int(empty.idxmax())}")
        if col.dtype == "str":
            out[col.name] = s.where(~empty, "").astype(object)
        elif col.dtype == "bool":
            vals = s.map({"true": True, "false": False, True: True, False: False})
            if vals.isna().any():
                raise SchemaError(f"{where}: column {col.name!r} wants true/false")
            out[col.name] = vals.astype(bool)
        else:
            num = pd.to_numeric(s.where(~empty, np.nan), errors="coerce")
            if (num.isna() & ~empty).any():
                bad = s[num.isna() & ~empty].iloc[0]
                raise SchemaError(f"{where}: column {col.name!r} wants a number, got {bad!r}")
            if col.dtype == "int":
                if ((num % 1 != 0) & num.notna()).any():
                    raise SchemaError(f"{where}: column {col.name!r} wants an int")
                out[col.name] = num.astype("Int64")
            else:
                out[col.name] = num.astype(float)
    for tid, outcome, success in zip(out.trial_id, out.outcome, out.success, strict=True):
        _check_semantics(tid, outcome, bool(success))
    dup = out.trial_id.duplicated()
    if dup.any():
        raise SchemaError(f"{where}: duplicate trial_id {out.trial_id[dup].iloc[0]!r}")
    return out


def read_csv(path: str | Path) -> pd.DataFrame:
    """Read and validate trials.csv into a typed frame (schema column order).

    A last record without its newline (a write cut short by a kill) is ignored.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SchemaError(f"cannot read {path}: {exc.strerror}") from None
    text = _complete_records(text)
    if not text.strip():
        raise SchemaError(f"{path}: empty file")
    return validate_frame(_frame_from_text(text, str(path)))


# -- rows of trials --------------------------------------------------------------------------
def spec_from_row(row: Mapping[str, Any]) -> TrialSpec:
    """The TrialSpec of a row (typed frame row or dict); its trial_id must match."""

    def opt(name: str) -> Any:
        v = row[name]
        return None if _is_missing(v) or v == "" or v is pd.NA else v

    res = opt("terrain_resolution")
    faults = str(row["faults"] or "")
    spec = TrialSpec(
        planner=str(row["planner"]),
        terrain=str(row["terrain"]),
        difficulty=float(row["difficulty"]),
        seed=int(row["seed"]),
        duration=float(row["duration"]),
        vx=float(row["vx"]),
        vy=float(row["vy"]),
        yaw_rate=float(row["yaw_rate"]),
        path=opt("path"),
        path_speed=float(row["path_speed"]),
        gait=str(row["gait"]),
        terrain_file=opt("terrain_file"),
        terrain_resolution=None if res is None else float(res),
        checkpoint=opt("checkpoint"),
        faults=tuple(f for f in faults.split(",") if f),
        robot=str(opt("robot") or DEFAULT_ROBOT),
    )
    if spec.trial_id != row["trial_id"]:
        raise SchemaError(f"row {row['trial_id']!r} does not rebuild its spec ({spec.trial_id})")
    return spec


def failure_row(spec: TrialSpec, outcome: str, error: str) -> dict[str, Any]:
    """The row of a trial whose worker gave no result (crashed, timeout)."""
    row: dict[str, Any] = dict.fromkeys(NAMES)
    row.update(spec.to_dict(), trial_id=spec.trial_id, outcome=outcome, success=False)
    row["error"] = error
    return row


def complete_row(row: Mapping[str, Any]) -> dict[str, Any]:
    """A run_trial row plus the suite's derived columns, every schema column present."""
    out: dict[str, Any] = dict.fromkeys(NAMES)
    out.update(row)
    out["success"] = out["outcome"] == "success"
    out["time_to_failure_s"] = None if out["success"] else out.get("duration_s")
    out.setdefault("error", None)
    return out


def nan_violations(df: pd.DataFrame) -> list[str]:
    """Rows of simulated trials with an empty / non-finite due column."""
    sim = df[~df.outcome.isin(NOT_SIMULATED)]
    bad: list[str] = []
    for name in DUE_COLUMNS:
        v = pd.to_numeric(sim[name], errors="coerce").astype(float)
        for tid in sim.trial_id[~np.isfinite(v.to_numpy())]:
            bad.append(f"{tid}: {name} is not a finite number")
    failed = df[~df.success]
    ttf = failed.time_to_failure_s.to_numpy(dtype=float)
    dur = failed.duration_s.to_numpy(dtype=float)
    for tid, a, b in zip(failed.trial_id, ttf, dur, strict=True):
        if not (np.isnan(a) and np.isnan(b)) and a != b:
            bad.append(f"{tid}: time_to_failure_s {a} != duration_s {b}")
    for tid in df.trial_id[df.success & df.time_to_failure_s.notna()]:
        bad.append(f"{tid}: time_to_failure_s set on a success")
    for tid in df.trial_id[df.success & df.time_to_failure_after_fault_s.notna()]:
        bad.append(f"{tid}: time_to_failure_after_fault_s set on a success")
    return bad


__all__ = [
    "COLUMNS",
    "DUE_COLUMNS",
    "FAULT_COLUMNS",
    "LEGACY_FILL",
    "NAMES",
    "NOT_SIMULATED",
    "OUTCOMES",
    "PAIR_COLUMNS",
    "SCHEMA",
    "TIMING_COLUMNS",
    "Column",
    "CsvAppender",
    "SchemaError",
    "complete_row",
    "failure_row",
    "format_row",
    "nan_violations",
    "read_csv",
    "read_lines",
    "spec_from_row",
    "validate_frame",
    "validate_row",
    "write_csv",
    "write_lines",
]
