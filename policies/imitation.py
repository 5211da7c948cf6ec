"""Imitation warm start of the residual policy (DAgger on the analytic teacher).

PPO from a random Gaussian policy did not find hole avoidance in 0.29 M steps on this
machine (README, "Training the residual policy"): a foothold matters on few policy steps and
the first wrong one ends the episode. ``pretrain`` instead starts PPO from a policy that
already imitates the teacher (policies.teacher: Quad-SDK's foothold search around the
Raibert footholds), by DAgger (Ross et al. 2011):

- round 0 runs the teacher's own actions (plus ``explore_std`` Gaussian noise, for states off
  the teacher's path); every later round runs the current student, deterministically;
- every visited state is labelled with the teacher's action; the policy's Gaussian mean is
  fitted to all labels so far (weighted mean squared error, Adam; the legs whose foothold
  the swing hold already keeps get weight 0), the value network is untouched;
- the VecNormalize observation statistics are accumulated from the same states, so PPO
  continues with the normalisation the student was fitted under.

Everything draws from a ``numpy.random.Generator`` seeded by the training seed, and the
environments are seeded by SB3 from it, so a run is repeatable.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.exceptions import ConfigError

CRITIC_PREFIXES = ("value_net.", "mlp_extractor.value_net.", "vf_features_extractor.")
"""Parameter names of the critic in an SB3 ActorCriticPolicy (its own extractor's included).
Everything else is the actor's: SB3's policy_net, action_net and log_std, and the modules a
custom extractor adds for the actor (policies.legnet's heads, policies.cellnet's scores and
z head). A list of the actor's names instead missed the cell actor's: until 2026-12-22
DAgger and the guidance fitted only log_std on it, which the mean's loss leaves untouched."""


def actor_parameters(policy: Any) -> list[Any]:
    """The actor's parameters of an SB3 ActorCriticPolicy (every one but the critic's)."""
    return [p for n, p in policy.named_parameters() if not n.startswith(CRITIC_PREFIXES)]


@dataclass(frozen=True)
class ImitationConfig:
    """DAgger settings."""

    steps: int = 120_000
    """Environment steps of data collection in all rounds (0: no imitation)."""
    rounds: int = 6
    """DAgger rounds (the first runs the teacher)."""
    epochs: int = 30
    """Passes over the aggregated data per fit."""
    batch_size: int = 512
    learning_rate: float = 1e-3
    explore_std: float = 0.1
    """Std of the Gaussian noise on the teacher's executed actions in round 0."""
    label_weight: float = 4.0
    """Each entry's squared error is weighted by 1 + label_weight |label|: most labels are
    ~0 (the Raibert foothold is safe) and the few large ones are the ones that matter
    (unweighted, the student's error on entries |label| > 0.2 was 0.10 against a mean
    |label| of 0.45 there)."""

    def __post_init__(self) -> None:
        if self.steps < 0 or self.rounds < 1 or self.epochs < 1 or self.batch_size < 1:
            raise ConfigError("ImitationConfig: steps >= 0, rounds, epochs, batch_size >= 1")
        if not self.learning_rate > 0.0 or self.explore_std < 0.0 or self.label_weight < 0.0:
            raise ConfigError(
                "ImitationConfig: learning_rate > 0, explore_std >= 0 and label_weight >= 0"
            )


@dataclass
class ImitationLog:
    """What one imitation run did (written into the checkpoint manifest)."""

    rounds: list[dict[str, Any]]
    wall_s: float
    steps: int


def collect(
    venv: Any,
    n_steps: int,
    act: Callable[[np.ndarray], np.ndarray] | None,
    rng: np.random.Generator,
    explore_std: float = 0.0,
    on_obs: Callable[[np.ndarray], None] | None = None,
    progress: Callable[[int], None] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, float]]:
    """Run ``venv`` (an SB3 VecEnv of ResidualFootstepEnv, not normalised) for at least
    ``n_steps`` steps in all; return raw observations (N, obs), teacher labels (N, 12), label
    masks (N, 12, ``ResidualFootstepEnv.label_mask``) and episode statistics. ``act`` maps
    raw observations (n_envs, obs) to actions; None runs the teacher (``explore_std``
    noise)."""
    n_envs = venv.num_envs
    obs = venv.reset()
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    ms: list[np.ndarray] = []
    ends: dict[str, int] = {}
    done_steps = 0
    while done_steps < n_steps:
        labels = np.asarray(venv.env_method("teacher_action"), dtype=np.float32)
        ms.append(np.asarray(venv.env_method("label_mask"), dtype=np.float32))
        if on_obs is not None:
            on_obs(obs)
        xs.append(np.asarray(obs, dtype=np.float32).copy())
        ys.append(labels)
        if act is None:
            action = labels + explore_std * rng.standard_normal(labels.shape)
        else:
            action = act(obs)
        obs, _, dones, infos = venv.step(np.clip(action, -1.0, 1.0).astype(np.float32))
        for info, done in zip(infos, dones, strict=True):
            if done:
                key = info.get("termination") or "time_limit"
                ends[key] = ends.get(key, 0) + 1
        done_steps += n_envs
        if progress is not None:
            progress(done_steps)
    n_ep = sum(ends.values())
    stats = {"episodes": float(n_ep)}
    stats.update({f"end_{k}": v / max(n_ep, 1) for k, v in sorted(ends.items())})
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(ms), stats


