"""Train the residual footstep policy: a DAgger warm start on the analytic teacher, then SB3 PPO.

    python -m policies.train [--total-steps 1250000] [--seed 0] \
        [--out policies/checkpoints/residual_v4] [--n-envs N] [--resume] [--blind] \
        [--imitation-steps 120000] [--imitation-rounds 6] [--warm-start DIR] \
        [--guidance-epochs 2] [--critic-warmup 3] [--factored-actor] [--learner-threads 2] \
        [--async-rollouts]

A fresh run first imitates policies.teacher by DAgger (policies.imitation, ``--imitation-steps``
environment steps in ``--imitation-rounds`` rounds; 0: PPO from scratch); the warm-started
policy alone is saved to <run-dir>/imitation. ``--warm-start DIR`` starts PPO from such a
saved policy instead. ``--total-steps`` counts the PPO steps after it. PPO is teacher-guided
(policies.guided): the actor is frozen for the first ``--critic-warmup`` rollouts, and the
DAgger loss on the teacher's labels of recent rollouts runs ``--guidance-epochs`` passes after
each later one (both 0: plain PPO).
Parallel environments (SubprocVecEnv, n_envs = os.cpu_count() by default) under VecMonitor
and VecNormalize; the PPO hyperparameters default to seed 000's (rollout 2048 steps in all,
i.e. 2048 // n_envs per env, minibatch 256, 8 epochs, gamma 0.985, lambda 0.95, clip 0.2,
entropy 0.01). The learner runs with one torch thread unless ``--learner-threads`` (its
updates only: the environments wait then); ``--factored-actor`` computes the cell actor's
convolution factored (policies.cellnet). Both change the float rounding, so residual_v6
(trained without) is reproduced only without them; with both, ``make train``'s command ran
18.9 min instead of 27.1 here (docs/training.md). ``--async-rollouts`` collects PPO's
rollouts in the environments' workers, each with its own copy of the policy, while the
learner updates on the previous rollout (policies.async_ppo: one update stale).
TensorBoard logs, periodic checkpoints and the learning curve go to ``--run-dir`` (default
runs/<out name>, git-ignored);
``--resume`` continues from its latest checkpoint. The final policy, its VecNormalize
statistics, the learning curve and a manifest (command, steps, wall time, seed, the seed
ranges of sim.seeds, git commit, sha256 of every file) are written to ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import functools
import json
import os
import shlex
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

# Every process is single-threaded: an environment steps small matrices, and BLAS / OpenMP
# thread pools in the learner and in each worker only oversubscribe the cores (2 envs on 2
# cores: 84 env-steps/s with the default pools, 108 with one thread each). Set before numpy
# loads; the SubprocVecEnv workers inherit it.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


import gymnasium as gym

from policies.env import EnvConfig, ResidualFootstepEnv
from policies.features import ObsConfig
from policies.guided import GuidanceConfig
from policies.imitation import ImitationConfig, pretrain
from policies.residual import (
    CURVE_FILE,
    DEFAULT_DEPLOY,
    MODEL_FILE,
    VECNORM_FILE,
    config_from_dict,
    config_to_dict,
    env_config_of,
    read_manifest,
    write_manifest,
)
from policies.train_callbacks import (
    CURVE_FIELDS,
    STATE_FILE,
    latest_checkpoint,
    make_callbacks,
    save_checkpoint,
)
from sim import seeds
from sim.exceptions import ConfigError, StepbenchError
from sim.provenance import REPO, git_info

POLICIES = ("cells", "per_leg", "mlp")
"""Actor architectures (TrainConfig.policy)."""
CELL_ACTIONS = ("mean", "categorical")
"""The cell actor's training-time action (TrainConfig.cell_action)."""


