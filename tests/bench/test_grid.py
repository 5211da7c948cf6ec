"""Tests of bench.grid: pairing by seed, order, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from bench.grid import GridConfig, available_planners, build_grid
from sim.exceptions import ConfigError


def test_every_planner_meets_the_same_trials_in_grid_order():
    cfg = GridConfig(terrains=("flat", "rough"), difficulties=(0.0, 0.5), seeds=3, first_seed=7)
    specs = build_grid(cfg)
    planners = available_planners()
    assert len(specs) == 2 * 2 * 3 * len(planners)
    by_planner = {
        p: [(s.terrain, s.difficulty, s.seed, s.vx) for s in specs if s.planner == p]
        for p in planners
    }
    first = by_planner[planners[0]]
    assert all(v == first for v in by_planner.values())
    assert {s.seed for s in specs} == {7, 8, 9}
    assert [s.planner for s in specs[: len(planners)]] == list(planners)  # planner innermost
    assert len({s.trial_id for s in specs}) == len(specs)
    assert build_grid(cfg) == specs


def test_several_speeds_replicate_every_trial_paired_by_speed():
    """bench.compare --vx 0.49,0.5,0.51: each terrain seed at each speed, every planner on
    each; the trials of one speed are the one-speed grid's."""
    from bench import compare

    argv = ["--terrain", "gaps", "--difficulties", "0.75", "--seeds", "2", "--first-seed", "510"]
    grid = compare.grid_from_args(compare.parser().parse_args([*argv, "--vx", "0.49,0.5,0.51"]))
    specs = build_grid(grid.resolved())
    assert grid.commands == ((0.49, 0.0, 0.0), (0.5, 0.0, 0.0), (0.51, 0.0, 0.0))
    assert len(specs) == 2 * 3 * len(available_planners())
    assert len({s.trial_id for s in specs}) == len(specs)
    one = build_grid(compare.grid_from_args(compare.parser().parse_args(argv)).resolved())
    assert [s for s in specs if s.vx == 0.5] == one  # the default speed's trials, unchanged


def test_user_terrain_file_and_carried_fields(tmp_path):
    path = tmp_path / "hf.npy"
    np.save(path, np.zeros((50, 60)))
    cfg = GridConfig(
        planners=("raibert",),
        terrain_file=str(path),
        terrain_resolution=0.04,
        seeds=2,
        difficulties=(0.0,),
        faults=("calf_loss",),
    )
    specs = build_grid(cfg)
    assert [s.terrain for s in specs] == ["file", "file"]
    assert specs[0].terrain_file == str(path.resolve()) and specs[0].faults == ("calf_loss",)


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"terrains": ("moon",)}, "valid terrains: all, flat"),
        ({"planners": ("nope",)}, "valid planners: raibert"),
        ({"difficulties": (1.5,)}, r"\[0, 1\]"),
        ({"difficulties": (-0.1,)}, r"\[0, 1\]"),
        ({"seeds": 0}, "--seeds"),
        ({"first_seed": -1}, "--first-seed"),
        ({"duration": 0.0}, "--duration"),
        ({"duration": float("nan")}, "--duration"),
        ({"terrain_file": "/no/such.npy", "terrain_resolution": 0.04}, "no such file"),
        ({"path": "zigzag"}, "valid paths"),
        ({"difficulties": (0.5, 0.5)}, "twice"),
        ({"commands": ((0.5, 0.0, 0.0), (0.5, 0.0, 0.0))}, "twice"),
    ],
)
def test_bad_input_names_the_valid_choices(kw, message):
    with pytest.raises(ConfigError, match=message):
        build_grid(GridConfig(**kw))


def test_the_default_grid_runs_the_shipped_residual_and_residual_stays_nameable():
    """A grid without --planners runs the baselines and residual_100hz (the residual as
    shipped, planners.registry.DEFAULT_PLANNERS); ``residual`` (the same checkpoint at its
    training period) resolves by name and takes a checkpoint, as the committed grids that
    name it need."""
    from planners.registry import DEFAULT_LEARNED, LEARNED_PLANNERS, VARIANTS, planner_names

    assert available_planners() == ("raibert", "quadsdk", "residual_100hz")
    assert DEFAULT_LEARNED == "residual_100hz"
    assert "residual_100hz" in VARIANTS and set(LEARNED_PLANNERS) == {"residual", "residual_100hz"}
    assert {"residual", "residual_100hz"} <= set(planner_names())
    assert GridConfig().resolved().planners == available_planners()
    grid = GridConfig(
        planners=("residual", "quadsdk"), terrains=("flat",), difficulties=(0.0,), seeds=1
    )
    specs = build_grid(grid.resolved())
    assert [s.planner for s in specs] == ["residual", "quadsdk"]
