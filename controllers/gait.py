"""Periodic gait schedules: phase per leg, contact state, and the contact table over a horizon.

A gait is a period T, a duty factor (stance fraction) and a phase offset per leg. Leg i is in
stance while its phase ((t / T + offset_i) mod 1) is below the duty factor.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from controllers.exceptions import ConfigError


@dataclass(frozen=True)
class Gait:
    """A periodic gait. Offsets are in canonical leg order FL, FR, RL, RR."""

    name: str
    period: float
    """Gait cycle duration [s]."""
    duty: float
    """Stance fraction of the cycle, in (0, 1]."""
    offsets: tuple[float, float, float, float]
    """Phase offset of each leg, in cycles."""

    def __post_init__(self) -> None:
        if not (0.0 < self.duty <= 1.0) or self.period <= 0.0:
            raise ConfigError(f"gait {self.name!r}: need period > 0 and duty in (0, 1]")

    @property
    def stance_time(self) -> float:
        """Stance duration [s]."""
        return self.duty * self.period

    @property
    def swing_time(self) -> float:
        """Swing duration [s]."""
        return (1.0 - self.duty) * self.period

    @cached_property
    def _offsets(self) -> np.ndarray:
        """The offsets as an array (read-only; built once, phase() runs every tick)."""
        a = np.asarray(self.offsets, dtype=float)
        a.flags.writeable = False
        return a

    def phase(self, t: float) -> np.ndarray:
        """Phase of each leg in [0, 1): stance on [0, duty), swing on [duty, 1)."""
        return np.mod(t / self.period + self._offsets, 1.0)

    def swing_progress_of(self, ph: np.ndarray) -> np.ndarray:
        """`swing_progress` from a phase already computed (`phase(t)`)."""
        if self.duty >= 1.0:
            return np.zeros(4)
        return np.where(ph >= self.duty, (ph - self.duty) / (1.0 - self.duty), 0.0)

    def contact(self, t: float) -> np.ndarray:
        """Scheduled contact of each leg (4,) bool."""
        return self.phase(t) < self.duty

    def swing_progress(self, t: float) -> np.ndarray:
        """Fraction of the swing done per leg, in [0, 1); 0 for stance legs."""
        return self.swing_progress_of(self.phase(t))

    def stance_progress(self, t: float) -> np.ndarray:
        """Fraction of the stance done per leg, in [0, 1); 0 for swing legs."""
        ph = self.phase(t)
        return np.where(ph < self.duty, ph / self.duty, 0.0)

    def time_to_touchdown(self, t: float) -> np.ndarray:
        """Time until each leg's NEXT touchdown [s] (for a stance leg: after its next swing)."""
        ph = self.phase(t)
        return (1.0 - ph) * self.period

    def table(self, t: float, horizon: int, dt: float) -> np.ndarray:
        """Contact table (horizon, 4) bool at times t + k dt, k = 0..horizon-1."""
        times = t + dt * np.arange(horizon)
        ph = np.mod(times[:, None] / self.period + np.asarray(self.offsets)[None, :], 1.0)
        return ph < self.duty


GAITS: dict[str, Gait] = {
    "stand": Gait("stand", period=0.3, duty=1.0, offsets=(0.0, 0.0, 0.0, 0.0)),
    "trot": Gait("trot", period=0.3, duty=0.5, offsets=(0.0, 0.5, 0.5, 0.0)),
    "walk": Gait("walk", period=0.6, duty=0.75, offsets=(0.0, 0.5, 0.25, 0.75)),
    "pace": Gait("pace", period=0.3, duty=0.5, offsets=(0.0, 0.5, 0.0, 0.5)),
    "bound": Gait("bound", period=0.3, duty=0.5, offsets=(0.0, 0.0, 0.5, 0.5)),
}


def make_gait(name: str) -> Gait:
    """Gait by registry name."""
    try:
        return GAITS[name]
    except KeyError:
        raise ConfigError(f"unknown gait {name!r}; valid gaits: {', '.join(GAITS)}") from None
