"""Configuration of the residual policy's training environment (policies.env): reward
weights, terminations, terrain curriculum, command ranges and the EnvConfig that a
checkpoint's manifest stores (policies.residual rebuilds it from the manifest's JSON)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from episode import COURSE_EDGE, SOLVER_FAILURE_TICKS, Limits
from planners.guards import GuardConfig
from planners.raibert import RaibertConfig
from planners.residual import ActionConfig, ResidualConfig
from policies.features import ObsConfig
from sim.exceptions import ConfigError
from sim.seeds import TRAINING, check_training_seeds
from sim.state import Command
from sim.terrain_families import TERRAINS, TerrainConfig
from sim.world import MAX_TILT, MIN_BASE_CLEARANCE

EVAL_SEED_LIMIT = TRAINING.start
"""Training terrain seeds are >= this; the benchmark evaluates on smaller seeds (sim.seeds)."""


# --------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class RewardConfig:
    """Weights and shaping constants of seed eq. (5)."""

    w_prog: float = 10.0
    """Per metre of COM progress along the goal direction."""
    w_track: float = 1.0
    """Per m/s of planar velocity error (mean over the policy step)."""
    w_stab: float = 0.5
    """Per unit of r_stab."""
    w_res: float = 0.1
    """Per unit of ‖a‖², a the normalised action in [-1, 1]^12."""
    w_coll: float = 1.0
    """Per policy step with e_min < e_coll."""
    w_alive: float = 1.0
    """Per policy step survived."""
    w_foot: float = 3.0
    """Per unit of foothold hazard: the mean over the step's plan ticks of the summed
    hazard (policies.hazard) of the planned footholds of the legs in swing."""
    hazard_falloff: float = 0.06
    """Distance from a hole or edge vertex at which the hazard reaches 0 [m]."""
    hazard_max: float = 3.0
    """Largest hazard of one foothold (deep inside a hole)."""
    e_coll: float = 0.05
    """Foot distance below which the collision penalty applies [m]."""
    stab_scale: float = 0.05
    """Margin [m] that gives r_stab = 1."""
    stab_clip: tuple[float, float] = (-2.0, 1.0)
    """Clip of margin / stab_scale."""


@dataclass(frozen=True)
class TerminationConfig:
    """Failure checks (the fall checks equal bench.trial's)."""

    min_base_clearance: float = MIN_BASE_CLEARANCE
    """Base height above the terrain under it below which the robot has fallen [m]."""
    max_tilt: float = MAX_TILT
    """|roll| or |pitch| beyond which the robot has fallen [rad]."""
    solver_failure_ticks: int = SOLVER_FAILURE_TICKS
    """Consecutive failing WBC ticks that end the episode."""
    min_margin: float = -0.5
    """Support margin below which the episode ends (>= 2 feet in contact) [m]."""
    min_edge: float = 0.03
    """Smallest distance between two feet below which the episode ends [m]."""
    min_area_fraction: float = 0.1
    """Support area below this fraction of the nominal stance ends it (>= 3 feet)."""
    field_edge: float = COURSE_EDGE
    """Closer than this to the field's edge truncates the episode [m] (as bench.trial)."""

    def limits(self) -> Limits:
        """The episode loop's limits: the benchmark's, with no off-course check (a training
        episode has no course to leave: the tracking reward keeps it on the command)."""
        return Limits(
            min_base_clearance=self.min_base_clearance,
            max_tilt=self.max_tilt,
            solver_failure_ticks=self.solver_failure_ticks,
            course_edge=self.field_edge,
            max_cross_track=None,
        )


@dataclass(frozen=True)
class Stage:
    """One curriculum stage: terrain families with weights, and a difficulty range."""

    until: float
    """Training progress (fraction of the total steps) at which the stage ends."""
    families: tuple[str, ...]
    weights: tuple[float, ...]
    difficulty: tuple[float, float]
    """Uniform difficulty range."""


@dataclass(frozen=True)
class Curriculum:
    """Terrain curriculum: the families where the prior fails (stones, gaps) and rough
    ground at easy to medium difficulty first, then every family over the whole range, with
    most weight where footholds matter (stones, gaps)."""

    stages: tuple[Stage, ...] = (
        Stage(0.3, ("rough", "stones", "gaps"), (0.25, 0.25, 0.5), (0.0, 0.6)),
        Stage(
            1.0,
            ("flat", "rough", "slopes", "stairs", "stones", "gaps"),
            (0.05, 0.15, 0.1, 0.15, 0.25, 0.3),
            (0.0, 1.0),
        ),
    )
    seed_low: int = EVAL_SEED_LIMIT
    """Smallest terrain seed drawn (disjoint from the benchmark's evaluation seeds)."""
    seed_high: int = TRAINING.stop
    """Largest terrain seed drawn (exclusive)."""

    def __post_init__(self) -> None:
        if not self.stages:
            raise ConfigError("Curriculum needs at least one stage")
        for s in self.stages:
            bad = [f for f in s.families if f not in TERRAINS]
            if bad or len(s.families) != len(s.weights) or min(s.weights) < 0:
                raise ConfigError(
                    f"curriculum stage {s}: families must be in {', '.join(TERRAINS)} "
                    "with one weight >= 0 each"
                )
            if not 0.0 <= s.difficulty[0] <= s.difficulty[1] <= 1.0:
                raise ConfigError(f"curriculum stage {s}: difficulty range must be in [0, 1]")
        check_training_seeds(self.seed_low, self.seed_high)

    def stage(self, progress: float) -> Stage:
        """Stage at training ``progress`` in [0, 1]."""
        for s in self.stages:
            if progress < s.until:
                return s
        return self.stages[-1]

    def draw(self, progress: float, rng: np.random.Generator) -> tuple[str, float, int]:
        """(family, difficulty, terrain seed) for a new episode."""
        s = self.stage(progress)
        w = np.asarray(s.weights, dtype=float)
        family = s.families[int(rng.choice(len(w), p=w / w.sum()))]
        difficulty = float(rng.uniform(*s.difficulty))
        seed = int(rng.integers(self.seed_low, self.seed_high))
        return family, difficulty, seed


@dataclass(frozen=True)
class CommandConfig:
    """Uniform ranges of the episode's fixed velocity command (heading frame)."""

    vx: tuple[float, float] = (0.2, 0.6)
    """Forward velocity [m/s]."""
    vy: tuple[float, float] = (-0.1, 0.1)
    """Lateral velocity [m/s]."""
    yaw_rate: tuple[float, float] = (-0.15, 0.15)
    """Yaw rate [rad/s]."""

    def draw(self, rng: np.random.Generator) -> Command:
        return Command(
            float(rng.uniform(*self.vx)),
            float(rng.uniform(*self.vy)),
            float(rng.uniform(*self.yaw_rate)),
        )


TRAIN_TERRAIN = TerrainConfig(pad_start=-1.0, pad_end=0.3, length=6.0, trench_spacing=(0.4, 0.9))
"""Training field: the benchmark's families on a shorter field with a short spawn pad, and
trenches 0.4-0.9 m apart instead of 1.0-1.5 m. A foothold only matters near a hole and an
episode ends at the first foot in one, so on the benchmark's spacing most policy steps of a
gaps episode carry no foothold signal (measured: 2 of 120 steps put a Raibert foothold within
3 cm of a hazard gradient at difficulty 0.3)."""


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines the environment (stored in the checkpoint manifest)."""

    obs: ObsConfig = field(
        default_factory=lambda: ObsConfig(cells=True, patch_n=13, patch_res=0.04)
    )
    action: ActionConfig = field(default_factory=lambda: ActionConfig(deadband=0.08))
    """The action box and its dead zone (0.08: 2 cm at the 0.25 m box)."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    curriculum: Curriculum = field(default_factory=Curriculum)
    command: CommandConfig = field(default_factory=CommandConfig)
    prior: RaibertConfig = field(default_factory=RaibertConfig)
    guards: GuardConfig = field(default_factory=lambda: GuardConfig(support=False))
    """Guards on the composed footholds. The support guard (which scales the residual down
    when the COM margin is small) is off: it pulled the teacher's footholds back towards
    Raibert's, into the gaps between stones (teacher through the guards on stones at
    difficulty 0.4: 0/2 with it, 2/2 without)."""
    freeze_after: float = 0.5
    """Swing progress after which a swinging leg's composed foothold is held until its
    touchdown (as planners.quadsdk): the Raibert foothold keeps moving with the velocity,
    and a late move drags the swing foot across a rim. 1.0: never held. The teacher through
    the guards with and without it: stones 0.6-0.8 2/4 and 1/4, gaps 0.6-0.8 4/4 and 3/4."""
    hold_moved_only: bool = True
    """The swing hold keeps only the footholds the residual moved (planners.residual
    SwingHold.moved_only); checkpoints whose manifest lacks the field held every late-swing
    foothold (policies.residual reads them so)."""
    terrain: TerrainConfig = TRAIN_TERRAIN
    gait: str = "trot"
    policy_dt: float = 0.05
    """Policy period [s]: the residual is held this long (a multiple of 5 sim ticks)."""
    episode_time: float = 10.0
    """Simulated time limit of an episode [s]."""
    pushes: bool = False
    """Apply the benchmark's disturbances of the episode's family and difficulty
    (sim.disturbances: the flat family's push train), drawn from the episode's generator.
    Off for the checkpoints so far: residual_v6, trained without, moves safe feet after a
    push (docs/training.md)."""

    def __post_init__(self) -> None:
        if not (self.policy_dt > 0 and self.episode_time > 0):
            raise ConfigError("EnvConfig.policy_dt and episode_time must be > 0")
        if not 0.0 <= self.freeze_after <= 1.0:
            raise ConfigError(f"EnvConfig.freeze_after must be in [0, 1], got {self.freeze_after}")

    def residual(self) -> ResidualConfig:
        """How the residual planner composes the action (planners.residual)."""
        return ResidualConfig(
            action=self.action,
            guards=self.guards,
            freeze_after=self.freeze_after,
            hold_moved_only=self.hold_moved_only,
            policy_dt=self.policy_dt,
        )


__all__ = [
    "EVAL_SEED_LIMIT",
    "TRAIN_TERRAIN",
    "ActionConfig",
    "CommandConfig",
    "Curriculum",
    "EnvConfig",
    "RewardConfig",
    "Stage",
    "TerminationConfig",
]
