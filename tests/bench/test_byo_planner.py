"""Bring your own planner: by file, by module, by entry point, through bench.trial and
bench.compare, and a planner that fails gets a planner_error row, never a crashed run."""

import json
import textwrap
from pathlib import Path

import pytest

from bench import compare, trial
from bench.schema import OUTCOMES, read_csv
from planners.exceptions import PlannerError
from planners.registry import ENTRY_POINT_GROUP, make_planner, planner_factory
from sim.exceptions import ConfigError

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = f"{ROOT / 'examples' / 'lookahead_planner.py'}:LookaheadPlanner"

BAD = textwrap.dedent(
    """
    import numpy as np
    from planners.base import FootholdPlan, FootstepPlanner
    from planners.raibert import RaibertPlanner

    class Raises(FootstepPlanner):
        def plan(self, ctx):
            if ctx.state.t > 0.1:
                raise RuntimeError("lost my map")
            return RaibertPlanner().plan(ctx)

    class Nan(FootstepPlanner):
        def plan(self, ctx):
            fh = RaibertPlanner().plan(ctx).footholds.copy()
            fh[2, 1] = np.nan
            return FootholdPlan(fh)

    class Shape(FootstepPlanner):
        def plan(self, ctx):
            return FootholdPlan(np.zeros((4, 2)))

    class BadInit(FootstepPlanner):
        def __init__(self):
            raise OSError("no GPU")

        def plan(self, ctx):
            raise AssertionError
    """
)


def _trial(capsys, *args: str) -> dict:
    argv = ["--terrain", "flat", "--duration", "0.4", *args]
    assert trial.main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_example_planner_runs_through_bench_compare(tmp_path):
    """The example, from outside the registry, beside raibert on a 1 x 1 x 1 grid."""
    out = tmp_path / "out"
    argv = [
        "--terrain", "rough", "--difficulties", "0.4", "--seeds", "1", "--duration", "1.5",
        "--planners", "raibert", "--planner", EXAMPLE,
        "--out", str(out), "--workers", "1", "--no-progress",
    ]  # fmt: skip
    assert compare.main(argv) == 0
    df = read_csv(out / "trials.csv")
    assert list(df["planner"]) == ["raibert", EXAMPLE]
    assert df["trial_id"].iloc[1].startswith("LookaheadPlanner-rough-d0.40-s0-")
    assert set(df["outcome"]) <= {"success", "no_progress", "fall"}
    assert (df["duration_s"] > 0).all()
    assert (out / "report.md").is_file()


def test_planner_by_module_reference_and_by_entry_point(tmp_path, monkeypatch, capsys):
    pkg = tmp_path / "myplanners"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "look.py").write_text((ROOT / "examples" / "lookahead_planner.py").read_text())
    dist = tmp_path / "myplanners-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: myplanners\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        f"[{ENTRY_POINT_GROUP}]\nlook = myplanners.look:LookaheadPlanner\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    row = _trial(capsys, "--planner", "myplanners.look:LookaheadPlanner")
    assert row["outcome"] in ("success", "no_progress")
    assert row["planner"] == "myplanners.look:LookaheadPlanner"
    row = _trial(capsys, "--planner", "look")  # the installed plugin, by its name
    assert row["planner"] == "look" and row["trial_id"].startswith("look-flat-")
    assert type(make_planner("look")).__name__ == "LookaheadPlanner"


@pytest.mark.parametrize(
    ("cls", "message"),
    [
        ("Raises", "raised RuntimeError at t=0.1"),
        ("Nan", "non-finite footholds"),
        ("Shape", "shape (4, 2), not (4, 3)"),
        ("BadInit", "could not be built: OSError: no GPU"),
    ],
)
def test_a_failing_planner_is_a_planner_error_row(tmp_path, capsys, cls, message):
    bad = tmp_path / "bad.py"
    bad.write_text(BAD)
    row = _trial(capsys, "--planner", f"{bad}:{cls}")
    assert row["outcome"] == "planner_error" and row["success"] is False
    assert message in row["error"]
    assert "planner_error" in OUTCOMES and "planner_error" in trial.OUTCOMES


def test_a_failing_planner_in_a_grid_is_a_row_not_a_crash(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text(BAD)
    out = tmp_path / "out"
    argv = [
        "--terrain", "flat", "--difficulties", "0", "--seeds", "1", "--duration", "0.5",
        "--planners", f"raibert,{bad}:Raises,{bad}:Nan", "--out", str(out),
        "--workers", "1", "--no-progress", "--no-report",
    ]  # fmt: skip
    assert compare.main(argv) == 0
    df = read_csv(out / "trials.csv").set_index("planner")
    assert df.loc["raibert", "outcome"] in ("success", "no_progress")
    assert df.loc[f"{bad}:Raises", "outcome"] == "planner_error"
    assert "lost my map" in df.loc[f"{bad}:Raises", "error"]
    assert df.loc[f"{bad}:Nan", "outcome"] == "planner_error"


def test_bad_references_are_one_line_config_errors(tmp_path, capsys):
    for ref, match in [
        ("nope_module_xyz:Planner", "cannot import nope_module_xyz"),
        (f"{tmp_path}/missing.py:P", "no such file"),
        (f"{EXAMPLE.rsplit(':', 1)[0]}:Nothing", "has no attribute 'Nothing'"),
        ("nonesuch", "valid planners: raibert, quadsdk, residual"),
    ]:
        with pytest.raises(ConfigError, match=match):
            planner_factory(ref)
    assert trial.main(["--planner", "nope_module_xyz:P"]) == 2
    assert "cannot import" in capsys.readouterr().err
    assert issubclass(PlannerError, Exception)
