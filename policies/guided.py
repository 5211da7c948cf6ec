"""Teacher-guided PPO: the DAgger loss kept on during PPO, and a critic warm-up.

Two PPO runs from a DAgger warm start (policies.imitation) lost what the warm start had
learned: residual_v4's first PPO run (60 k steps, plain PPO) fell on gaps at difficulty 0.4
in 2/2 benchmark trials (seeds 0-1) that its warm start walked, and residual_v3's PPO
checkpoint at 61 k steps walked 1/2 of them. The value network starts untrained, so the
first policy updates follow noise. ``TeacherGuidance`` (an SB3 callback) adds two things:

- critic warm-up: the actor (its network and log std) is frozen for the first
  ``critic_warmup`` rollouts, so only the value network learns;
- guidance: every environment labels each state it returns with the teacher's action
  (``ResidualFootstepEnv.set_labels``); after each later rollout the actor's mean is fitted
  to the labels of the last ``replay`` rollouts (``policies.imitation.fit``: the same
  weighted squared error, the held legs masked) for ``epochs`` passes, before PPO's own
  update. This is DAgger continued on PPO's on-policy states, an auxiliary imitation loss
  as in DAPG (Rajeswaran et al. 2018), alternating with the PPO steps.

The observation of a state after a reset carries no label (the teacher sees the state the
step ended in, and SB3 replaces the terminal observation by the reset's): it gets weight 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from policies.imitation import ImitationConfig, actor_parameters, fit
from sim.exceptions import ConfigError


@dataclass(frozen=True)
class GuidanceConfig:
    """Teacher guidance during PPO (``epochs`` 0 and ``critic_warmup`` 0: plain PPO)."""

    epochs: int = 2
    """Passes over the replayed labels after each rollout (0: no guidance)."""
    replay: int = 8
    """Rollouts whose labelled states are replayed (8 x 2048 = 16 k states)."""
    critic_warmup: int = 3
    """Rollouts at the start in which only the value network learns."""
    batch_size: int = 512
    learning_rate: float = 3e-4
    label_weight: float = 4.0
    """As ImitationConfig.label_weight."""

    def __post_init__(self) -> None:
        if min(self.epochs, self.critic_warmup) < 0 or self.replay < 1 or self.batch_size < 1:
            raise ConfigError("GuidanceConfig: epochs, critic_warmup >= 0; replay, batch >= 1")
        if not self.learning_rate > 0.0 or self.label_weight < 0.0:
            raise ConfigError("GuidanceConfig: learning_rate > 0, label_weight >= 0")

    @property
    def active(self) -> bool:
        return self.epochs > 0 or self.critic_warmup > 0

    def fit_config(self) -> ImitationConfig:
        return ImitationConfig(
            epochs=max(self.epochs, 1),
            batch_size=self.batch_size,
            learning_rate=self.learning_rate,
            label_weight=self.label_weight,
        )


def make_guidance(cfg: GuidanceConfig, seed: int) -> Any:
    """The SB3 callback of ``cfg`` (imported lazily: SB3 loads torch)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class TeacherGuidance(BaseCallback):
        """See the module docstring."""

        def _on_training_start(self) -> None:
            self.rng = np.random.default_rng([seed, 0x6D1DE])
            n_envs = self.training_env.num_envs
            buf = self.model.rollout_buffer
            self.rollouts = self.num_timesteps // (buf.buffer_size * n_envs)  # > 0 on resume
            self.labels = np.zeros((buf.buffer_size, n_envs, 12), dtype=np.float32)
            self.masks = np.zeros_like(self.labels)
            self.pending = (np.zeros((n_envs, 12), np.float32), np.zeros((n_envs, 12), np.float32))
            self.replayed: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
            self.losses: list[float] = []
            if cfg.epochs > 0:
                self.training_env.env_method("set_labels", True)
            # the parameters that train at all (policies.legnet's identity head does not)
            self.trainable = [p for p in actor_parameters(self.model.policy) if p.requires_grad]
            self._freeze(self.rollouts < cfg.critic_warmup)  # a resumed run may be past it

        def _freeze(self, frozen: bool) -> None:
            for p in self.trainable:
                p.requires_grad_(not frozen)

        def _on_step(self) -> bool:
            # SB3 calls this after env.step and before storing the pre-step observation at
            # rollout_buffer.pos: that observation's label is the one pending from the last
            # step (or none after a reset).
            pos = self.model.rollout_buffer.pos
            self.labels[pos], self.masks[pos] = self.pending
            lab = np.zeros_like(self.pending[0])
            msk = np.zeros_like(self.pending[1])
            for k, (info, done) in enumerate(
                zip(self.locals["infos"], self.locals["dones"], strict=True)
            ):
                if not done and "teacher_label" in info:
                    lab[k] = info["teacher_label"]
                    msk[k] = info["label_mask"]
            self.pending = (lab, msk)
            return True

        def _on_rollout_end(self) -> None:
            self.rollouts += 1
            if self.rollouts == cfg.critic_warmup:
                self._freeze(False)  # this rollout's PPO update is the actor's first
            if cfg.epochs <= 0:
                return
            obs = np.asarray(self.model.rollout_buffer.observations, dtype=np.float32)
            self.replayed.append(
                (obs.reshape(-1, obs.shape[-1]), self.labels.reshape(-1, 12).copy(),
                 self.masks.reshape(-1, 12).copy())
            )  # fmt: skip
            self.replayed = self.replayed[-cfg.replay :]
            if self.rollouts < cfg.critic_warmup:
                return
            X, Y, M = (np.concatenate(a) for a in zip(*self.replayed, strict=True))
            loss = fit(self.model.policy, X, Y, cfg.fit_config(), self.rng, M)
            self.losses.append(loss)
            self.logger.record("guidance/fit_loss", loss)
            self.logger.record("guidance/labelled", float(M.any(axis=1).mean()))

    return TeacherGuidance()


__all__ = ["GuidanceConfig", "actor_parameters", "make_guidance"]
