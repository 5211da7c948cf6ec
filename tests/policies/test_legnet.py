"""The per-leg actor: one MLP shared by the legs, each leg reading only its own patch."""

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from policies.env import EnvConfig, ResidualFootstepEnv
from policies.features import ObsConfig
from policies.train import TrainConfig, policy_spec
from sim.exceptions import ConfigError


def _model(obs_cfg: ObsConfig | None = None) -> PPO:
    env_cfg = EnvConfig(obs=obs_cfg or ObsConfig(), episode_time=0.3)
    train_cfg = TrainConfig(policy="per_leg", net_arch=(32, 32), vf_arch=(16,))
    cls, kwargs = policy_spec(train_cfg, env_cfg)
    venv = DummyVecEnv([lambda: ResidualFootstepEnv(env_cfg)])
    return PPO(cls, venv, n_steps=16, batch_size=16, seed=0, device="cpu", policy_kwargs=kwargs)


def test_each_leg_reads_only_its_own_patch():
    model = _model()
    layout = ObsConfig().layout["patches"]
    x = torch.randn(3, 346)
    with torch.no_grad():
        base = model.policy.get_distribution(x).distribution.mean
        y = x.clone()
        y[:, layout.start + 2 * 81 : layout.start + 3 * 81] += 1.0  # leg 2 (RL)
        moved = model.policy.get_distribution(y).distribution.mean
    diff = (moved - base).abs().reshape(3, 4, 3).amax(dim=(0, 2))
    assert diff[2] > 0 and torch.all(diff[[0, 1, 3]] == 0)


def test_the_legs_share_one_network():
    """Same body input and the same patch: legs differ only through their one-hot."""
    model = _model()
    ex = model.policy.mlp_extractor
    assert ex.latent_dim_pi == 12 and not model.policy.action_net.weight.requires_grad
    torch.testing.assert_close(model.policy.action_net.weight, torch.eye(12))
    n_pi = sum(p.numel() for p in ex.policy_net.parameters())
    assert n_pi == (22 + 4 + 81) * 32 + 32 + 32 * 32 + 32 + 32 * 3 + 3


def test_blind_variant_and_bad_policy_name():
    model = _model(ObsConfig(terrain=False))
    obs = torch.zeros(1, 22)
    assert model.policy.get_distribution(obs).distribution.mean.shape == (1, 12)
    with pytest.raises(ConfigError, match="valid policies: cells, per_leg, mlp"):
        TrainConfig(policy="cnn")


def test_save_load_round_trip_keeps_the_actor(tmp_path):
    model = _model()
    x = np.random.default_rng(0).standard_normal((2, 346)).astype(np.float32)
    a = model.predict(x, deterministic=True)[0]
    model.save(tmp_path / "m.zip")
    b = PPO.load(tmp_path / "m.zip", device="cpu").predict(x, deterministic=True)[0]
    np.testing.assert_array_equal(a, b)
