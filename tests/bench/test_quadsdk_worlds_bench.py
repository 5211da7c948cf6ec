"""Quad-SDK's test worlds in the bench: the grid (one difficulty per world, the group name,
`all` unchanged), the CLI's error for an unknown terrain, the report's worlds section (on a
constructed results CSV, no simulation) and one short real trial onto a step."""

from __future__ import annotations

import numpy as np
import pytest

from bench import compare, report
from bench.grid import GridConfig, available_planners, build_grid
from bench.schema import DUE_COLUMNS, TIMING_COLUMNS, complete_row, read_csv, write_csv
from bench.spec import TrialSpec
from bench.trial import run_trial
from sim.exceptions import ConfigError
from sim.quadsdk_worlds import FEATURE_X, WORLDS
from sim.terrain_families import TERRAINS

SECTION = "## Quad-SDK's test worlds"


def _grid(argv: list[str]) -> GridConfig:
    return compare.grid_from_args(compare.parser().parse_args(argv)).resolved()


def test_group_gives_every_world_once_at_difficulty_0() -> None:
    cfg = GridConfig(
        planners=("raibert",), terrains=("quadsdk_worlds",), difficulties=(0.2, 0.4), seeds=2
    )
    specs = build_grid(cfg)
    assert [s.terrain for s in specs[::2]] == list(WORLDS)
    assert {s.difficulty for s in specs} == {0.0}
    assert len(specs) == len(WORLDS) * 2
    assert all("-d0.00-" in s.trial_id for s in specs)
    assert cfg.resolved().difficulties == (0.0,)  # what the manifest records
    assert len({s.trial_id for s in specs}) == len(specs)


def test_mixed_grid_keeps_the_difficulties_of_the_families() -> None:
    specs = build_grid(
        GridConfig(
            planners=("raibert",),
            terrains=("rough", "qs_step_20"),
            difficulties=(0.2, 0.4),
            seeds=1,
        )
    )
    assert [(s.terrain, s.difficulty) for s in specs] == [
        ("rough", 0.2),
        ("rough", 0.4),
        ("qs_step_20", 0.0),
    ]


def test_cli_subset_group_and_all() -> None:
    sub = _grid(["--terrain", "qs_gap_40,qs_slope_20", "--planners", "raibert"])
    assert sub.terrains == ("qs_gap_40", "qs_slope_20")
    worlds = _grid(["--terrain", "quadsdk_worlds", "--difficulties", "0.2,0.4"])
    assert worlds.terrains == tuple(WORLDS)
    assert len(build_grid(worlds)) == len(WORLDS) * 10 * len(available_planners())
    # `all` is exactly the seven procedural families, as the committed reference grid ran it
    every = _grid(["--terrain", "all"])
    assert every.terrains == tuple(TERRAINS)
    assert every.terrains == ("flat", "rough", "slopes", "stairs", "stones", "gaps", "mixed")
    assert compare.default_out(compare.parser().parse_args(["--terrain", "quadsdk_worlds"])) == (
        compare.Path("results/quadsdk_worlds")
    )


def test_unknown_terrain_is_one_line_exit_2_listing_the_worlds(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    rc = compare.main(["--terrain", "qs_moon", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err, err
    assert "qs_step_20" in err and "quadsdk_worlds" in err and "valid terrains: all, flat" in err
    assert not out.exists()
    with pytest.raises(ConfigError, match="qs_rough_25"):
        TrialSpec(terrain="qs_moon").validate()


def _rows(terrains: tuple[str, ...]) -> list[dict]:
    """raibert and quadsdk × terrains × 4 seeds; quadsdk fails seed 0 of every world."""
    rng = np.random.default_rng(0)
    rows = []
    for terrain in terrains:
        for seed in range(4):
            for k, planner in enumerate(("raibert", "quadsdk")):
                spec = TrialSpec(planner=planner, terrain=terrain, seed=seed, duration=15.0)
                fail = terrain in WORLDS and planner == "quadsdk" and seed == 0
                row = {"trial_id": spec.trial_id, **spec.to_dict()}
                row["outcome"] = "fall" if fail else "success"
                for name in DUE_COLUMNS:
                    row[name] = float(rng.normal(0.02, 0.01))
                for name in ("stability_samples", "guard_clamps", "guard_scalings"):
                    row[name] = 1
                row.update(mpc_fail=0, wbc_fail=0, fallback_ticks=0, planner_counters="{}")
                row.update(duration_s=3.0 if fail else 15.0)
                row["distance_m"] = 2.0 + seed + k  # raibert 2..5 (median 3.5), quadsdk 3..6
                row.update({n: 1.0 for n in TIMING_COLUMNS})
                rows.append(complete_row(row))
    return rows


def test_report_has_the_worlds_section_only_with_world_rows(tmp_path) -> None:
    path = tmp_path / "trials.csv"
    write_csv(path, _rows(("flat", "qs_step_20", "qs_gap_40")))
    text = report.render(read_csv(path))
    assert SECTION in text
    section = text.split(SECTION)[1].split("\n## ")[0]
    step = WORLDS["qs_step_20"].summary
    assert "| world | geometry | raibert | quadsdk |" in section
    assert f"| qs_step_20 | {step} | 4/4, 3.50 m | 3/4, 4.50 m |" in section
    assert "| qs_gap_40 |" in section and "| flat |" not in section
    assert section.index("qs_step_20") < section.index("qs_gap_40")  # registry order

    write_csv(path, _rows(("flat", "rough")))
    assert SECTION not in report.render(read_csv(path))


def test_raibert_walks_onto_the_10_cm_step(tmp_path) -> None:
    """4 s of the real stack at 1 m/s: the front feet end on top of the step at x = 3 m."""
    seen: dict = {}
    spec = TrialSpec(planner="raibert", terrain="qs_step_10", duration=4.0, vx=1.0, seed=0)
    row = run_trial(spec, setup=lambda ctx: seen.setdefault("world", ctx.world))
    assert row["outcome"] == "success", row
    feet = seen["world"].state().foot_pos
    front = feet[:2]  # FL, FR
    assert np.all(front[:, 0] > FEATURE_X + 0.02)
    assert np.all(front[:, 2] > 0.1), feet  # foot-sphere centres above the 10 cm top
