"""The trial grid: planner × terrain × difficulty × seed × command (× faults).

Order is terrain, difficulty, seed, command, then planner innermost, so every planner meets
exactly the same terrains and commands (paired by seed) and the pairs sit side by side. The
grid order is the row order of the final trials.csv.

Terrain names are families (sim.terrain_families.TERRAINS), Quad-SDK's fixed worlds
(sim.quadsdk_worlds.WORLDS) or a group (TERRAIN_GROUPS: ``all``, the seven families;
``quadsdk_worlds``, every world). A world is one fixed terrain, so it gets one difficulty,
0.0, whatever `difficulties` says (its trial ids read d0.00): repeating it once per
difficulty would run the same trial under several names.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from bench.spec import DEFAULT_ROBOT, GAIT_NAMES, PATH_NAMES, TrialSpec
from sim.exceptions import ConfigError
from sim.quadsdk_worlds import WORLD_GROUP, WORLDS
from sim.terrain_families import TERRAINS

DEFAULT_DIFFICULTIES: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
DEFAULT_SEEDS = 10
DEFAULT_DURATION = 20.0
"""[s]."""
TERRAIN_GROUPS: dict[str, tuple[str, ...]] = {"all": tuple(TERRAINS), WORLD_GROUP: tuple(WORLDS)}
"""Names that stand for several terrains (``all``: the seven procedural families only)."""
WORLD_DIFFICULTY = 0.0
"""The one difficulty of a fixed world's trials."""


def terrain_names() -> tuple[str, ...]:
    """Every valid --terrain name: all, the families, quadsdk_worlds, the worlds."""
    return ("all", *TERRAINS, WORLD_GROUP, *WORLDS)


def expand_terrains(names: tuple[str, ...]) -> tuple[str, ...]:
    """`names` with each group replaced by its members, in order (a name given twice stays
    twice: build_grid then refuses the repeated trials).

    Raises:
        ConfigError: an unknown name (the message lists the valid ones).
    """
    out: list[str] = []
    for name in names:
        if name in TERRAIN_GROUPS:
            out.extend(TERRAIN_GROUPS[name])
        elif name in TERRAINS or name in WORLDS:
            out.append(name)
        else:
            raise ConfigError(
                f"unknown terrain {name!r}; valid terrains: {', '.join(terrain_names())}"
            )
    return tuple(out)


def terrain_difficulties(terrain: str, difficulties: tuple[float, ...]) -> tuple[float, ...]:
    """The difficulties a grid runs `terrain` at: (WORLD_DIFFICULTY,) for a fixed world."""
    return (WORLD_DIFFICULTY,) if terrain in WORLDS else difficulties


def available_planners() -> tuple[str, ...]:
    """A grid's planners when it names none (planners.registry.DEFAULT_PLANNERS; import
    deferred: planners pull in the stack)."""
    from planners.registry import DEFAULT_PLANNERS

    return DEFAULT_PLANNERS


