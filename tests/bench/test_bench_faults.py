"""Faults in the benchmark: the trial spec draws them, the row records them, the report
compares the planners on them."""

from __future__ import annotations

import numpy as np
import pytest

from bench import compare, report
from bench import trial as trial_cli
from bench.schema import DUE_COLUMNS, TIMING_COLUMNS, complete_row, read_csv, validate_row
from bench.schema import write_csv as write_trials
from bench.spec import TrialSpec
from bench.stability import MetricsConfig, suite_observers
from bench.trial import run_trial, terrain_for
from sim.faults import Course, FaultInjector, draw_faults

COURSE = Course((0.0, 0.0), (-1.5, 12.5, -2.0, 2.0))


def test_every_planner_meets_the_same_fault_and_seeds_differ():
    names = ("calf_loss", "push", "ice")
    a = TrialSpec(planner="raibert", seed=5, faults=names)
    b = a.with_planner("quadsdk")
    assert draw_faults(names, a.rng, COURSE) == draw_faults(names, b.rng, COURSE)
    other = TrialSpec(planner="raibert", seed=6, faults=names)
    assert draw_faults(names, a.rng, COURSE) != draw_faults(names, other.rng, COURSE)
    # adding a fault does not change the draw of the others
    alone = TrialSpec(seed=5, faults=("push",))
    assert draw_faults(("push",), alone.rng, COURSE)[0] == draw_faults(names, a.rng, COURSE)[1]


def _early_calf_loss() -> tuple[TrialSpec, float]:
    for seed in range(100):
        spec = TrialSpec(terrain="flat", seed=seed, vx=0.4, faults=("calf_loss",))
        (ev,) = draw_faults(spec.faults, spec.rng, COURSE)
        if ev.time < 4.4:
            return spec, ev.time
    raise AssertionError("no early calf_loss in 100 seeds")


def test_a_trial_with_a_calf_loss_records_the_fault(tmp_path):
    spec, t_fault = _early_calf_loss()
    spec = TrialSpec(**{**spec.to_dict(), "faults": spec.faults, "duration": t_fault + 1.0})
    terrain = terrain_for(spec)
    expected = FaultInjector.for_trial(
        spec.faults, spec.rng, Course((0.0, 0.0), terrain.extent), 0.002
    ).describe()
    cfg = MetricsConfig(trace_dir=str(tmp_path / "traces"))
    row = complete_row(run_trial(spec, observers=suite_observers(cfg)))
    validate_row(row)
    assert row["fault_desc"] == expected and "zero torque" in expected
    assert row["faults_occurred"] == 1 and row["fault_last"] == "calf_loss"
    assert row["fault_time_s"] == pytest.approx(t_fault, abs=0.0021)
    if row["success"]:
        assert row["time_to_failure_after_fault_s"] is None
    else:
        assert row["time_to_failure_after_fault_s"] == pytest.approx(
            row["duration_s"] - row["fault_time_s"]
        )
    assert row["feasible_checks"] > 30 and row["feasible_lp_fail"] == 0
    with np.load(tmp_path / "traces" / f"{spec.trial_id}.npz") as z:
        assert list(z["fault_names"]) == ["calf_loss"]
        assert z["fault_onsets"][0] == pytest.approx(row["fault_time_s"], abs=1e-5)
        assert len(z["t"]) > 50 and z["com_xy"].shape == (len(z["t"]), 2)
        assert len(z["feasible_t"]) == row["feasible_checks"]
    assert (tmp_path / "traces" / f"{spec.trial_id}.npz").stat().st_size < 30_000


def test_a_trial_ending_before_its_fault_has_no_fault_time():
    row = run_trial(TrialSpec(terrain="flat", duration=0.3, vx=0.0, faults=("push",)))
    assert row["fault_desc"].startswith("push: ") and row["faults_occurred"] == 0
    assert row["fault_time_s"] is None and row["time_to_failure_after_fault_s"] is None


