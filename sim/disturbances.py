"""Difficulty-graded disturbances of a terrain family.

Flat ground is the benchmark's control family: nothing on it is hard for a footstep planner
unless the robot is disturbed, so the flat family's difficulty grades a train of pushes on
the base (the way push-recovery benchmarks grade a flat course). Every other family has no
disturbance; its difficulty lives in its heightfield (sim.terrain_families).

A train is drawn from the trial's generator for the stream "disturbances"
(:meth:`bench.spec.TrialSpec.rng`), so every planner meets the same pushes at the same times.
The pushes are :class:`sim.faults.Push` events applied by the trial's fault injector, but they
are not faults: the fault columns of a trial row do not count them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.exceptions import ConfigError
from sim.faults import Push


@dataclass(frozen=True)
class PushTrain:
    """Pushes of impulse ``d * max_impulse`` every ``period`` seconds from ``first`` on, each
    ``duration`` long, in a seeded horizontal direction ``lateral`` +- ``spread`` off the
    course's side (left or right drawn per push)."""

    max_impulse: float = 30.0
    """Impulse of each push at difficulty 1 [N s] (F x duration)."""
    duration: float = 0.1
    """[s]."""
    first: float = 2.0
    """Time of the first push [s]."""
    period: float = 2.0
    """Time between two pushes [s]."""
    jitter: float = 0.5
    """Each push time is shifted by U(0, jitter) [s]."""
    spread_deg: float = 45.0
    """Half-width of the cone of push directions around the course's left / right [deg]."""

    def __post_init__(self) -> None:
        if not (self.max_impulse >= 0.0 and self.duration > 0.0 and self.period > self.duration):
            raise ConfigError("PushTrain needs max_impulse >= 0, duration > 0, period > duration")
        if not (self.first >= 0.0 and 0.0 <= self.jitter < self.period - self.duration):
            raise ConfigError("PushTrain needs first >= 0 and 0 <= jitter < period - duration")

    def draw(
        self, difficulty: float, rng: np.random.Generator, duration: float
    ) -> tuple[Push, ...]:
        """The pushes of a trial of ``duration`` seconds at ``difficulty`` (none at 0)."""
        force = difficulty * self.max_impulse / self.duration
        n = max(0, math.ceil((duration - self.first) / self.period))
        times = self.first + self.period * np.arange(n) + rng.uniform(0.0, self.jitter, n)
        side = np.where(rng.random(n) < 0.5, 0.5 * math.pi, -0.5 * math.pi)
        heading = side + np.radians(self.spread_deg) * rng.uniform(-1.0, 1.0, n)
        if force <= 0.0:
            return ()
        return tuple(
            Push(
                f"push{k + 1}",
                (force * math.cos(h), force * math.sin(h), 0.0),
                float(t),
                self.duration,
            )
            for k, (t, h) in enumerate(zip(times, heading, strict=True))
            if t < duration
        )


Disturbance = Callable[[float, np.random.Generator, float], tuple[Push, ...]]

FLAT_PUSHES = PushTrain()
"""The push train of the flat family."""

DISTURBANCES: dict[str, Disturbance] = {"flat": FLAT_PUSHES.draw}
"""Terrain family -> its difficulty-graded disturbance (families not listed have none)."""


def disturbances_for(
    terrain: str, difficulty: float, rng_for: Callable[[str], np.random.Generator], duration: float
) -> tuple[Push, ...]:
    """The disturbance events of a trial on ``terrain`` (empty for a family without one)."""
    draw = DISTURBANCES.get(terrain)
    return () if draw is None else draw(difficulty, rng_for("disturbances"), duration)


__all__ = ["DISTURBANCES", "FLAT_PUSHES", "PushTrain", "disturbances_for"]