def policy_spec(cfg: TrainConfig, env_cfg: EnvConfig) -> tuple[Any, dict[str, Any]]:
    """(SB3 policy class or name, policy_kwargs) of ``cfg.policy``."""
    kwargs: dict[str, Any] = {
        "log_std_init": cfg.log_std_init,
        "net_arch": {"pi": list(cfg.net_arch), "vf": list(cfg.vf_arch)},
    }
    if cfg.policy == "mlp":
        return "MlpPolicy", kwargs
    obs = env_cfg.obs
    if cfg.policy == "cells":
        from policies.cellnet import CellPolicy

        if not obs.cells:
            raise ConfigError("policy 'cells' needs the cell observation (ObsConfig.cells)")
        grid = obs.cell_grid().cfg
        kwargs["net_arch"] = {"vf": list(cfg.vf_arch)}
        kwargs.update(
            n_common=obs.size - 4 * obs.channels * obs.patch_n**2,
            n_channels=obs.channels,
            cell_n=grid.n,
            cell_res=grid.res,
            radius=grid.radius,
            scale_xy=env_cfg.action.scale_xy,
            deadband=env_cfg.action.deadband,
            factored=cfg.factored_actor,
            temperature=cfg.cell_temperature,
            categorical=cfg.cell_action == "categorical",
        )
        return CellPolicy, kwargs
    from policies.legnet import PerLegPolicy

    patch = obs.channels * obs.patch_n**2 if obs.terrain else 0
    kwargs.update(n_common=obs.size - 4 * patch, patch_size=patch)
    return PerLegPolicy, kwargs


@dataclass(frozen=True)
class TrainConfig:
    """PPO and run settings (hyperparameter defaults: seed 000 §3.6)."""

    total_steps: int = 1_250_000
    """Environment steps (policy steps of 0.05 s) in all."""
    seed: int = 0
    n_envs: int = max(1, os.cpu_count() or 1)
    """Parallel environments (SubprocVecEnv when > 1)."""
    n_steps: int = 2048
    """Rollout length summed over the environments (each runs n_steps // n_envs)."""
    batch_size: int = 256
    n_epochs: int = 8
    gamma: float = 0.985
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.01
    learning_rate: float = 1e-4
    """Adam step size (SB3's 3e-4 with the imitation warm start undid much of it within the
    first rollouts, before the value network had caught up)."""
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    log_std_init: float = -2.3
    """Initial log std of the Gaussian policy: std 0.1 explores about ±2.5 cm of the ±25 cm
    residual instead of saturating it (SB3's default 0.0). With std 0.37 on a ±12 cm box
    a fifth to a quarter of the training episodes ended in the support-area check from
    exploration noise alone."""
    net_arch: tuple[int, ...] = (256, 256)
    """Hidden layers of the policy MLP (the input has 346 entries)."""
    vf_arch: tuple[int, ...] = (128, 128)
    """Hidden layers of the value MLP (smaller: the checkpoint stays under 3 MB)."""
    policy: str = "cells"
    """Actor: "cells" (policies.cellnet, a soft-argmax over each leg's candidate cells; needs
    ObsConfig.cells), "per_leg" (policies.legnet, one MLP shared by the legs) or "mlp"."""
    imitation: ImitationConfig = field(default_factory=ImitationConfig)
    """DAgger warm start on the teacher before PPO (policies.imitation; steps 0: none)."""
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    """Teacher guidance during PPO (policies.guided: critic warm-up, DAgger loss kept on)."""
    checkpoint_every: int = 20_000
    """Environment steps between periodic checkpoints."""
    torch_threads: int = 1
    """torch threads in the learner while the environments step (they use the other cores)."""
    learner_threads: int = 1
    """torch threads while the learner updates (the DAgger fits, the guidance's fit and PPO's
    update: the environments wait then). Another count changes the float rounding, and so
    the weights (residual_v6: 1)."""
    cell_temperature: float = 1.0
    """The cell actor's softmax temperature while training (policies.cellnet; 1: residual_v6's,
    whose scores saturate the softmax)."""
    cell_temperature_final: float | None = None
    """Anneal the temperature geometrically from ``cell_temperature`` (DAgger's warm start and
    PPO's first rollout) to this at the run's end, set before each rollout
    (policies.cellnet.annealed_temperature); None: constant."""
    cell_action: str = "mean"
    """The cell actor's action while training (`CELL_ACTIONS`): "mean", a Gaussian around the
    softmax mean of its cells (residual_v6's), or "categorical", a cell sampled per leg from
    the softmax (policies.cellcat; DAgger's loss then the cells' cross-entropy)."""
    factored_actor: bool = False
    """The cell actor's convolution computed factored (policies.cellnet): the same function
    in fewer operations, another rounding (residual_v6: plain)."""
    async_rollouts: bool = False
    """PPO's rollouts collected by the environments' workers, each with its own copy of the
    policy, while the learner updates on the previous one (policies.async_ppo: one update
    stale; residual_v6: SB3's synchronous loop). Needs policy "cells" (raw observations)."""

    def __post_init__(self) -> None:
        if self.total_steps < 1 or self.n_envs < 1 or self.batch_size < 2:
            raise ConfigError("TrainConfig: total_steps, n_envs >= 1 and batch_size >= 2")
        if self.torch_threads < 1 or self.learner_threads < 1:
            raise ConfigError("TrainConfig: torch_threads and learner_threads >= 1")
        for name in ("cell_temperature", "cell_temperature_final"):
            t = getattr(self, name)
            if t is not None and not t > 0.0:
                raise ConfigError(f"TrainConfig: {name} must be > 0, got {t}")
        if self.cell_action not in CELL_ACTIONS:
            raise ConfigError(
                f"unknown cell action {self.cell_action!r}; valid: {', '.join(CELL_ACTIONS)}"
            )
        if self.cell_action != "mean" and self.policy != "cells":
            raise ConfigError("TrainConfig: cell_action needs policy 'cells'")
        if self.cell_temperature_final is not None and self.policy != "cells":
            raise ConfigError("TrainConfig: cell_temperature_final needs policy 'cells'")
        if self.factored_actor and self.policy != "cells":
            raise ConfigError("TrainConfig: factored_actor needs policy 'cells'")
        if self.async_rollouts and self.policy != "cells":
            raise ConfigError("TrainConfig: async_rollouts needs policy 'cells'")
        if self.policy not in POLICIES:
            raise ConfigError(
                f"unknown policy {self.policy!r}; valid policies: {', '.join(POLICIES)}"
            )
        if self.n_steps < self.n_envs or self.n_steps // self.n_envs < 2:
            raise ConfigError(
                f"TrainConfig: n_steps {self.n_steps} must give >= 2 steps per env "
                f"for {self.n_envs} envs"
            )

    @property
    def steps_per_env(self) -> int:
        return self.n_steps // self.n_envs


