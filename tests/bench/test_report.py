"""Tests of bench.plots and bench.report: headless plots and report.md from the CSV alone."""

from __future__ import annotations

import numpy as np
import pytest

from bench import report
from bench.plots import PLOTS
from bench.schema import DUE_COLUMNS, TIMING_COLUMNS, complete_row, failure_row, read_csv, write_csv
from bench.spec import TrialSpec


def synthetic_rows() -> list[dict]:
    """2 planners × 2 terrains × 2 difficulties × 6 seeds; 'b' fails more on hard ground."""
    rng = np.random.default_rng(0)
    rows = []
    for terrain in ("flat", "rough"):
        for d in (0.0, 1.0):
            for seed in range(6):
                for planner in ("raibert", "quadsdk"):
                    spec = TrialSpec(
                        planner=planner, terrain=terrain, difficulty=d, seed=seed, duration=5.0
                    )
                    if terrain == "rough" and d == 1.0 and seed == 5 and planner == "quadsdk":
                        rows.append(failure_row(spec, "crashed", "worker killed by SIGSEGV"))
                        continue
                    fail = (
                        terrain == "rough"
                        and d == 1.0
                        and seed < (4 if planner == "raibert" else 1)
                    )
                    row = {"trial_id": spec.trial_id, **spec.to_dict()}
                    row["outcome"] = "fall" if fail else "success"
                    for name in DUE_COLUMNS:
                        row[name] = float(rng.normal(0.02, 0.01))
                    for name in (
                        "stability_samples",
                        "guard_clamps",
                        "guard_scalings",
                        "mpc_fail",
                        "wbc_fail",
                        "fallback_ticks",
                    ):
                        row[name] = int(rng.integers(0, 3))
                    row.update(planner_counters="{}", duration_s=2.0 if fail else 5.0)
                    row.update({n: 1.0 for n in TIMING_COLUMNS})
                    rows.append(complete_row(row))
    return rows


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    d = tmp_path_factory.mktemp("report") / "run"
    d.mkdir()
    write_csv(d / "trials.csv", synthetic_rows())
    return d


def test_each_plot_is_a_function_of_a_frame_and_a_path(results, tmp_path):
    df = read_csv(results / "trials.csv")
    for name, fn in PLOTS.items():
        out = fn(df, tmp_path / f"{name}.png")
        assert out.stat().st_size > 1000
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_from_the_csv_alone(results, capsys):
    assert report.main([str(results)]) == 0
    text = (results / "report.md").read_text()
    for heading in (
        "## Success rate",
        "## Paired comparison",
        "## Stability margins",
        "## Failure modes",
        "## Solver failures",
        "Crashed and timed-out",
    ):
        assert heading in text
    # rough, difficulty 1: raibert 2/6, quadsdk 4/6 (its crashed trial is a failure, not a
    # missing row); pairs: both 1, raibert only 1 (the crash), quadsdk only 3, neither 1
    assert "| 1 | 2/6 = 0.33 [0.10, 0.70] | 4/6 = 0.67 [0.30, 0.90] |" in text
    assert "| 1 | raibert vs quadsdk | 6 | 1 | 1 | 3 | 1 | -0.33 [-0.83, 0.33] | 0.625 |" in text
    # the whole grid pooled: the 12 flat and 6 easy rough pairs add to "both" only
    whole = text.split("### whole grid")[1]
    assert "| all | raibert vs quadsdk | 24 | 19 | 1 | 3 | 1 | -0.08 [" in whole
    for name in PLOTS:
        assert (results / "plots" / f"{name}.png").is_file()
    assert report.render(read_csv(results / "trials.csv")) == report.render(
        read_csv(results / "trials.csv")
    )


def test_report_of_a_missing_directory_is_exit_2(tmp_path, capsys):
    assert report.main([str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and err.count("\n") == 1