@dataclass(frozen=True)
class GridConfig:
    """Everything that defines the set of trials (and nothing that only says how to run it)."""

    planners: tuple[str, ...] = ()
    """Planner names (built-in, plugin, module:Class or file.py:Class); empty = the default
    set (planners.registry.DEFAULT_PLANNERS)."""
    terrains: tuple[str, ...] = ("rough",)
    """Terrain families, worlds or groups (TERRAIN_GROUPS; resolved() expands them);
    ("file",) with `terrain_file`."""
    difficulties: tuple[float, ...] = DEFAULT_DIFFICULTIES
    """Difficulties in [0, 1]; ignored (collapsed to 0) with `terrain_file`, and for the
    fixed worlds (WORLD_DIFFICULTY; resolved() records (0.0,) for a grid of worlds only)."""
    seeds: int = DEFAULT_SEEDS
    """How many seeds per (terrain, difficulty)."""
    first_seed: int = 0
    """Seeds are first_seed, first_seed + 1, ..."""
    duration: float = DEFAULT_DURATION
    """Simulated time per trial [s]."""
    commands: tuple[tuple[float, float, float], ...] = ((0.5, 0.0, 0.0),)
    """Velocity commands (vx [m/s], vy [m/s], yaw rate [rad/s]); ignored with `path`."""
    path: str | None = None
    """Reference path (bench.spec.PATH_NAMES) instead of velocity commands."""
    path_speed: float = 0.25
    """[m/s]."""
    gait: str = "trot"
    terrain_file: str | None = None
    """A user heightfield (.npy) to run instead of the families."""
    terrain_resolution: float | None = None
    """Its vertex spacing [m]."""
    checkpoint: str | None = None
    """Residual-policy checkpoint, carried into every TrialSpec."""
    faults: tuple[str, ...] = field(default_factory=tuple)
    """Fault names, carried into every TrialSpec."""
    robot: str = DEFAULT_ROBOT
    """Robot registry name (sim.robot.ROBOTS), carried into every TrialSpec."""

    def resolved(self) -> GridConfig:
        """Validated copy with the planner list filled in and paths made absolute."""
        from planners.registry import planner_factory

        known = available_planners()
        planners = self.planners or known
        for p in planners:
            if p not in known:
                planner_factory(p)  # a plugin or a reference that loads, else ConfigError
        if len(set(planners)) != len(planners):
            raise ConfigError(f"planners listed twice: {', '.join(planners)}")
        terrains = self.terrains
        terrain_file = self.terrain_file
        if terrain_file is not None:
            if not Path(terrain_file).is_file():
                raise ConfigError(f"--terrain-file {terrain_file}: no such file")
            if not (self.terrain_resolution or 0) > 0:
                raise ConfigError("--terrain-file needs --terrain-resolution > 0 [m]")
            terrain_file = str(Path(terrain_file).resolve())
            terrains = ("file",)
            # a user heightfield has no difficulty: one trial per seed, not one per difficulty
            difficulties: tuple[float, ...] = (0.0,)
        else:
            difficulties = tuple(float(d) for d in self.difficulties)
            if not terrains:
                raise ConfigError(f"no terrain given; valid terrains: {', '.join(terrain_names())}")
            terrains = expand_terrains(terrains)
            if all(t in WORLDS for t in terrains):  # no difficulty axis: the manifest says so
                difficulties = (WORLD_DIFFICULTY,)
        if not self.difficulties:
            raise ConfigError("no difficulty given; difficulties are numbers in [0, 1]")
        for d in self.difficulties:
            if not (math.isfinite(d) and 0.0 <= d <= 1.0):
                raise ConfigError(f"difficulty must be in [0, 1], got {d}")
        if self.seeds <= 0:
            raise ConfigError(f"--seeds must be a positive count, got {self.seeds}")
        if self.first_seed < 0:
            raise ConfigError(f"--first-seed must be >= 0, got {self.first_seed}")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ConfigError(f"--duration must be > 0 [s], got {self.duration}")
        if self.path is not None and self.path not in PATH_NAMES:
            raise ConfigError(f"unknown path {self.path!r}; valid paths: {', '.join(PATH_NAMES)}")
        if self.gait not in GAIT_NAMES:
            raise ConfigError(f"unknown gait {self.gait!r}; valid gaits: {', '.join(GAIT_NAMES)}")
        if not self.commands and self.path is None:
            raise ConfigError("no velocity command given")
        if len(set(map(tuple, self.commands))) != len(self.commands):
            raise ConfigError(f"a velocity command is given twice: {list(self.commands)}")
        checkpoint = self.checkpoint
        if checkpoint is not None:
            if not Path(checkpoint).exists():
                raise ConfigError(f"--checkpoint {checkpoint}: no such file")
            checkpoint = str(Path(checkpoint).resolve())
        cfg = GridConfig(
            planners=tuple(planners),
            terrains=tuple(terrains),
            difficulties=difficulties,
            seeds=int(self.seeds),
            first_seed=int(self.first_seed),
            duration=float(self.duration),
            commands=tuple(tuple(float(v) for v in c) for c in self.commands),  # type: ignore[misc]
            path=self.path,
            path_speed=float(self.path_speed),
            gait=self.gait,
            terrain_file=terrain_file,
            terrain_resolution=(
                float(self.terrain_resolution) if self.terrain_resolution is not None else None
            ),
            checkpoint=checkpoint,
            faults=tuple(self.faults),
            robot=self.robot,
        )
        for spec in cfg._specs():
            spec.validate(cfg.planners)
        return cfg

    @property
    def seed_values(self) -> tuple[int, ...]:
        return tuple(range(self.first_seed, self.first_seed + self.seeds))

    def _specs(self) -> list[TrialSpec]:
        commands = self.commands if self.path is None else ((0.0, 0.0, 0.0),)
        out = []
        for terrain in self.terrains:
            for difficulty in terrain_difficulties(terrain, self.difficulties):
                for seed in self.seed_values:
                    for vx, vy, wz in commands:
                        for planner in self.planners:
                            out.append(
                                TrialSpec(
                                    planner=planner,
                                    terrain=terrain,
                                    difficulty=difficulty,
                                    seed=seed,
                                    duration=self.duration,
                                    vx=vx,
                                    vy=vy,
                                    yaw_rate=wz,
                                    path=self.path,
                                    path_speed=self.path_speed,
                                    gait=self.gait,
                                    terrain_file=self.terrain_file,
                                    terrain_resolution=self.terrain_resolution,
                                    checkpoint=self.checkpoint,
                                    faults=self.faults,
                                    robot=self.robot,
                                )
                            )
        return out

    def to_dict(self) -> dict:
        d = asdict(self)
        d["commands"] = [list(c) for c in self.commands]
        for k in ("planners", "terrains", "difficulties", "faults"):
            d[k] = list(d[k])
        if self.robot == DEFAULT_ROBOT:  # go2 grids keep their config key (--resume)
            del d["robot"]
        return d


def build_grid(cfg: GridConfig) -> list[TrialSpec]:
    """Every trial of `cfg` in grid order (validated; raises ConfigError on bad input)."""
    specs = cfg.resolved()._specs()
    ids = [s.trial_id for s in specs]
    if len(set(ids)) != len(ids):
        raise ConfigError("the grid holds the same trial twice (repeated difficulty or command?)")
    return specs


__all__ = [
    "DEFAULT_DIFFICULTIES",
    "TERRAIN_GROUPS",
    "WORLD_DIFFICULTY",
    "GridConfig",
    "available_planners",
    "build_grid",
    "expand_terrains",
    "terrain_difficulties",
    "terrain_names",
]
