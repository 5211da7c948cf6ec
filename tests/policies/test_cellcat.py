"""The categorical cell action (policies.cellcat): a cell per leg sampled from the softmax."""

from dataclasses import replace

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from policies.cellcat import CellCategorical, imitation_loss
from policies.cellnet import cell_actions
from policies.env import EnvConfig, ResidualFootstepEnv
from policies.imitation import ImitationConfig, fit
from policies.train import TrainConfig, policy_spec
from sim.exceptions import ConfigError
from tests.policies.test_cellnet import _stones

ENV = EnvConfig(episode_time=0.3)


def _dist(k_side: int = 5) -> CellCategorical:
    act = cell_actions(k_side, 0.04, 0.25, 0.08).astype(np.float32)
    inside = torch.ones(k_side * k_side, dtype=torch.bool)
    inside[0] = False  # a corner beyond the radius
    return CellCategorical(torch.as_tensor(act), inside)


def test_samples_are_cells_with_the_softmax_s_frequencies_and_their_log_probs():
    """Sampled x-y are cell actions, mapped back to the cell sampled; their frequencies are the
    softmax at the temperature; the log-probability is the cells' plus the z Gaussian's; the
    mode is the best cell with the z mean; the entropy is the categorical's plus the
    Gaussian's."""
    torch.manual_seed(0)
    d = _dist()
    scores = torch.zeros(1, 4, 25)
    scores[0, :, 7], scores[0, :, 12] = 2.0, 1.0  # per leg: cell 7 best, then 12
    scores[0, :, 0] = -1e4  # outside the radius (the extractor's mask)
    z_mean = torch.tensor([[0.1, -0.2, 0.0, 0.3]])
    d.proba_distribution(
        scores.expand(4000, 4, 25), z_mean.expand(4000, 4), torch.full((4,), -2.0), 2.0
    )
    a = d.sample()
    cells = d.cells_of(a)
    xy = a.reshape(4000, 4, 3)[..., 0:2]
    torch.testing.assert_close(xy, d.cell_act[cells], rtol=0, atol=0)
    p = torch.softmax(scores[0, 0] / 2.0, dim=-1)
    freq = torch.bincount(cells.reshape(-1), minlength=25).float() / cells.numel()
    assert float((freq - p).abs().max()) < 0.02
    assert freq[0] == 0
    logp = d.log_prob(a)[:3]
    z = a[:3].reshape(3, 4, 3)[..., 2]
    normal = torch.distributions.Normal(z_mean, torch.tensor(-2.0).exp())
    want = torch.log(p[cells[:3]]).sum(-1) + normal.log_prob(z).sum(-1)
    torch.testing.assert_close(logp, want)
    mode = d.mode()[0].reshape(4, 3)
    torch.testing.assert_close(mode[:, 0:2], d.cell_act[7].expand(4, 2))
    torch.testing.assert_close(mode[:, 2], z_mean[0])
    ent_cat = float(-(p * torch.log(p.clamp_min(1e-30))).sum())
    ent_z = float(torch.distributions.Normal(0.0, torch.tensor(-2.0).exp()).entropy())
    assert float(d.entropy()[0]) == pytest.approx(4 * ent_cat + 4 * ent_z, rel=1e-5)


def test_cells_with_one_action_share_its_probability():
    """A dead zone wide enough to zero the centre's neighbours: those cells have the same
    action, so an action's probability is their sum."""
    act = cell_actions(5, 0.04, 0.25, 0.2).astype(np.float32)  # |u| < 0.2: cells 0, +-1 -> 0
    d = CellCategorical(torch.as_tensor(act), torch.ones(25, dtype=torch.bool))
    shared = [k for k in range(25) if (act[k] == act[12]).all()]
    assert len(shared) == 9  # the centre and its eight neighbours
    scores = torch.randn(1, 4, 25)
    d.proba_distribution(scores, torch.zeros(1, 4), torch.zeros(4), 1.0)
    p = torch.softmax(scores, dim=-1)[0, 0]
    got = d.cell_log_prob(torch.full((1, 4), 12))[0, 0]
    assert float(got) == pytest.approx(float(torch.log(p[shared].sum())), rel=1e-5)


def test_the_cross_entropy_reaches_a_saturated_choice_where_the_mean_s_error_does_not():
    """The diagnosis of residual_v6 (docs/training.md): at the scores' own scale (the best cell
    50 above the label's) the softmax mean's squared error passes almost no gradient to the
    label's cell; the cross-entropy of the label's cell passes ~1."""
    d = _dist()
    scores = torch.zeros(1, 4, 25, requires_grad=True)
    with torch.no_grad():
        base = torch.zeros(1, 4, 25)
        base[..., 12], base[..., 13] = 50.0, 0.0  # the rule's cell 12; the label's 13
        scores += base
    label = torch.zeros(1, 12)
    label.reshape(1, 4, 3)[0, :, 0:2] = d.cell_act[13]
    w = torch.ones(1, 12)
    d.proba_distribution(scores, torch.zeros(1, 4), torch.zeros(4), 1.0)
    (g_ce,) = torch.autograd.grad(imitation_loss(d, label, w), scores)
    mean = torch.softmax(scores, dim=-1) @ d.cell_act
    mse = ((mean - label.reshape(1, 4, 3)[..., 0:2]) ** 2).sum() / 8.0
    (g_mse,) = torch.autograd.grad(mse, scores)
    assert float(g_ce[0, 0, 13]) < -0.1  # raise the label's cell
    assert float(g_ce[0, 0, 12]) > 0.1  # lower the rule's
    assert float(g_mse.abs().max()) < 1e-12


