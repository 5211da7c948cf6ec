"""Gymnasium environment of the residual footstep policy over the REAL stack.

One episode: a terrain drawn from the curriculum, a World (MuJoCo), the fixed
LocomotionStack (convex MPC + QP WBC) and a trot command, exactly the pieces
``bench.trial.run_trial`` uses. One ``step(action)`` is one policy period (``policy_dt``,
0.05 s = 25 sim ticks): the residual is held while the Raibert prior is recomputed and the
guards are applied every ``PLAN_EVERY`` ticks (100 Hz, as in the benchmark).

Action: a in [-1, 1]^12 (FL FR RL RR, (x, y, z) each), scaled to ±``scale_xy`` in heading x
and y and ±``scale_z`` in z, added to the Raibert footholds (z: terrain height under the
shifted foothold + foot radius + residual z), then through ``planners.guards.SafetyGuards``
(workspace, side and clearance; the support guard is off by default, see
``EnvConfig.guards``); a swinging leg's foothold is held over the second half of its swing
(``EnvConfig.freeze_after``, ``SwingHold``).

Reward (seed eq. 5), per policy step, every term in ``info["reward_terms"]`` (weighted):
    r = w_prog Δx_com·ĝ + w_track (−‖Δx_com/Δt − v_d‖) + w_stab r_stab − w_res ‖a‖²
        − w_coll 1{e_min < e_coll} + w_alive − w_foot r_foot
with r_stab = mean over the step's plan ticks of clip(margin / stab_scale, stab_clip), the
signed COM margin to the support polygon of the feet in contact (samples with fewer than
2 feet in contact are skipped), e_min the smallest planar distance between any two feet.
r_foot (a shaping term added to eq. 5) is the mean over the plan ticks of the summed hazard
(policies.hazard: >= 1 on a hole or step-edge vertex, 0 beyond ``hazard_falloff``) of the
planned footholds of the legs in swing: a dense signal that a foot is about to land in a
gap, where eq. 5 alone waits for the fall.

Terminations: the benchmark's falls (trunk contact, base < 0.10 m above the terrain,
|roll| or |pitch| > 1 rad), ``World.diverged``, 50 failing WBC ticks, and the seed's support
checks where they make sense during a trot (two stance feet are a segment with no area and
one edge, the diagonal): margin < −0.5 m with >= 2 feet in contact; support area below a
fraction of the nominal 4-foot stance area only with >= 3 feet in contact; e_min < 0.03 m
over ALL feet (which contains every support edge, and is the interference the seed means).
Truncation: ``episode_time`` or the field edge (as the benchmark's "course completed").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from controllers.stack import StackConfig
from episode import COURSE_EDGE, ENDINGS, PLAN_EVERY, SOLVER_FAILURE_TICKS, Episode, Limits
from planners.base import FootholdPlan, PlanContext
from planners.guards import GuardConfig
from planners.raibert import RaibertConfig, RaibertPlanner
from planners.residual import ActionConfig, ResidualConfig, ResidualPlanner
from policies.features import OBS_BOUND, ObsConfig, goal_direction, observe
from policies.hazard import hazard_map
from policies.teacher import TeacherPlanner, teacher_action
from sim.exceptions import ConfigError
from sim.geometry import support_geometry
from sim.seeds import TRAINING, check_training_seeds
from sim.state import Command, RobotState
from sim.terrain_families import TERRAINS, TerrainConfig, make_terrain
from sim.world import MAX_TILT, MIN_BASE_CLEARANCE, World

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

    obs: ObsConfig = field(default_factory=ObsConfig)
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
    terrain: TerrainConfig = TRAIN_TERRAIN
    gait: str = "trot"
    policy_dt: float = 0.05
    """Policy period [s]: the residual is held this long (a multiple of 5 sim ticks)."""
    episode_time: float = 10.0
    """Simulated time limit of an episode [s]."""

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
            policy_dt=self.policy_dt,
        )


def observation_space(cfg: ObsConfig) -> gym.spaces.Box:
    """The observation space of ``cfg``."""
    return gym.spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(cfg.size,), dtype=np.float32)


ACTION_SPACE = gym.spaces.Box(-1.0, 1.0, shape=(12,), dtype=np.float32)


# --------------------------------------------------------------------------- shared pieces
def min_foot_distance(feet_xy: np.ndarray) -> float:
    """Smallest planar distance between two of the feet (n, 2) [m]."""
    d = feet_xy[:, None, :] - feet_xy[None, :, :]
    dist = np.hypot(d[..., 0], d[..., 1])
    return float(dist[np.triu_indices(len(feet_xy), 1)].min())


# --------------------------------------------------------------------------- environment
class ResidualFootstepEnv(gym.Env):
    """Residual footstep policy over World + LocomotionStack (see the module docstring).

    A thin driver of episode.Episode (the loop bench.trial runs) with the residual planner
    of planners.residual, whose policy is the action given to ``step``."""

    metadata = {"render_modes": []}

    def __init__(self, cfg: EnvConfig = EnvConfig()) -> None:
        self.cfg = cfg
        self.observation_space = observation_space(cfg.obs)
        self.action_space = ACTION_SPACE
        self._action = np.zeros(12)
        self.planner = ResidualPlanner(
            RaibertPlanner(cfg.prior), lambda ctx, nominal: self._action, cfg.residual()
        )
        self.prior = self.planner.prior
        self.guards = self.planner.guards
        self.hold = self.planner.hold
        self.progress = 0.0
        self._world: World | None = None
        self._teacher: TeacherPlanner | None = None
        self._labels = False

    # -- curriculum ---------------------------------------------------------------------------
    def set_progress(self, progress: float) -> None:
        """Training progress in [0, 1] (selects the curriculum stage of the next resets)."""
        self.progress = float(min(1.0, max(0.0, progress)))

    def set_labels(self, on: bool) -> None:
        """With ``on``, every ``step`` adds the teacher's label of the state it returns
        (``info["teacher_label"]``, ``info["label_mask"]``; policies.guided)."""
        self._labels = bool(on)

    @property
    def state(self) -> RobotState:
        """The current robot state."""
        return self.episode_loop.state

    # -- gym API ------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """New episode. ``options`` may fix "terrain", "difficulty", "terrain_seed" and
        "command" ((vx, vy, yaw_rate) or a Command)."""
        super().reset(seed=seed)
        cfg, opts, rng = self.cfg, options or {}, self.np_random
        family, difficulty, tseed = cfg.curriculum.draw(self.progress, rng)
        family = str(opts.get("terrain", family))
        difficulty = float(opts.get("difficulty", difficulty))
        tseed = int(opts.get("terrain_seed", tseed))
        cmd = cfg.command.draw(rng)
        if "command" in opts:
            c = opts["command"]
            cmd = c if isinstance(c, Command) else Command(*map(float, c))
        self.terrain = make_terrain(family, difficulty, tseed, cfg.terrain)
        self.hazard = hazard_map(self.terrain, cfg.reward.hazard_falloff, cfg.reward.hazard_max)
        self._action = np.zeros(12)
        # the same start, loop and limits as bench.trial's trial of this seed
        ep = self.episode_loop = Episode(
            self.terrain,
            self.planner,
            seed=tseed,
            duration=cfg.episode_time,
            command=cmd,
            stack_cfg=StackConfig(gait=cfg.gait),
            limits=cfg.termination.limits(),
            on_plan=self._on_plan,
        )
        self._world, self.stack, self.command = ep.world, ep.stack, cmd
        self._teacher = None
        dt = ep.world.dt
        self._ticks_per_step = int(round(cfg.policy_dt / dt))
        if self._ticks_per_step < 1 or self._ticks_per_step % PLAN_EVERY:
            raise ConfigError(
                f"policy_dt {cfg.policy_dt} s must be a multiple of {PLAN_EVERY} ticks of {dt} s"
            )
        self._nominal_area = support_geometry(self.stack.hips_body[:, 0:2], np.zeros(2)).area
        self.episode = {
            "terrain": family,
            "difficulty": difficulty,
            "terrain_seed": tseed,
            "command": (cmd.vx, cmd.vy, cmd.yaw_rate),
        }
        return self._observe(), dict(self.episode)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._world is None:
            raise ConfigError("ResidualFootstepEnv.step called before reset")
        cfg, ep = self.cfg, self.episode_loop
        a = np.clip(np.asarray(action, dtype=float).reshape(12), -1.0, 1.0)
        self._action = a
        st = self.state
        goal = goal_direction(st, self.command, cfg.obs.min_goal_speed)
        v_d = self.command.world_velocity(float(st.rpy[2]))[0:2]
        com0 = st.com[0:2].copy()
        t0 = st.t
        self._acc = acc = _StepAccumulator()
        reason = ""
        for _ in range(self._ticks_per_step):
            reason = ep.step()
            if reason:
                break
        st = self.state
        terminated = bool(reason) and reason not in ENDINGS
        truncated = reason in ENDINGS
        rc = cfg.reward
        dt = max(st.t - t0, 1e-9)
        dx = st.com[0:2] - com0
        lo, hi = rc.stab_clip
        stab = acc.stab
        r_stab = float(np.mean(np.clip(np.array(stab) / rc.stab_scale, lo, hi))) if stab else 0.0
        terms = {
            "prog": rc.w_prog * float(dx @ goal),
            "track": -rc.w_track * float(np.linalg.norm(dx / dt - v_d)),
            "stab": rc.w_stab * r_stab,
            "res": -rc.w_res * float(a @ a),
            "coll": -rc.w_coll * float(acc.collided),
            "alive": rc.w_alive * float(not terminated),
            "foot": -rc.w_foot * (float(np.mean(acc.hazard)) if acc.hazard else 0.0),
        }
        terms = {k: (v if math.isfinite(v) else 0.0) for k, v in terms.items()}
        reward = float(sum(terms.values()))
        info: dict[str, Any] = {
            "reward_terms": terms,
            "termination": reason,
            "residual": acc.residual if acc.residual is not None else np.zeros((4, 3)),
            "counters": acc.counters,
            **self.episode,
        }
        if self._labels and not (terminated or truncated):
            info["teacher_label"] = self.teacher_action()
            info["label_mask"] = self.label_mask()
        return self._observe(), reward, terminated, truncated, info

    def teacher_action(self) -> np.ndarray:
        """The teacher's action (12,) at the current state (policies.teacher): Quad-SDK's
        search around the Raibert footholds as a normalised residual. Call once per policy
        step, before ``step`` (the teacher keeps its previous footholds as hysteresis)."""
        if self._world is None:
            raise ConfigError("ResidualFootstepEnv.teacher_action called before reset")
        if self._teacher is None:
            self._teacher = TeacherPlanner(prior=self.cfg.prior)
        ctx, nominal = self._context_nominal()
        footholds = self._teacher.plan(ctx).footholds
        yaw = float(self.state.rpy[2])
        return teacher_action(footholds, nominal, yaw, self.cfg.action).astype(np.float32)

    def label_mask(self) -> np.ndarray:
        """(12,) 1 for the action entries that can still move a foothold, 0 for the legs whose
        foothold the swing hold keeps from now until touchdown (their action is ignored)."""
        ctx, _ = self._context_nominal()
        return np.repeat((~self.hold.late(ctx)).astype(np.float32), 3)

    # -- internals ----------------------------------------------------------------------------
    def _on_plan(self, ctx: PlanContext, plan: FootholdPlan) -> str:
        """Per planner call: the reward's foothold hazard and support terms, the guard
        counters, and the seed's support terminations (checked before the stack steps)."""
        acc = self._acc
        swing = ~np.asarray(ctx.contact, dtype=bool)
        fh = plan.footholds
        acc.hazard.append(float(np.sum(self.hazard(fh[swing, 0], fh[swing, 1]))))
        acc.residual = plan.residual
        for k, v in plan.counters.items():
            if k != "policy_queries":
                acc.counters[k] = acc.counters.get(k, 0) + v
        reason, margin, e_min = self._support_checks(ctx.state)
        if margin is not None:
            acc.stab.append(margin)
        acc.collided |= e_min < self.cfg.reward.e_coll
        return reason

    def _context_nominal(self) -> tuple[PlanContext, np.ndarray]:
        cache = getattr(self, "_cache", None)
        if cache is not None and cache[0] is self.state:
            return cache[1], cache[2]
        ctx = self.episode_loop.context()
        nominal = self.planner.nominal(ctx)
        self._cache = (self.state, ctx, nominal)
        return ctx, nominal

    def _observe(self) -> np.ndarray:
        ctx, nominal = self._context_nominal()
        return observe(ctx, nominal, self.cfg.obs)

    def _support_checks(self, st: RobotState) -> tuple[str, float | None, float]:
        """(termination reason or "", margin or None (< 2 feet in contact), e_min)."""
        tc = self.cfg.termination
        e_min = min_foot_distance(st.foot_pos[:, 0:2])
        contact = np.asarray(st.foot_contact, dtype=bool)
        margin = None
        reason = ""
        if contact.sum() >= 2:
            geo = support_geometry(st.foot_pos[contact, 0:2], st.com[0:2])
            margin = float(geo.margin)
            if margin < tc.min_margin:
                reason = "support_margin"
            elif contact.sum() >= 3 and geo.area < tc.min_area_fraction * self._nominal_area:
                reason = "support_area"
        if not reason and e_min < tc.min_edge:
            reason = "support_edge"
        return reason, margin, e_min


@dataclass
class _StepAccumulator:
    """What the plan ticks of one policy step add up for its reward and info."""

    stab: list[float] = field(default_factory=list)
    hazard: list[float] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=dict)
    collided: bool = False
    residual: np.ndarray | None = None


REWARD_TERMS = ("prog", "track", "stab", "res", "coll", "alive", "foot")
"""Names of the reward terms in ``info["reward_terms"]``."""

__all__ = [
    "ACTION_SPACE",
    "REWARD_TERMS",
    "PLAN_EVERY",
    "TRAIN_TERRAIN",
    "ActionConfig",
    "CommandConfig",
    "Curriculum",
    "EnvConfig",
    "ResidualFootstepEnv",
    "RewardConfig",
    "Stage",
    "TerminationConfig",
    "min_foot_distance",
    "observation_space",
]