def set_torch_threads(n: int) -> None:
    """torch's intra-op thread count (a no-op when it is ``n`` already)."""
    import torch

    if torch.get_num_threads() != n:
        torch.set_num_threads(n)


def fit(
    policy: Any,
    obs: np.ndarray,
    labels: np.ndarray,
    cfg: ImitationConfig,
    rng: np.random.Generator,
    mask: np.ndarray | None = None,
) -> float:
    """Fit the Gaussian mean of the SB3 ActorCriticPolicy ``policy`` to ``labels`` on the
    (normalised) ``obs`` by weighted MSE (``label_weight``), or a categorical cell actor's
    cells by their weighted cross-entropy (policies.cellcat); returns the final epoch's mean
    weighted loss. ``mask`` (N, 12) multiplies the weights (0: the entry is ignored)."""
    import torch

    params = actor_parameters(policy)  # log_std gets no gradient from the mean's loss
    opt = torch.optim.Adam(params, lr=cfg.learning_rate)
    x = torch.as_tensor(obs, dtype=torch.float32)
    y = torch.as_tensor(labels, dtype=torch.float32)
    w = 1.0 + cfg.label_weight * torch.abs(y)
    if mask is not None:
        w = w * torch.as_tensor(mask, dtype=torch.float32)
    n = x.shape[0]
    loss_mean = float("nan")
    policy.set_training_mode(True)
    for _ in range(cfg.epochs):
        order = torch.as_tensor(rng.permutation(n))
        total = 0.0
        for k in range(0, n, cfg.batch_size):
            idx = order[k : k + cfg.batch_size]
            wi = w[idx]
            if getattr(policy, "categorical", False):  # policies.cellcat: the cells' CE
                loss = policy.imitation_loss(x[idx], y[idx], wi)
            else:
                mean = policy.get_distribution(x[idx]).distribution.mean
                loss = torch.sum(wi * (mean - y[idx]) ** 2) / torch.clamp(torch.sum(wi), min=1e-6)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * idx.shape[0]
        loss_mean = total / n
    policy.set_training_mode(False)
    return loss_mean


def pretrain(
    model: Any,
    vecnorm: Any,
    cfg: ImitationConfig,
    seed: int,
    log: Callable[[str], None] = print,
    threads: int | None = None,
) -> ImitationLog:
    """DAgger warm start of PPO ``model`` on the environments under VecNormalize ``vecnorm``
    (see the module docstring). Updates the model's policy and ``vecnorm.obs_rms``."""
    import torch

    wall0 = time.perf_counter()
    rng = np.random.default_rng([seed, 0xDA66E2])
    raw = vecnorm.venv
    per_round = -(-cfg.steps // cfg.rounds)
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    ms: list[np.ndarray] = []
    rounds: list[dict[str, Any]] = []

    def student(obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(vecnorm.normalize_obs(obs), dtype=torch.float32)
        with torch.no_grad():
            return model.policy.get_distribution(x).mode().numpy()  # a Gaussian's: its mean

    for r in range(cfg.rounds):
        t0 = time.perf_counter()
        raw.env_method("set_progress", 1.0)  # every family over the whole difficulty range
        obs, labels, mask, stats = collect(
            raw,
            per_round,
            None if r == 0 else student,
            rng,
            cfg.explore_std,
            on_obs=vecnorm.obs_rms.update if r == 0 and vecnorm.norm_obs else None,
        )
        rollout_threads = torch.get_num_threads()
        set_torch_threads(threads or rollout_threads)  # the environments wait until the fit
        if r > 0:  # how far the student's own actions were from the teacher's labels
            err = mask * (np.clip(student(obs), -1, 1) - labels) ** 2
            stats["student_mse"] = float(err.sum() / max(mask.sum(), 1.0))
            big = (mask > 0) & (np.abs(labels) > 0.2)
            if big.any():
                stats["student_mse_big"] = float(np.mean(err[big]))
        xs.append(obs)
        ys.append(labels)
        ms.append(mask)
        X = np.concatenate(xs)
        Y = np.concatenate(ys)
        loss = fit(model.policy, vecnorm.normalize_obs(X), Y, cfg, rng, np.concatenate(ms))
        set_torch_threads(rollout_threads)
        row = {
            "round": r,
            "runs": "teacher" if r == 0 else "student",
            "steps": int(obs.shape[0]),
            "data": int(X.shape[0]),
            "label_nonzero": round(float(np.mean(np.any(np.abs(labels) > 1e-6, axis=1))), 4),
            "label_big": round(float(np.mean((mask > 0) & (np.abs(labels) > 0.2))), 4),
            "fit_mse": round(loss, 6),
            "wall_s": round(time.perf_counter() - t0, 1),
            **{k: round(v, 4) for k, v in stats.items()},
        }
        rounds.append(row)
        log(f"imitation round {r}: {row}")
    steps = sum(int(r["steps"]) for r in rounds)
    return ImitationLog(rounds=rounds, wall_s=time.perf_counter() - wall0, steps=steps)


__all__ = [
    "CRITIC_PREFIXES",
    "ImitationConfig",
    "actor_parameters",
    "ImitationLog",
    "collect",
    "fit",
    "pretrain",
    "set_torch_threads",
]
