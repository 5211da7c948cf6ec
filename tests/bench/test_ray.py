"""The Ray executor on a local Ray instance gives the same rows as the local executor."""

from __future__ import annotations

import csv

import pytest
import ray  # a dev dependency: missing, this test fails (it does not skip)

from bench.grid import GridConfig
from bench.runner import RunConfig, run_grid
from bench.schema import TIMING_COLUMNS

GRID = GridConfig(
    planners=("raibert",), terrains=("flat",), difficulties=(0.5,), seeds=3, duration=0.5
)
HOOK = "exit@seed=1"


def _rows(path):
    with open(path, newline="") as f:
        skip = {*TIMING_COLUMNS, "error"}  # a crash is worded by each executor
        return [{k: v for k, v in r.items() if k not in skip} for r in csv.DictReader(f)]


@pytest.fixture
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_executor_matches_local(local_ray, tmp_path):
    # a generous trial timeout: a fresh Ray worker imports the whole stack before its first
    # trial, which on a loaded 2-core machine once took longer than the default 65 s
    common = {"workers": 2, "progress": False, "test_hook": HOOK, "trial_timeout": 600.0}
    on_ray = run_grid(GRID, RunConfig(out=tmp_path / "ray", executor="ray", **common))
    local = run_grid(GRID, RunConfig(out=tmp_path / "local", **common))
    a, b = _rows(on_ray.csv), _rows(local.csv)
    assert a == b and len(a) == 3
    assert [r["outcome"] == "crashed" for r in a] == [False, True, False]
