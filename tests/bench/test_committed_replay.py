"""The committed reference results replay exactly on the pinned versions (constraints.txt).

Three trials of results/reference/trials.csv, the shortest simulated one of each planner
(raibert, quadsdk, residual_100hz), are re-simulated with the manifest's metrics
configuration; every non-timing column must come back identical. A version drift (e.g.
MuJoCo 4.1.0 instead of the 4.0.1 the results were made with) fails here first, with the
package named.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.manifest import read_manifest, version_mismatches
from bench.replay import differences, replay
from bench.schema import NOT_SIMULATED, read_csv
from planners.registry import LEARNED_PLANNERS

REFERENCE = Path(__file__).resolve().parents[2] / "results" / "reference"


def _picks() -> list[str]:
    df = read_csv(REFERENCE / "trials.csv")
    df = df[~df.outcome.isin(NOT_SIMULATED)].sort_values(["duration_s", "trial_id"])
    return [str(g.trial_id.iloc[0]) for _, g in df.groupby("planner", sort=True)]


def test_the_running_versions_are_the_manifest_s():
    manifest = read_manifest(REFERENCE)
    assert manifest is not None
    assert version_mismatches(manifest) == []


@pytest.mark.parametrize("trial_id", _picks())
def test_committed_trial_replays_to_its_row(trial_id):
    recorded, replayed = replay(REFERENCE, trial_id)
    tol = 1e-6 if recorded["planner"] in LEARNED_PLANNERS else 0.0
    assert differences(recorded, replayed, tol) == []


def test_a_committed_residual_trial_at_its_training_period_replays_to_its_row():
    """The shortest simulated validation trial of ``residual`` (the shipped checkpoint asked
    once per its 0.05 s training period, named by the committed grids that ran it)."""
    validation = REFERENCE.parent / "validation_075"
    df = read_csv(validation / "trials.csv")
    df = df[~df.outcome.isin(NOT_SIMULATED) & (df.planner == "residual")]
    df = df.sort_values(["duration_s", "trial_id"])
    recorded, replayed = replay(validation, str(df.trial_id.iloc[0]))
    assert recorded["planner"] == "residual"
    assert differences(recorded, replayed, 1e-6) == []
