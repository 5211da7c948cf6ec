"""Trial specification: planner × terrain × difficulty × seed × command × duration (× faults).

A spec is a frozen, validated value; its `trial_id` is a stable function of its fields, so the
same grid always gives the same ids and every planner meets exactly the same trials.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from sim.exceptions import ConfigError
from sim.quadsdk_worlds import WORLDS
from sim.start import stream_rng
from sim.terrain_families import TERRAINS

DEFAULT_ROBOT = "go2"
"""The robot of a trial that names none (and of every result written before `robot`)."""
GAIT_NAMES = ("trot", "walk", "pace", "bound", "stand")
PATH_NAMES = ("square", "circle", "figure8")


@dataclass(frozen=True)
class TrialSpec:
    """One trial. Velocity mode (vx, vy, yaw_rate) unless `path` is given."""

    planner: str = "raibert"
    terrain: str = "flat"
    """Terrain family (sim.terrain_families.TERRAINS), fixed world (sim.quadsdk_worlds.WORLDS)
    or "file" with `terrain_file`."""
    difficulty: float = 0.0
    seed: int = 0
    """Trial seed: terrain and every other random draw derive from it."""
    duration: float = 20.0
    """Simulated time limit [s]."""
    vx: float = 0.5
    vy: float = 0.0
    yaw_rate: float = 0.0
    path: str | None = None
    """Reference path name (controllers.path.PATHS); overrides vx/vy/yaw_rate."""
    path_speed: float = 0.25
    gait: str = "trot"
    terrain_file: str | None = None
    terrain_resolution: float | None = None
    checkpoint: str | None = None
    """Residual-policy checkpoint (planner "residual")."""
    faults: tuple[str, ...] = field(default_factory=tuple)
    robot: str = DEFAULT_ROBOT
    """Robot registry name (sim.robot.ROBOTS)."""

    def validate(self, planners: tuple[str, ...] | None = None) -> TrialSpec:
        """Raise ConfigError (one line, naming the valid values) on bad input."""
        reference = ":" in self.planner  # module:Class or file.py:Class (planners.registry)
        if planners is not None and self.planner not in planners and not reference:
            raise ConfigError(
                f"unknown planner {self.planner!r}; valid planners: {', '.join(planners)}, "
                "or package.module:ClassName, or path/to/file.py:ClassName"
            )
        known = self.terrain in TERRAINS or self.terrain in WORLDS
        if self.terrain_file is None and not known:
            valid = ", ".join([*TERRAINS, *WORLDS])
            raise ConfigError(f"unknown terrain {self.terrain!r}; valid terrains: {valid}")
        if self.terrain_file is not None and not (self.terrain_resolution or 0) > 0:
            raise ConfigError("--terrain-file needs --terrain-resolution > 0 [m]")
        if not (0.0 <= self.difficulty <= 1.0) or not math.isfinite(self.difficulty):
            raise ConfigError(f"difficulty must be in [0, 1], got {self.difficulty}")
        if self.seed < 0:
            raise ConfigError(f"seed must be >= 0, got {self.seed}")
        if not (self.duration > 0) or not math.isfinite(self.duration):
            raise ConfigError(f"duration must be > 0 [s], got {self.duration}")
        if self.path is not None and self.path not in PATH_NAMES:
            raise ConfigError(f"unknown path {self.path!r}; valid paths: {', '.join(PATH_NAMES)}")
        if self.gait not in GAIT_NAMES:
            raise ConfigError(f"unknown gait {self.gait!r}; valid gaits: {', '.join(GAIT_NAMES)}")
        for v, name in ((self.vx, "vx"), (self.vy, "vy"), (self.yaw_rate, "yaw_rate")):
            if not math.isfinite(v) or abs(v) > 2.0:
                raise ConfigError(f"{name} must be finite with |{name}| <= 2, got {v}")
        from sim.faults import FAULTS

        for f in self.faults:
            if f not in FAULTS:
                raise ConfigError(f"unknown fault {f!r}; valid faults: {', '.join(FAULTS)}")
        from sim.robot import ROBOTS

        if self.robot not in ROBOTS:
            raise ConfigError(f"unknown robot {self.robot!r}; valid robots: {', '.join(ROBOTS)}")
        if not (0.0 < self.path_speed <= 1.5):
            raise ConfigError(f"path_speed must be in (0, 1.5] m/s, got {self.path_speed}")
        return self

    @property
    def trial_id(self) -> str:
        """Stable id: terrain, difficulty, seed, command, planner, faults, robot (hashed only
        when it is not go2, so earlier results keep their ids). A planner given by
        reference is named by its class in the id (the hash covers the whole reference)."""
        fields = asdict(self)
        if self.robot == DEFAULT_ROBOT:  # go2 trials keep the ids they had before `robot`
            del fields["robot"]
        key = json.dumps(fields, sort_keys=True, default=list)
        h = hashlib.sha1(key.encode()).hexdigest()[:8]
        cmd = self.path or f"v{self.vx:+.2f}{self.vy:+.2f}w{self.yaw_rate:+.2f}"
        name = self.planner.rsplit(":", 1)[-1]  # a module:Class / file.py:Class reference
        if self.robot != DEFAULT_ROBOT:
            name = f"{name}-{self.robot}"
        return f"{name}-{self.terrain}-d{self.difficulty:.2f}-s{self.seed}-{cmd}-{h}"

    def rng(self, stream: str) -> np.random.Generator:
        """Generator for one named random stream of this trial (same for every planner)."""
        return stream_rng(self.seed, stream)

    def with_planner(self, planner: str) -> TrialSpec:
        return replace(self, planner=planner)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["faults"] = list(self.faults)
        return d
