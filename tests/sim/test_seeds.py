"""The seed protocol (sim.seeds): disjoint ranges, purpose_of, and training draws only
training seeds."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from policies.env import Curriculum, EnvConfig
from policies.train import seed_ranges
from sim import seeds
from sim.exceptions import ConfigError

REPO = Path(__file__).resolve().parents[2]


def test_ranges_are_disjoint_and_non_empty():
    for r in seeds.RANGES:
        assert 0 <= r.start < r.stop
    for a, b in itertools.combinations(seeds.RANGES, 2):
        assert a.overlaps(a.start, a.stop)  # the check can say yes
        assert not a.overlaps(b.start, b.stop), (a, b)
        assert a.stop <= b.start or b.stop <= a.start


@pytest.mark.parametrize(
    "seed, purpose",
    [
        (0, "reference"),
        (9, "reference"),
        (99, "reference"),
        (100, "unassigned"),
        (499, "unassigned"),
        (500, "validation"),
        (599, "validation"),
        (600, "unassigned"),
        (1000, "held_out"),
        (1009, "held_out"),
        (1999, "held_out"),
        (2000, "unassigned"),
        (99_999, "unassigned"),
        (100_000, "training"),
        (2**31 - 2, "training"),
        (2**31 - 1, "unassigned"),
    ],
)
def test_purpose_of(seed, purpose):
    assert seeds.purpose_of(seed) == purpose


def test_purpose_of_refuses_what_is_not_a_seed():
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ConfigError):
            seeds.purpose_of(bad)


@pytest.mark.parametrize(
    "grid, purpose", [("reference", "reference"), ("faults", "reference"), ("heldout", "held_out")]
)
def test_the_committed_grids_use_their_ranges(grid, purpose):
    manifest = json.loads((REPO / "results" / grid / "manifest.json").read_text())
    assert manifest["seeds"] and {seeds.purpose_of(s) for s in manifest["seeds"]} == {purpose}


def test_training_draws_only_training_seeds():
    cur = EnvConfig().curriculum  # what policies.train trains on
    assert (cur.seed_low, cur.seed_high) == (seeds.TRAINING.start, seeds.TRAINING.stop)
    rng = np.random.default_rng(0)
    drawn = [cur.draw(p, rng)[2] for p in np.linspace(0.0, 1.0, 500)]
    assert {seeds.purpose_of(s) for s in drawn} == {"training"}


@pytest.mark.parametrize("low, high", [(0, 10), (1500, 200_000), (500, 600), (99_999, 200_000)])
def test_training_seeds_in_another_range_are_refused(low, high):
    with pytest.raises(ConfigError, match="sim.seeds.TRAINING"):
        seeds.check_training_seeds(low, high)
    with pytest.raises(ConfigError):
        Curriculum(seed_low=low, seed_high=high)


def test_the_checkpoint_manifest_records_the_ranges():
    r = seed_ranges(EnvConfig(curriculum=Curriculum(seed_low=200_000, seed_high=300_000)))
    assert r["training"] == [200_000, 300_000]
    assert r["validation"] == [500, 600] and r["held_out"] == [1000, 2000]
    assert r["reference"] == [0, 100]
