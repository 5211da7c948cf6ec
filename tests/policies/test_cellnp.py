"""The cell actor in NumPy (the rollout workers' form) against the torch policy it is read from."""

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from policies.cellnp import NumpyCellActor, im2col_index
from policies.env import EnvConfig, ResidualFootstepEnv
from policies.train import TrainConfig, policy_spec

ENV = EnvConfig(episode_time=0.3)


def _policy(categorical: bool = False, factored: bool = False):
    cfg = TrainConfig(vf_arch=(16,), cell_action="categorical" if categorical else "mean")
    cls, kwargs = policy_spec(cfg, ENV)
    kwargs["factored"] = factored
    venv = DummyVecEnv([lambda: ResidualFootstepEnv(ENV)])
    model = PPO(cls, venv, n_steps=16, batch_size=16, seed=0, device="cpu", policy_kwargs=kwargs)
    pol = model.policy
    # scores of the same order as the prior's terms, so that the softmax mean is not one
    # cell's action: the convolution's last layer random, the gains small
    gen = torch.Generator().manual_seed(1)
    ex = pol.mlp_extractor
    with torch.no_grad():
        for p in ex.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * 0.5)
        ex.dist_cost.fill_(0.7)
        ex.safe_gain.fill_(1.5)
        ex.feasible_gain.fill_(0.5)
        pol.log_std.copy_(torch.linspace(-2.5, -1.0, 12))
    pol.set_training_mode(False)
    return pol


def _observations(pol, n: int, seed: int = 2) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.normal(0.0, 1.0, (n, pol.observation_space.shape[0])).astype(np.float32)
    x[:, 22:] = rng.uniform(-0.2, 1.0, (n, x.shape[1] - 22))  # heights and masks
    return x


def _torch_mean(pol, x: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return pol.get_distribution(torch.as_tensor(x)).distribution.mean.numpy()


def test_im2col_reads_the_three_by_three_neighbourhood_with_zero_padding():
    n, c = 4, 2
    idx = im2col_index(n, c)
    maps = np.arange(1, c * n * n + 1, dtype=float)
    cols = np.append(maps, 0.0)[idx]  # (16, 18)
    # the cell (1, 2) of channel 1: its neighbours' values, row-major
    want = [maps[16 + r * n + q] for r in (0, 1, 2) for q in (1, 2, 3)]
    assert cols[1 * n + 2, 9:18].tolist() == want
    # the corner (0, 0): five taps outside read 0; channel 0's centre is the cell itself
    assert cols[0, :9].tolist() == [0, 0, 0, 0, maps[0], maps[1], 0, maps[4], maps[5]]
    # against torch's zero-padded convolution with a kernel of distinct taps
    k = torch.arange(1.0, c * 9 + 1).reshape(1, c, 3, 3)
    conv = torch.nn.functional.conv2d(
        torch.as_tensor(maps).float().reshape(1, c, n, n), k, padding=1
    )
    np.testing.assert_allclose(cols @ k.reshape(-1).numpy(), conv.reshape(-1).numpy(), rtol=1e-6)


@pytest.mark.parametrize("factored", [False, True])
@pytest.mark.parametrize("temperature", [1.0, 4.0])
def test_the_mean_is_the_torch_policys(factored: bool, temperature: float):
    pol = _policy(factored=factored)
    pol.mlp_extractor.temperature = temperature
    x = _observations(pol, 8)
    want = _torch_mean(pol, x)
    fast = NumpyCellActor(pol)
    got = np.stack([fast.mean(o) for o in x])
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5)
    # not a saturated softmax: the means are not cells' actions and vary with temperature
    assert np.abs(want[:, 0::3]).max() > 0.05
    assert not np.isin(np.round(want[:, 0], 5), np.round(fast.cell_act[:, 0], 5)).all()


def test_hard_takes_the_best_cell():
    pol = _policy()
    pol.mlp_extractor.hard = True
    x = _observations(pol, 6)
    fast = NumpyCellActor(pol)
    np.testing.assert_allclose(np.stack([fast.mean(o) for o in x]), _torch_mean(pol, x), atol=1e-6)


def test_the_sample_and_its_log_probability_are_the_gaussians():
    pol = _policy()
    x = _observations(pol, 4)
    fast = NumpyCellActor(pol)
    rng = np.random.default_rng(0)
    acts, lps = zip(*(fast.act(o, rng) for o in x), strict=True)
    with torch.no_grad():
        dist = pol.get_distribution(torch.as_tensor(x))
        want = dist.log_prob(torch.as_tensor(np.stack(acts))).numpy()
    np.testing.assert_allclose(lps, want, rtol=1e-5, atol=1e-4)
    # the draws are the seeded generator's: the same seed gives the same actions
    again = [fast.act(o, np.random.default_rng(0))[0] for o in x[:1]]
    np.testing.assert_array_equal(again[0], acts[0])
    # the spread is the policy's std (its log std runs from -2.5 to -1.0 over the entries)
    draws = np.stack([fast.act(x[0], rng)[0] for _ in range(400)])
    np.testing.assert_allclose(draws.std(axis=0), fast.std, rtol=0.2)


def test_the_categorical_form_is_refused():
    with pytest.raises(TypeError, match="Gaussian"):
        NumpyCellActor(_policy(categorical=True))