# --------------------------------------------------------------------------- environments
def _make_env(env_cfg: EnvConfig) -> ResidualFootstepEnv:
    return ResidualFootstepEnv(env_cfg)


def make_vec_env(env_cfg: EnvConfig, n_envs: int, async_seed: int | None = None):
    """VecMonitor(SubprocVecEnv or DummyVecEnv) of ``n_envs`` environments; with
    ``async_seed``, VecMonitor(AsyncRolloutVecEnv) whose workers' torch generators derive
    from it (policies.async_ppo)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    fns: list[Callable[[], gym.Env]] = [
        functools.partial(_make_env, env_cfg) for _ in range(n_envs)
    ]
    if async_seed is not None:
        from policies.async_ppo import AsyncRolloutVecEnv

        return VecMonitor(AsyncRolloutVecEnv(fns, seed=async_seed))
    venv = SubprocVecEnv(fns) if n_envs > 1 else DummyVecEnv(fns)
    return VecMonitor(venv)


def algorithm(cfg: TrainConfig) -> Any:
    """SB3's PPO, or policies.async_ppo.AsyncPPO with ``cfg.async_rollouts``."""
    if cfg.async_rollouts:
        from policies.async_ppo import AsyncPPO

        return AsyncPPO
    from stable_baselines3 import PPO

    return PPO


def _vec_env(cfg: TrainConfig, env_cfg: EnvConfig):
    return make_vec_env(env_cfg, cfg.n_envs, cfg.seed if cfg.async_rollouts else None)


# --------------------------------------------------------------------------- run state
def seed_ranges(env_cfg: EnvConfig) -> dict[str, Any]:
    """The manifest's "seed_ranges": the terrain seeds this run trained on and the protocol's
    other ranges (sim.seeds), each [start, stop)."""
    cur = env_cfg.curriculum
    seeds.check_training_seeds(cur.seed_low, cur.seed_high)
    return {
        "training": [cur.seed_low, cur.seed_high],
        "validation": seeds.VALIDATION.as_list(),
        "reference": seeds.REFERENCE.as_list(),
        "held_out": seeds.HELD_OUT.as_list(),
        "note": "terrain seeds, [start, stop); select checkpoints on validation only",
    }


def _versions() -> dict[str, str]:
    from importlib.metadata import version

    return {p: version(p) for p in ("stable-baselines3", "torch", "gymnasium", "mujoco", "numpy")}


