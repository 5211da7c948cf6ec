"""Fixtures of the tests/sim tests."""

from __future__ import annotations

from collections.abc import Callable

import pytest

import episode.loop as loop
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
