"""The seed protocol: which terrain / trial seeds serve which purpose.

A trial seed draws the terrain (sim.terrain_families), the command and the faults, so a
seed seen during training or checkpoint selection is not a held-out measurement. The
ranges are half-open ``[start, stop)`` and disjoint:

- ``REFERENCE`` 0-99: development and the committed grids (results/reference uses 0-9,
  results/faults 0-5).
- ``VALIDATION`` 500-599: choosing between checkpoints (and their hyperparameters).
- ``HELD_OUT`` 1000-1999: the held-out measurement (results/heldout uses 1000-1009); never
  used to train, select or tune.
- ``TRAINING`` 100000 and up: the terrain seeds the training curriculum draws
  (policies.env.Curriculum, uniformly in ``[seed_low, seed_high)``, 100000 to 2**31 - 1
  by default).

Seeds in none of them are "unassigned". The RNG seed of a training run
(``policies.train --seed``, PPO's and DAgger's generators) is another namespace: it is not
a trial seed and draws no terrain directly.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim.exceptions import ConfigError


@dataclass(frozen=True)
class SeedRange:
    """Seeds ``start <= seed < stop`` reserved for one purpose."""

    name: str
    start: int
    """First seed (inclusive)."""
    stop: int
    """End (exclusive)."""

    def __contains__(self, seed: object) -> bool:
        return isinstance(seed, int) and self.start <= seed < self.stop

    def overlaps(self, start: int, stop: int) -> bool:
        """Whether ``[start, stop)`` shares a seed with this range."""
        return start < self.stop and self.start < stop

    def as_list(self) -> list[int]:
        """``[start, stop)`` as JSON-ready numbers."""
        return [self.start, self.stop]


REFERENCE = SeedRange("reference", 0, 100)
VALIDATION = SeedRange("validation", 500, 600)
HELD_OUT = SeedRange("held_out", 1000, 2000)
TRAINING = SeedRange("training", 100_000, 2**31 - 1)
RANGES: tuple[SeedRange, ...] = (REFERENCE, VALIDATION, HELD_OUT, TRAINING)
UNASSIGNED = "unassigned"


def purpose_of(seed: int) -> str:
    """The name of the range holding ``seed`` ("reference", "validation", "held_out",
    "training"), or "unassigned"."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"a seed is an integer >= 0, got {seed!r}")
    for r in RANGES:
        if seed in r:
            return r.name
    return UNASSIGNED


def check_training_seeds(start: int, stop: int) -> None:
    """Raise ConfigError unless training terrain seeds ``[start, stop)`` lie in TRAINING
    (so never in the reference, validation or held-out seeds)."""
    if not (TRAINING.start <= start < stop <= TRAINING.stop):
        hit = [r.name for r in RANGES if r is not TRAINING and r.overlaps(start, stop)]
        why = f"; it overlaps the {', '.join(hit)} seeds" if hit else ""
        raise ConfigError(
            f"training terrain seeds [{start}, {stop}) must lie in "
            f"[{TRAINING.start}, {TRAINING.stop}) (sim.seeds.TRAINING){why}"
        )


__all__ = [
    "HELD_OUT",
    "RANGES",
    "REFERENCE",
    "TRAINING",
    "UNASSIGNED",
    "VALIDATION",
    "SeedRange",
    "check_training_seeds",
    "purpose_of",
]