def test_ppo_samples_cells_and_imitation_fits_the_labels_cells(tmp_path):
    """A categorical cell actor in PPO: its rollout's x-y actions are cell actions, PPO's
    ratio is 1 before its update (the same log-probability again), a saved model loads as
    categorical and deploys its best cell (``hard``, the mode); DAgger's fit of the labels'
    cells makes the best cell the label's on most legs of constructed stone fields."""
    cfg = TrainConfig(vf_arch=(16,), cell_action="categorical", cell_temperature=25.0)
    cls, kwargs = policy_spec(cfg, ENV)
    assert kwargs["categorical"] is True
    venv = DummyVecEnv([lambda: ResidualFootstepEnv(ENV)])
    model = PPO(cls, venv, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu",
                policy_kwargs=kwargs)  # fmt: skip
    policy = model.policy
    buf = model.rollout_buffer
    model.learn(total_timesteps=16)  # one rollout, then one update
    acts = torch.as_tensor(buf.actions.reshape(16, 4, 3))
    ex = policy.mlp_extractor
    on_cell = ((acts[..., None, 0:2] == ex.cell_act).all(dim=-1)).any(dim=-1)
    assert bool(on_cell.all())
    obs = torch.as_tensor(buf.observations.reshape(16, -1))
    with torch.no_grad():
        a, _, logp = policy(obs)
        _, again, _ = policy.evaluate_actions(obs, a)
    torch.testing.assert_close(again, logp)  # PPO's ratio starts at 1
    model.save(tmp_path / "m.zip")
    loaded = PPO.load(tmp_path / "m.zip", device="cpu").policy
    assert loaded.categorical and isinstance(loaded.action_dist, CellCategorical)
    x, y = _stones(np.random.default_rng(3), 96)
    xt = torch.as_tensor(x)
    with torch.no_grad():
        mode = loaded.get_distribution(xt).mode()
        loaded.mlp_extractor.hard = True  # deployed: the extractor's best cell, 12-D
        hard = loaded.get_distribution(xt).distribution.mean
    torch.testing.assert_close(mode, hard)
    loaded.mlp_extractor.hard = False
    im = ImitationConfig(steps=1, epochs=20, batch_size=32, learning_rate=3e-3)
    label_cells = _dist_of(loaded).cells_of(torch.as_tensor(y))

    def agree() -> float:
        with torch.no_grad():
            best = loaded.get_distribution(xt).mode()
        got = _dist_of(loaded).cells_of(best)
        moved = torch.as_tensor(np.abs(y.reshape(96, 4, 3)[..., 0:2]).max(-1) > 0)
        return float((got == label_cells)[moved].float().mean())

    before = agree()  # the initial rule is the labels' (_stones), 1.0
    first = fit(loaded, x, y, replace(im, epochs=1), np.random.default_rng(0))
    last = fit(loaded, x, y, im, np.random.default_rng(1))
    assert last < first  # the cross-entropy at temperature 1, not PPO's 25
    assert agree() >= min(before, 0.99)


def _dist_of(policy) -> CellCategorical:
    return policy.action_dist


@pytest.mark.parametrize(
    "bad", [{"cell_action": "argmax"}, {"cell_action": "categorical", "policy": "mlp"}]
)
def test_train_config_rejects_a_bad_cell_action(bad):
    with pytest.raises(ConfigError, match="cell"):
        TrainConfig(**bad)


def test_a_categorical_run_trains_end_to_end_and_deploys_its_best_cell(tmp_path):
    """policies.train with --cell-action categorical (DAgger, then PPO with the temperature
    annealed): the checkpoint loads (policies.residual) and acts with each leg's best cell,
    the mode the traced deployment path computes."""
    from policies.guided import GuidanceConfig
    from policies.residual import load_policy
    from policies.train import train

    im = ImitationConfig(steps=32, rounds=2, epochs=1, batch_size=16)
    cfg = TrainConfig(total_steps=128, n_steps=64, batch_size=32, n_envs=1, checkpoint_every=10**6,
                      imitation=im, guidance=GuidanceConfig(epochs=1, critic_warmup=0),
                      cell_action="categorical", cell_temperature=10.0,
                      cell_temperature_final=1.0)  # fmt: skip
    out = train(cfg, ENV, tmp_path / "ckpt", tmp_path / "run", command="t", progress_bar=False)
    policy = load_policy(out)
    assert policy.model.policy.categorical and policy.model.policy.mlp_extractor.hard
    x, _ = _stones(np.random.default_rng(5), 8)
    got = np.stack([policy.act(row) for row in x])
    policy.model.policy.mlp_extractor.hard = False
    with torch.no_grad():
        xt = torch.as_tensor(policy.vecnorm.normalize_obs(x))
        want = policy.model.policy.get_distribution(xt).mode().numpy()
    policy.model.policy.mlp_extractor.hard = True
    np.testing.assert_allclose(got, np.clip(want, -1, 1), rtol=0, atol=1e-6)


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--cell-action", "argmax"], "valid: mean, categorical"),
        (["--cell-temperature-final", "-1"], "cell_temperature_final must be > 0"),
    ],
)
def test_the_training_command_refuses_a_bad_cell_action_in_one_line(tmp_path, capsys, argv, says):
    from policies.train import main

    out = tmp_path / "ckpt"
    assert main([*argv, "--out", str(out), "--run-dir", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0]
    assert not out.exists() and not (tmp_path / "run").exists()