# --------------------------------------------------------------------------- training
def train(
    cfg: TrainConfig,
    env_cfg: EnvConfig,
    out: Path,
    run_dir: Path | None = None,
    resume: bool = False,
    command: str = "",
    progress_bar: bool = True,
    overwrite: bool = False,
    warm_start: Path | None = None,
) -> Path:
    """Train (or resume) and write the checkpoint directory ``out``; returns it.

    A fresh run refuses a ``run_dir`` that holds checkpoints unless ``overwrite``.
    ``warm_start``: a checkpoint directory (e.g. runs/<name>/imitation) whose policy and
    normalisation PPO starts from instead of running the imitation phase; its environment
    configuration must be ``env_cfg``."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    if resume and warm_start is not None:
        raise ConfigError("--resume continues a run; --warm-start starts one: pass one of them")
    start = read_manifest(Path(warm_start)) if warm_start is not None else None
    if start is not None and start["env_config"] != config_to_dict(env_cfg):
        raise ConfigError(
            f"--warm-start {warm_start} was trained with another environment configuration"
        )
    seed_ranges(env_cfg)  # training seeds never in the reference / held-out ones
    run_dir = run_dir or REPO / "runs" / out.name
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.torch_threads)
    wall0 = time.perf_counter()
    git = git_info()  # the code that trains (HEAD may move while it runs)
    if resume:
        ckpt = latest_checkpoint(run_dir)
        state = json.loads((ckpt / STATE_FILE).read_text())
        cfg = dataclasses.replace(
            config_from_dict(TrainConfig, state["train_config"]), total_steps=cfg.total_steps
        )
        env_cfg = env_config_of(state)
        venv = _vec_env(cfg, env_cfg)
        vecnorm = VecNormalize.load(str(ckpt / VECNORM_FILE), venv)
        model = algorithm(cfg).load(ckpt / MODEL_FILE, env=vecnorm, device="cpu")
        model.set_random_seed(cfg.seed + model.num_timesteps)
        _truncate_curve(run_dir / CURVE_FILE, model.num_timesteps)
        state["wall_s_before"] = state["checkpoint_wall_s"]
        state["commands"].append(command)
    else:
        if any((run_dir / "checkpoints").glob("step_*")) and not overwrite:
            raise ConfigError(
                f"{run_dir} holds checkpoints: pass --resume to continue or --overwrite to restart"
            )
        if (run_dir / STATE_FILE).exists():
            shutil.rmtree(run_dir / "checkpoints", ignore_errors=True)
            (run_dir / CURVE_FILE).unlink(missing_ok=True)
        venv = _vec_env(cfg, env_cfg)
        if start is not None:
            assert warm_start is not None
            vecnorm = VecNormalize.load(str(warm_start / VECNORM_FILE), venv)
            vecnorm.training, vecnorm.norm_reward = True, True
        else:
            # the cell actor reads the masks and heights as they are (a per-entry scaling
            # would differ from cell to cell under its convolution); its common entries are
            # O(1) already
            norm_obs = cfg.policy != "cells"
            vecnorm = VecNormalize(venv, norm_obs=norm_obs, norm_reward=True, gamma=cfg.gamma)
        policy_cls, policy_kwargs = policy_spec(cfg, env_cfg)
        model = algorithm(cfg)(
            policy_cls,
            vecnorm,
            learning_rate=cfg.learning_rate,
            n_steps=cfg.steps_per_env,
            batch_size=cfg.batch_size,
            n_epochs=cfg.n_epochs,
            gamma=cfg.gamma,
            gae_lambda=cfg.gae_lambda,
            clip_range=cfg.clip_range,
            ent_coef=cfg.ent_coef,
            vf_coef=cfg.vf_coef,
            max_grad_norm=cfg.max_grad_norm,
            policy_kwargs=policy_kwargs,
            tensorboard_log=str(run_dir / "tb"),
            seed=cfg.seed,
            device="cpu",
            verbose=0,
        )
        state = {"wall_s_before": 0.0, "commands": [command]}
        if start is not None:
            assert warm_start is not None
            model.policy.load_state_dict(PPO.load(warm_start / MODEL_FILE).policy.state_dict())
            state["warm_start"] = {
                "path": str(warm_start),
                "command": start.get("command"),
                "git": start.get("git"),
                "imitation": start.get("imitation"),
                "files": start.get("files"),
            }
        elif cfg.imitation.steps > 0:
            imitation = pretrain(
                model, vecnorm, cfg.imitation, cfg.seed, log=_log, threads=cfg.learner_threads
            )
            state["imitation"] = dataclasses.asdict(imitation)
            im_manifest = {
                "command": command,
                "steps": 0,
                "imitation": state["imitation"],
                "git": git,  # the code that ran, not the tree when it was saved
                "seed_ranges": seed_ranges(env_cfg),
            }
            save_policy(model, vecnorm, run_dir / "imitation", env_cfg, im_manifest)
    state["train_config"] = config_to_dict(cfg)
    state["env_config"] = config_to_dict(env_cfg)
    (run_dir / STATE_FILE).write_text(json.dumps(state, indent=2) + "\n")
    remaining = max(cfg.total_steps - model.num_timesteps, 0)
    rollout = cfg.steps_per_env * cfg.n_envs
    try:
        model.learn(
            total_timesteps=remaining,
            callback=make_callbacks(
                cfg.total_steps,
                run_dir,
                cfg.checkpoint_every,
                wall0,
                progress_bar,
                rollout,
                cfg.guidance,
                cfg.seed,
                threads=(cfg.torch_threads, cfg.learner_threads),
                temperature=(
                    None
                    if cfg.cell_temperature_final is None
                    else (cfg.cell_temperature, cfg.cell_temperature_final)
                ),
            ),
            tb_log_name="ppo",
            reset_num_timesteps=not resume,
        )
        wall = state["wall_s_before"] + time.perf_counter() - wall0
        save_checkpoint(model, run_dir, wall0)
    finally:
        vecnorm.close()
    manifest = {
        "command": state["commands"][0],
        "resumed_with": state["commands"][1:],
        "steps": int(model.num_timesteps),
        "imitation": state.get("imitation") or (state.get("warm_start") or {}).get("imitation"),
        "warm_start": state.get("warm_start"),
        "wall_time_s": round(wall, 1),
        "env_steps_per_s": round(_ppo_steps_per_s(model.num_timesteps, wall, state), 2),
        "seed": cfg.seed,
        "n_envs": cfg.n_envs,
        "cpu_count": os.cpu_count(),
        "git": git,
        "train_config": config_to_dict(cfg),
        "seed_ranges": seed_ranges(env_cfg),
    }
    save_policy(model, vecnorm, out, env_cfg, manifest, curve=run_dir / CURVE_FILE)
    return out


def save_policy(
    model,
    vecnorm,
    out: Path,
    env_cfg: EnvConfig,
    manifest: dict[str, Any],
    curve: Path | None = None,
) -> Path:
    """Write a checkpoint directory: model, VecNormalize, learning curve, manifest."""
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / MODEL_FILE)
    vecnorm.save(str(out / VECNORM_FILE))
    files = [MODEL_FILE, VECNORM_FILE]
    if curve is not None:
        shutil.copyfile(curve, out / CURVE_FILE)
        files.append(CURVE_FILE)
    body = {
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "git": git_info(),
        "versions": _versions(),
        **({"deploy": dict(DEFAULT_DEPLOY)} if env_cfg.obs.cells else {}),
        **manifest,
        "env_config": config_to_dict(env_cfg),
        "observation": {
            "size": env_cfg.obs.size,
            "layout": {k: [s.start, s.stop] for k, s in env_cfg.obs.layout.items()},
        },
        "action": {
            "size": 12,
            "order": "FL FR RL RR, (x, y) heading frame and z each, in [-1, 1]",
            "bounds_m": [env_cfg.action.scale_xy, env_cfg.action.scale_xy, env_cfg.action.scale_z],
        },
    }
    write_manifest(out, body, files)
    return out


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _ppo_steps_per_s(steps: int, wall: float, state: dict[str, Any]) -> float:
    """PPO env-steps per second of wall time, the imitation phase's time taken out."""
    im = state.get("imitation") or {}
    ppo_wall = wall - float(im.get("wall_s", 0.0))
    return steps / ppo_wall if ppo_wall > 0 else float("nan")


