"""The asynchronous actor-learner PPO (policies.async_ppo): rollouts collected by the workers'
policy copies exactly one update stale, rewards normalised as VecNormalize does, episodes
counted as VecMonitor does, reproducible runs, and policies.train's switch."""

import dataclasses
import json

import numpy as np
import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

from policies.async_ppo import AsyncPPO, async_env_of, torch_seeds
from policies.env import EnvConfig
from policies.guided import GuidanceConfig
from policies.imitation import ImitationConfig
from policies.train import TrainConfig, make_vec_env, policy_spec, train
from sim.exceptions import ConfigError

ENV = EnvConfig(episode_time=0.4)  # 8 policy steps: episodes end inside a rollout
N_STEPS = 12  # per environment


class Record(BaseCallback):
    """At each rollout's end: the weights it was trained from, and the rollout's log-probs as
    stored and as recomputed by the learner's current policy."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[dict] = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        buf = self.model.rollout_buffer
        obs = torch.as_tensor(buf.observations.reshape(-1, buf.observations.shape[-1]))
        act = torch.as_tensor(buf.actions.reshape(-1, buf.actions.shape[-1]))
        with torch.no_grad():
            _, lp, _ = self.model.policy.evaluate_actions(obs, act)
            values = self.model.policy.predict_values(obs).flatten()
        self.rows.append(
            {
                "weights": {k: v.clone() for k, v in self.model.policy.state_dict().items()},
                "stored": buf.log_probs.reshape(-1).copy(),
                "now": lp.numpy(),
                "obs": obs,
                "act": act,
                "values": (buf.values.reshape(-1).copy(), values.numpy()),
                "starts": buf.episode_starts.copy(),
            }
        )


def _learn(rollouts: int, seed: int = 0):
    venv = make_vec_env(ENV, 2, async_seed=seed)
    vecnorm = VecNormalize(venv, norm_obs=False, norm_reward=True, gamma=0.9)
    cls, kwargs = policy_spec(TrainConfig(vf_arch=(16,)), ENV)
    model = AsyncPPO(cls, vecnorm, n_steps=N_STEPS, batch_size=12, n_epochs=2,
                     learning_rate=1e-3, policy_kwargs=kwargs, seed=seed, device="cpu")  # fmt: skip
    rec = Record()
    try:
        model.learn(total_timesteps=rollouts * 2 * N_STEPS, callback=rec)
    finally:
        vecnorm.close()
    return model, rec


@pytest.fixture(scope="module")
def run3():
    return _learn(3)


def _log_probs(weights, policy, obs, act) -> np.ndarray:
    policy = type(policy)(**policy._get_constructor_parameters())
    policy.load_state_dict(weights)
    with torch.no_grad():
        return policy.evaluate_actions(obs, act)[1].numpy()


def test_each_rollout_is_collected_one_update_stale(run3):
    model, rec = run3
    first, second, third = rec.rows
    # rollout 1: collected with the initial weights, which the learner still has
    np.testing.assert_allclose(first["stored"], first["now"], rtol=1e-5, atol=1e-5)
    # rollout 2 ran while the learner updated on rollout 1: the initial weights acted
    assert not np.allclose(second["stored"], second["now"], atol=1e-4)
    np.testing.assert_allclose(
        second["stored"],
        _log_probs(first["weights"], model.policy, second["obs"], second["act"]),
        rtol=1e-5,
        atol=1e-5,
    )
    # rollout 3: the weights after the first update (those the learner trained rollout 2 from)
    np.testing.assert_allclose(
        third["stored"],
        _log_probs(second["weights"], model.policy, third["obs"], third["act"]),
        rtol=1e-5,
        atol=1e-5,
    )
    # the values are the learner's current critic's
    for row in rec.rows:
        np.testing.assert_allclose(*row["values"], rtol=1e-5, atol=1e-6)


def test_episodes_and_rewards_are_counted_as_sb3s_wrappers_count_them(run3):
    model, rec = run3
    # 36 steps per environment of 8-step episodes (or shorter, ended by a fall)
    lengths = [e["l"] for e in model.ep_info_buffer]
    assert len(lengths) >= 2 * (3 * N_STEPS // 8) and max(lengths) == 8
    starts = np.concatenate([r["starts"] for r in rec.rows])  # (36, 2)
    assert starts[0].all() and 4 <= starts.sum() <= 36
    vecnorm = model.get_vec_normalize_env()
    assert vecnorm.ret_rms.count > 3 * N_STEPS and np.isfinite(vecnorm.ret_rms.var)
    assert model.num_timesteps == 3 * 2 * N_STEPS


def test_the_same_seed_gives_the_same_weights_and_another_seed_others(run3):
    model, _ = run3
    again, _ = _learn(3)
    for k, v in model.policy.state_dict().items():
        torch.testing.assert_close(again.policy.state_dict()[k], v, rtol=0, atol=0)
    assert torch_seeds(0, 2) != torch_seeds(1, 2) and len(set(torch_seeds(0, 2))) == 2


def test_asyncppo_refuses_a_plain_vec_env_and_train_a_non_cell_actor():
    with pytest.raises(ConfigError, match="async_rollouts needs policy 'cells'"):
        TrainConfig(policy="mlp", async_rollouts=True)
    venv = make_vec_env(ENV, 1)
    try:
        with pytest.raises(ConfigError, match="AsyncRolloutVecEnv"):
            async_env_of(venv)
    finally:
        venv.close()


def test_train_with_async_rollouts_writes_a_manifest_saying_so(tmp_path):
    """A DAgger warm start (SubprocVecEnv's synchronous steps on the same workers), then
    two asynchronous rollouts with the teacher guidance's fit."""
    im = ImitationConfig(steps=16, rounds=1, epochs=1, batch_size=16)
    guide = GuidanceConfig(epochs=1, critic_warmup=1, replay=2)
    cfg = TrainConfig(total_steps=64, n_steps=32, batch_size=16, n_envs=2, async_rollouts=True,
                      checkpoint_every=10**6, vf_arch=(16,), imitation=im,
                      guidance=guide)  # fmt: skip
    out = train(cfg, ENV, tmp_path / "ckpt", run_dir=tmp_path / "run", command="t",
                progress_bar=False)  # fmt: skip
    m = json.loads((out / "manifest.json").read_text())
    assert m["steps"] == 64 and m["train_config"]["async_rollouts"] is True
    assert m["env_steps_per_s"] > 0 and m["imitation"]["steps"] == 16
    curve = np.genfromtxt(tmp_path / "run" / "learning_curve.csv", delimiter=",", names=True)
    assert list(curve["timesteps"]) == [32, 64] and np.isfinite(curve["rew_prog"]).all()
    # --resume continues asynchronously from the last checkpoint (its first rollout collected
    # while the learner waits); the train state keeps the switch
    more = dataclasses.replace(cfg, total_steps=128, checkpoint_every=32)
    out2 = train(more, ENV, tmp_path / "ckpt2", tmp_path / "run", resume=True, command="again",
                 progress_bar=False)  # fmt: skip
    m2 = json.loads((out2 / "manifest.json").read_text())
    assert m2["steps"] == 128 and m2["resumed_with"] == ["again"]
    assert m2["train_config"]["async_rollouts"] is True
    curve = np.genfromtxt(tmp_path / "run" / "learning_curve.csv", delimiter=",", names=True)
    assert list(curve["timesteps"]) == [32, 64, 96, 128]
