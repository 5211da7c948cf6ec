"""Fixtures of the tests/sim tests."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import pytest

import episode.loop as loop
from bench.schema import TIMING_COLUMNS
from bench.spec import TrialSpec
from bench.trial import run_trial
from planners.base import PlanContext


@pytest.fixture
def plan_contexts(monkeypatch) -> Callable[[TrialSpec], list[PlanContext]]:
    """A function running a trial of a spec and returning every PlanContext its loop built
    (one per planner call), for replaying real planner inputs."""

    def run(spec: TrialSpec) -> list[PlanContext]:
        caps: list[PlanContext] = []
        orig = loop.Episode.context

        def keep(self: loop.Episode) -> PlanContext:
            ctx = orig(self)
            caps.append(ctx)
            return ctx

        monkeypatch.setattr(loop.Episode, "context", keep)
        try:
            run_trial(spec)
        finally:
            monkeypatch.setattr(loop.Episode, "context", orig)
        return caps

    return run


def _assert_same_rows(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert a.keys() == b.keys()
    for key, x in a.items():
        if key in TIMING_COLUMNS:
            continue
        y = b[key]
        assert x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)), key


@pytest.fixture
def same_rows() -> Callable[[dict[str, Any], dict[str, Any]], None]:
    """Asserts that two trial rows agree in every non-timing column (NaN equal to NaN)."""
    return _assert_same_rows