def test_unknown_fault_is_one_line_exit_2_and_nothing_written(tmp_path, capsys):
    out = tmp_path / "run"
    assert compare.main(["--faults", "calf_loss,lava", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "valid faults: hip_loss" in err and err.count("\n") == 1
    assert not out.exists()
    assert trial_cli.main(["--faults", "lava", "--duration", "0.1"]) == 2
    assert "valid faults" in capsys.readouterr().err


def _fault_rows() -> list[dict]:
    """2 planners x 4 seeds with calf_loss,push; quadsdk falls after the fault on seeds 0, 1;
    raibert on seed 0 only, and on seed 3 before any fault."""
    rng = np.random.default_rng(1)
    rows = []
    for seed in range(4):
        for planner in ("raibert", "quadsdk"):
            spec = TrialSpec(
                planner=planner,
                terrain="rough",
                difficulty=0.3,
                seed=seed,
                duration=12.0,
                faults=("calf_loss", "push"),
            )
            row = {"trial_id": spec.trial_id, **spec.to_dict()}
            for name in DUE_COLUMNS:
                row[name] = float(rng.normal(0.02, 0.01))
            for name in ("stability_samples", "guard_clamps", "guard_scalings"):
                row[name] = 1
            row.update(mpc_fail=0, wbc_fail=0, fallback_ticks=0, planner_counters="{}")
            row.update({n: 1.0 for n in TIMING_COLUMNS})
            fails_after = (planner == "quadsdk" and seed < 2) or (
                planner == "raibert" and seed == 0
            )
            fails_before = planner == "raibert" and seed == 3
            onset = 4.0 + seed
            row.update(
                fault_desc=f"calf_loss: RL calf zero torque at {onset:.2f} s; push: ...",
                fault_time_s=None if fails_before else onset,
                faults_occurred=0 if fails_before else 1,
                fault_last=None if fails_before else "calf_loss",
                feasible_checks=100,
                feasible_fraction=0.9,
                feasible_margin_min=-0.01,
                feasible_margin_mean=0.1,
                feasible_lp_fail=0,
            )
            if not fails_before:  # detected 10 ms x (seed + 1) after; stood up unless it fell
                latency = 0.01 * (seed + 1)
                row.update(
                    detection_time_s=onset + latency,
                    detection_latency_s=latency,
                    recovery_time_s=None if fails_after else 0.3,
                    distance_after_fault_m=0.1 * (seed + 1),
                    cop_ip_tilt_max_after_fault=0.5,
                    zmp_cop_dist_max_after_fault=0.01,
                )
            if fails_after:
                row.update(outcome="fall", duration_s=onset + 0.5)
                row["time_to_failure_after_fault_s"] = 0.5
            elif fails_before:
                row.update(outcome="fall", duration_s=2.0)
            else:
                row.update(outcome="success", duration_s=12.0)
            rows.append(complete_row(row))
    return rows


def _write_trace(path, t_end: float, onset: float) -> None:
    t = np.arange(0.3, t_end, 0.05, dtype=np.float32)
    m = (0.05 * np.sin(t)).astype(np.float32)
    xy = np.zeros((len(t), 2), dtype=np.float32)
    np.savez_compressed(
        path,
        t=t,
        margin=m,
        cop_margin=m,
        zmp_margin=m,
        com_xy=xy,
        cop_xy=xy,
        zmp_xy=xy,
        feasible_t=t[::2],
        feasible=np.ones(len(t[::2]), dtype=bool),
        feasible_margin=m[::2],
        fault_names=np.array(["calf_loss"]),
        fault_onsets=np.array([onset], dtype=np.float32),
        t_end=np.float32(t_end),
    )


def test_report_compares_the_planners_on_the_faults(tmp_path):
    d = tmp_path / "run"
    (d / "traces").mkdir(parents=True)
    rows = _fault_rows()
    write_trials(d / "trials.csv", rows)
    for r in rows:
        _write_trace(d / "traces" / f"{r['trial_id']}.npz", r["duration_s"], r["fault_time_s"] or 0)
    report.generate(d)
    text = (d / "report.md").read_text()
    assert "## Faults" in text and "### Failures by the last fault" in text
    # raibert: 2/4 succeed, 1 failed before the fault, 1 after; quadsdk: 2/4, 0 before, 2 after
    assert "| calf_loss,push | raibert | 4 | 3 | 2/4 = 0.50 [0.15, 0.85] | 1 | 1 | 0.50" in text
    assert "| calf_loss,push | quadsdk | 4 | 4 | 2/4 = 0.50 [0.15, 0.85] | 0 | 2 | 0.50" in text
    # detection latency, recovery and distance after the fault: medians over the 3 / 4 trials
    # where the fault took effect (raibert's seed 3 failed before it)
    assert "| calf_loss,push | raibert | 3 | 3/3 | 20 | 2/3 | 0.30 | 0.20 | 0.50 | 0.010 |" in text
    assert "| calf_loss,push | quadsdk | 4 | 4/4 | 25 | 2/4 | 0.30 | 0.25 | 0.50 | 0.010 |" in text
    assert "calf_loss: RL calf zero torque at 5.00 s" in text  # drawn faults per seed
    assert (d / "plots" / "fault_traces.png").stat().st_size > 1000
    assert (d / "plots" / "fault_outcomes.png").stat().st_size > 1000
    # the representative pairing: the first where the planners' outcomes differ (seed 1)
    rep = report.representative(read_csv(d / "trials.csv"), d / "traces")
    assert list(rep.planner) == ["raibert", "quadsdk"] and set(rep.seed) == {1}


def test_report_without_faults_has_no_faults_section(tmp_path):
    rows = [{**r, "faults": ""} for r in _fault_rows()]
    d = tmp_path / "nofaults"
    d.mkdir()
    write_trials(d / "trials.csv", rows)
    report.generate(d)
    assert "## Faults" not in (d / "report.md").read_text()
    assert not (d / "plots" / "fault_outcomes.png").exists()