def _truncate_curve(path: Path, steps: int) -> None:
    """Drop learning-curve rows past ``steps`` (written after the checkpoint we resume)."""
    if not path.exists():
        return
    with open(path, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if int(r["timesteps"]) <= steps]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CURVE_FIELDS)
        w.writeheader()
        w.writerows(rows)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    d = TrainConfig()
    p = argparse.ArgumentParser(prog="python -m policies.train", description=__doc__.split("\n")[0])
    p.add_argument("--total-steps", type=int, default=d.total_steps)
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--out", type=Path, default=Path("policies/checkpoints/residual_v6"))
    p.add_argument("--run-dir", type=Path, default=None, help="default: runs/<out name>")
    p.add_argument("--resume", action="store_true", help="continue from the latest checkpoint")
    p.add_argument("--overwrite", action="store_true", help="restart from scratch")
    p.add_argument("--n-envs", type=int, default=d.n_envs)
    p.add_argument("--n-steps", type=int, default=d.n_steps, help="rollout, all envs together")
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--epochs", type=int, default=d.n_epochs)
    p.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every)
    p.add_argument(
        "--imitation-steps",
        type=int,
        default=d.imitation.steps,
        help="DAgger env steps before PPO (0: none)",
    )
    p.add_argument("--imitation-rounds", type=int, default=d.imitation.rounds)
    p.add_argument(
        "--imitation-epochs", type=int, default=d.imitation.epochs, help="passes per DAgger fit"
    )
    p.add_argument(
        "--imitation-lr", type=float, default=d.imitation.learning_rate, help="DAgger's Adam step"
    )
    p.add_argument(
        "--warm-start",
        type=Path,
        default=None,
        help="start PPO from this checkpoint (e.g. runs/NAME/imitation) instead of DAgger",
    )
    p.add_argument(
        "--guidance-epochs",
        type=int,
        default=d.guidance.epochs,
        help="teacher-label passes after each PPO rollout (0: plain PPO)",
    )
    p.add_argument(
        "--critic-warmup",
        type=int,
        default=d.guidance.critic_warmup,
        help="first rollouts that train only the value network",
    )
    p.add_argument("--policy", default=d.policy, help=f"actor: {', '.join(POLICIES)}")
    p.add_argument(
        "--learner-threads",
        type=int,
        default=d.learner_threads,
        help="torch threads while the learner updates (the environments wait)",
    )
    p.add_argument(
        "--cell-temperature",
        type=float,
        default=d.cell_temperature,
        help="the cell actor's softmax temperature while training (1: residual_v6's)",
    )
    p.add_argument(
        "--cell-action",
        default=d.cell_action,
        help=f"the cell actor's action while training ({', '.join(CELL_ACTIONS)}): the "
        "softmax mean (residual_v6's) or a categorical cell per leg (policies.cellcat)",
    )
    p.add_argument(
        "--cell-temperature-final",
        type=float,
        default=d.cell_temperature_final,
        help="anneal the temperature geometrically to this at the run's end (default: constant)",
    )
    p.add_argument(
        "--factored-actor",
        action="store_true",
        help="the cell actor's convolution factored (same function, other rounding, faster)",
    )
    p.add_argument(
        "--async-rollouts",
        action="store_true",
        help="the workers collect each rollout with a policy copy while the learner updates",
    )
    p.add_argument("--episode-time", type=float, default=EnvConfig().episode_time)
    p.add_argument("--blind", action="store_true", help="no heightmap patches")
    p.add_argument(
        "--pushes", action="store_true", help="the benchmark's pushes on flat ground in training"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        a = parse_args(argv)
        cfg = TrainConfig(
            total_steps=a.total_steps,
            seed=a.seed,
            n_envs=a.n_envs,
            n_steps=a.n_steps,
            batch_size=a.batch_size,
            n_epochs=a.epochs,
            checkpoint_every=a.checkpoint_every,
            imitation=ImitationConfig(
                steps=a.imitation_steps,
                rounds=a.imitation_rounds,
                epochs=a.imitation_epochs,
                learning_rate=a.imitation_lr,
            ),
            guidance=GuidanceConfig(epochs=a.guidance_epochs, critic_warmup=a.critic_warmup),
            policy=a.policy,
            learner_threads=a.learner_threads,
            factored_actor=a.factored_actor,
            cell_temperature=a.cell_temperature,
            cell_temperature_final=a.cell_temperature_final,
            cell_action=a.cell_action,
            async_rollouts=a.async_rollouts,
        )
        obs = ObsConfig(terrain=False) if a.blind else EnvConfig().obs
        env_cfg = EnvConfig(obs=obs, episode_time=a.episode_time, pushes=a.pushes)
        command = shlex.join(["python", "-m", "policies.train", *argv])
        out = train(
            cfg,
            env_cfg,
            a.out,
            a.run_dir,
            resume=a.resume,
            command=command,
            progress_bar=not a.no_progress,
            overwrite=a.overwrite,
            warm_start=a.warm_start,
        )
    except StepbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    m = json.loads((out / "manifest.json").read_text())
    print(f"{out}: {m['steps']} steps in {m['wall_time_s']} s ({m['env_steps_per_s']} steps/s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = [
    "TrainConfig",
    "latest_checkpoint",
    "main",
    "make_vec_env",
    "save_checkpoint",
    "save_policy",
    "seed_ranges",
    "train",
]
