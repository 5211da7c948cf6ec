"""Gymnasium environment of the residual footstep policy over the REAL stack (its
configuration: policies.env_config).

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

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from controllers.stack import StackConfig
from episode import ENDINGS, PLAN_EVERY, Episode
from planners.base import FootholdPlan, PlanContext
from planners.raibert import RaibertPlanner
from planners.residual import ResidualPlanner
from policies.env_config import (
    EVAL_SEED_LIMIT,
    TRAIN_TERRAIN,
    ActionConfig,
    CommandConfig,
    Curriculum,
    EnvConfig,
    RewardConfig,
    Stage,
    TerminationConfig,
)
from policies.features import OBS_BOUND, ObsConfig, goal_direction, observe
from policies.hazard import hazard_map
from policies.teacher import TeacherPlanner, teacher_action
from sim.disturbances import disturbances_for
from sim.exceptions import ConfigError
from sim.geometry import support_geometry
from sim.start import stream_rng
from sim.state import Command, RobotState
from sim.terrain_families import make_terrain
from sim.world import World


def observation_space(cfg: ObsConfig) -> gym.spaces.Box:
    """The observation space of ``cfg``."""
    return gym.spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(cfg.size,), dtype=np.float32)


ACTION_SPACE = gym.spaces.Box(-1.0, 1.0, shape=(12,), dtype=np.float32)


# --------------------------------------------------------------------------- shared pieces
def min_foot_distance(feet_xy: np.ndarray) -> float:
    """Smallest planar distance between two of the feet (n, 2) [m]."""
    d = feet_xy[:, None, :] - feet_xy[None, :, :]
    dist = np.hypot(d[..., 0], d[..., 1])
    return float(dist[_pairs(len(feet_xy))].min())


@functools.cache
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """np.triu_indices(n, 1), made once (it costs more than the distances themselves)."""
    rows, cols = np.triu_indices(n, 1)
    rows.setflags(write=False)
    cols.setflags(write=False)
    return rows, cols


# --------------------------------------------------------------------------- environment
class ResidualFootstepEnv(gym.Env):
    """Residual footstep policy over World + LocomotionStack (see the module docstring).

    A thin driver of episode.Episode (the loop bench.trial runs) with the residual planner
    of planners.residual, whose policy is the action given to ``step``."""

    metadata = {"render_modes": []}

    def __init__(self, cfg: EnvConfig | None = None) -> None:
        cfg = cfg if cfg is not None else EnvConfig()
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
        pushes: tuple = ()
        if cfg.pushes:
            stream_seed = int(rng.integers(2**62))
            pushes = disturbances_for(
                family, difficulty, lambda name: stream_rng(stream_seed, name), cfg.episode_time
            )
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
            disturbances=pushes,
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
            "pushes": len(pushes),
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
        reason = ep.advance(self._ticks_per_step)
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
        ctx, nominal = self._context_nominal()
        footholds = self.teacher.plan(ctx).footholds
        yaw = float(self.state.rpy[2])
        return teacher_action(footholds, nominal, yaw, self.cfg.action).astype(np.float32)

    @property
    def teacher(self) -> TeacherPlanner:
        """The episode's teacher (built on first use): its candidate grid is the observation's
        (``ObsConfig.cell_grid``) when the policy sees the cells; without them, Quad-SDK's
        world-aligned search (the teacher residual_v4 was trained with)."""
        if self._teacher is None:
            obs = self.cfg.obs
            grid = obs.cell_grid() if obs.cells else None  # None: residual_v4's teacher
            self._teacher = TeacherPlanner(prior=self.cfg.prior, grid=grid)
        return self._teacher

    def label_mask(self) -> np.ndarray:
        """(12,) 1 for the action entries that can still move a foothold, 0 for the legs whose
        foothold the swing hold keeps from now until touchdown (their action is ignored)."""
        ctx, _ = self._context_nominal()
        return np.repeat((~self.hold.holding(ctx)).astype(np.float32), 3)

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
        return observe(ctx, nominal, self.cfg.obs, self.teacher if self.cfg.obs.cells else None)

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
    "EVAL_SEED_LIMIT",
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
