"""The cell actor: per-leg soft-argmax over the candidate cells."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from policies.cellnet import CellExtractor, annealed_temperature, cell_actions
from policies.cells import CellGrid
from policies.env import EnvConfig, ResidualFootstepEnv
from policies.residual import DEFAULT_CHECKPOINT, load_policy
from policies.train import TrainConfig, policy_spec
from sim.exceptions import ConfigError

ENV = EnvConfig(episode_time=0.3)
OBS = ENV.obs
GRID = CellGrid()
N_COMMON = OBS.size - 4 * OBS.channels * GRID.size


def _model() -> PPO:
    cls, kwargs = policy_spec(TrainConfig(vf_arch=(16,)), ENV)
    venv = DummyVecEnv([lambda: ResidualFootstepEnv(ENV)])
    return PPO(cls, venv, n_steps=16, batch_size=16, seed=0, device="cpu", policy_kwargs=kwargs)


def _extractor() -> CellExtractor:
    _, kw = policy_spec(TrainConfig(), ENV)
    keys = ("n_common", "n_channels", "cell_n", "cell_res", "radius", "scale_xy", "deadband")
    return CellExtractor(
        OBS.size, **{k: kw[k] for k in keys}, width=16, vf_arch=[8], activation_fn=torch.nn.Tanh
    )


def _stones(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Observations whose safe cells are 2-4 random discs ("stones") per leg, everything
    feasible, and the teacher's rule's labels (n, 12)."""
    acts = cell_actions(GRID.cfg.n, GRID.cfg.res, ENV.action.scale_xy, ENV.action.deadband)
    x = np.zeros((n, OBS.size), dtype=np.float32)
    y = np.zeros((n, 4, 3), dtype=np.float32)
    cx, cy = GRID.offsets[:, 0], GRID.offsets[:, 1]
    for t in range(n):
        safe = np.zeros((4, GRID.size), dtype=bool)
        for leg in range(4):
            for _ in range(rng.integers(2, 5)):
                c = rng.uniform(-0.22, 0.22, 2)
                safe[leg] |= np.hypot(cx - c[0], cy - c[1]) < rng.uniform(0.04, 0.09)
        maps = np.stack([np.where(safe, 0.0, -0.3), safe, np.ones_like(safe)], axis=1)
        x[t, N_COMMON:] = maps.astype(np.float32).ravel()
        k, found, _ = GRID.choose(safe, np.ones_like(safe))
        y[t, :, 0:2] = np.where(found[:, None], acts[k], 0.0)
    return x, y.reshape(n, 12)


def test_each_leg_reads_only_its_own_cells_and_the_actor_is_the_mean():
    model = _model()
    x = torch.rand(3, OBS.size)
    with torch.no_grad():
        base = model.policy.get_distribution(x).distribution.mean
        y = x.clone()
        k = OBS.channels * GRID.size
        y[:, N_COMMON + 2 * k : N_COMMON + 3 * k] = torch.rand(3, k)  # leg 2 (RL)
        moved = model.policy.get_distribution(y).distribution.mean
    diff = (moved - base).abs().reshape(3, 4, 3).amax(dim=(0, 2))
    assert diff[2] > 0 and torch.all(diff[[0, 1, 3]] == 0)
    assert not model.policy.action_net.weight.requires_grad
    assert torch.all(base.reshape(3, 4, 3)[..., 2] == 0)  # z starts at 0
    assert base.abs().max() <= 1.0  # a mean of cell actions stays in the box


def test_it_starts_as_the_teachers_rule():
    """Untrained, the actor's action on constructed stone fields is the rule's (the
    softmax of its initial scores singles out the rule's cell)."""
    x, y = _stones(np.random.default_rng(1), 100)
    with torch.no_grad():
        p = _extractor().forward_actor(torch.as_tensor(x)).numpy()
    large = np.abs(y) > 0.2
    assert large.sum() > 50
    assert np.mean((p - y)[large] ** 2) < 0.03 * np.mean(y[large] ** 2)


def test_without_the_mask_prior_it_learns_the_nearest_safe_cell_from_few_examples():
    """The convolution alone (the masks' score gains set to 0), fitted on 400 constructed
    stone fields, finds the rule's cell on new ones: held-out squared error on the large
    labels far below their size."""
    rng = np.random.default_rng(0)
    x_tr, y_tr = _stones(rng, 400)
    x_te, y_te = _stones(rng, 100)
    torch.manual_seed(0)
    net = _extractor()
    with torch.no_grad():
        net.safe_gain.zero_()
        net.feasible_gain.zero_()
        net.dist_cost.fill_(5.0)
        torch.nn.init.normal_(net.conv[-1].weight, std=0.1)
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    xt, yt = torch.as_tensor(x_tr), torch.as_tensor(y_tr)
    w = 1.0 + 4.0 * yt.abs()
    for _ in range(25):
        order = torch.as_tensor(rng.permutation(len(xt)))
        for s in range(0, len(xt), 32):
            i = order[s : s + 32]
            loss = (w[i] * (net.forward_actor(xt[i]) - yt[i]) ** 2).sum() / w[i].sum()
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        p = net.forward_actor(torch.as_tensor(x_te)).numpy()
    large = np.abs(y_te) > 0.2
    assert large.sum() > 50
    err, size = np.mean((p - y_te)[large] ** 2), np.mean(y_te[large] ** 2)
    assert err < 0.15 * size, (err, size)


def test_imitation_fits_the_cell_actor():
    """policies.imitation.fit moves the cell actor toward its labels: z labels of 0.5 on
    every leg (the initial z head gives 0) are fitted, the x-y ones stay the rule's."""
    from policies.imitation import ImitationConfig, fit

    x, y = _stones(np.random.default_rng(2), 64)
    y = y.reshape(64, 4, 3)
    y[..., 2] = 0.5
    y = y.reshape(64, 12)
    model = _model()
    cfg = ImitationConfig(epochs=30, batch_size=32, learning_rate=3e-2)
    fit(model.policy, x, y, cfg, np.random.default_rng(0))
    with torch.no_grad():
        mean = model.policy.get_distribution(torch.as_tensor(x)).distribution.mean.numpy()
    z = mean.reshape(64, 4, 3)[..., 2]
    assert np.abs(z - 0.5).max() < 0.1, z
    large = np.abs(y.reshape(64, 4, 3)[..., :2]) > 0.2
    xy_err = (mean.reshape(64, 4, 3)[..., :2] - y.reshape(64, 4, 3)[..., :2])[large]
    assert np.mean(xy_err**2) < 0.03


def test_save_load_round_trip_keeps_the_actor(tmp_path):
    model = _model()
    x = np.random.default_rng(0).random((2, OBS.size)).astype(np.float32)
    a = model.predict(x, deterministic=True)[0]
    model.save(tmp_path / "m.zip")
    b = PPO.load(tmp_path / "m.zip", device="cpu").predict(x, deterministic=True)[0]
    np.testing.assert_array_equal(a, b)


def test_deployed_it_takes_the_best_cell_where_the_mean_lands_between_two():
    """Two safe cells at the same distance on either side of an unsafe nominal foothold (a
    gap between two stones), the outward tie-break favouring one by a fraction: the softmax
    mean lands between them, near the gap; the hard choice is the outward cell's action
    exactly."""
    net = _extractor()
    acts = torch.as_tensor(
        cell_actions(GRID.cfg.n, GRID.cfg.res, ENV.action.scale_xy, ENV.action.deadband),
        dtype=torch.float32,
    )
    x = np.zeros((1, OBS.size), dtype=np.float32)
    safe = np.zeros((4, GRID.size), dtype=bool)
    left = int(np.argmin(np.hypot(GRID.offsets[:, 0], GRID.offsets[:, 1] - 0.12)))
    right = int(np.argmin(np.hypot(GRID.offsets[:, 0], GRID.offsets[:, 1] + 0.12)))
    safe[:, [left, right]] = True
    maps = np.stack([np.zeros_like(safe, dtype=float), safe, np.ones_like(safe)], axis=1)
    x[0, N_COMMON:] = maps.astype(np.float32).ravel()
    with torch.no_grad():
        with_mean = net.forward_actor(torch.as_tensor(x)).reshape(4, 3)
        net.hard = True
        best = net.forward_actor(torch.as_tensor(x)).reshape(4, 3)
    assert float(acts[left, 1]) > 0.4 and float(acts[right, 1]) < -0.4
    outward = [left, right, left, right]  # FL, FR, RL, RR
    torch.testing.assert_close(best[:, 0:2], acts[outward])
    # the mean is a blend of the two, far from either cell
    gap = (with_mean[:, 1:2] - acts[[left, right], 1][None, :]).abs()
    assert torch.all(gap > 0.1), gap


def test_a_loaded_checkpoint_acts_with_the_best_cell_unless_its_manifest_says_mean(tmp_path):
    assert load_policy().model.policy.mlp_extractor.hard
    for choice in ("mean", "argmin"):
        d = shutil.copytree(DEFAULT_CHECKPOINT, tmp_path / choice)
        m = json.loads((d / "manifest.json").read_text())
        m["cell_choice"] = choice
        (d / "manifest.json").write_text(json.dumps(m))
    assert not load_policy(tmp_path / "mean").model.policy.mlp_extractor.hard
    with pytest.raises(ConfigError, match="valid: best, mean"):
        load_policy(tmp_path / "argmin")


def test_the_factored_convolution_is_the_same_function_and_gradient():
    """``factored`` (the common channels' share of the 3 x 3 layer summed over the taps that
    land inside the grid) gives the plain network's scores and parameter gradients, edge
    cells included, on a network with every layer non-zero; its module state is the plain
    one's (a checkpoint of either form loads into the other)."""
    torch.manual_seed(3)
    plain = _extractor()
    _, kw = policy_spec(TrainConfig(), ENV)
    keys = ("n_common", "n_channels", "cell_n", "cell_res", "radius", "scale_xy", "deadband")
    fact = CellExtractor(
        OBS.size,
        **{k: kw[k] for k in keys},
        width=16,
        vf_arch=[8],
        activation_fn=torch.nn.Tanh,
        factored=True,
    )
    with torch.no_grad():
        for p in plain.conv.parameters():
            p.normal_(std=0.5)
        plain.safe_gain.fill_(0.0)  # the convolution's own scores decide
        plain.feasible_gain.fill_(0.0)
        plain.dist_cost.fill_(0.5)
    assert set(fact.state_dict()) == set(plain.state_dict())
    fact.load_state_dict(plain.state_dict())
    x = torch.randn(6, OBS.size)
    s_plain, _ = plain.scores(x)
    s_fact, _ = fact.scores(x)
    inside = ~plain.outside
    n = GRID.cfg.n
    edge = torch.zeros(n, n, dtype=torch.bool)
    edge[[0, -1], :] = edge[:, [0, -1]] = True
    assert s_plain[..., inside].abs().max() > 1.0  # not a trivially zero score
    torch.testing.assert_close(s_fact, s_plain, rtol=1e-5, atol=1e-4)
    # the common channels' share at an edge cell differs from an inner cell's: the taps matter
    common = plain.film(torch.randn(1, N_COMMON + 4)).reshape(1, 4)
    zero_maps = torch.zeros(1, OBS.channels, n, n)
    share = plain._conv(zero_maps, common).reshape(n, n)
    within = inside.reshape(n, n)  # the factored form computes the cells within the radius
    assert (share[edge & within] - share[n // 2, n // 2]).abs().max() > 1e-3
    got = fact._conv(zero_maps, common).reshape(n, n)
    torch.testing.assert_close(got[within], share[within])
    assert (got[~within] == 0.0).all()  # the others are masked by ``scores``
    for net in (plain, fact):
        net.zero_grad()
        (net.forward_actor(x) ** 2).sum().backward()
    for (name, a), (_, b) in zip(plain.named_parameters(), fact.named_parameters(), strict=True):
        if a.grad is not None:
            torch.testing.assert_close(b.grad, a.grad, rtol=1e-4, atol=1e-5, msg=name)


def test_a_factored_policy_is_saved_and_loaded_factored(tmp_path):
    cls, kwargs = policy_spec(TrainConfig(vf_arch=(16,), factored_actor=True), ENV)
    assert kwargs["factored"] is True
    venv = DummyVecEnv([lambda: ResidualFootstepEnv(ENV)])
    model = PPO(cls, venv, n_steps=16, batch_size=16, seed=0, device="cpu", policy_kwargs=kwargs)
    assert model.policy.mlp_extractor.factored
    model.save(tmp_path / "m.zip")
    assert PPO.load(tmp_path / "m.zip", device="cpu").policy.mlp_extractor.factored
    assert not _model().policy.mlp_extractor.factored  # the default (residual_v6's form)


@pytest.mark.parametrize(
    "bad", [{"learner_threads": 0}, {"torch_threads": 0}, {"factored_actor": True, "policy": "mlp"}]
)
def test_train_config_rejects_bad_thread_counts_and_a_factored_mlp(bad):
    with pytest.raises(ConfigError):
        TrainConfig(**bad)


def test_a_temperature_lets_the_mean_s_gradient_reach_a_saturated_choice():
    """At temperature 1 the initial scores' margins (a cell of distance is 50) saturate the
    softmax: on most legs the best cell has all the mass, so the mean that DAgger and PPO
    differentiate passes no gradient to the choice (d mean / d s_k = p_k (a_k - mean) / T);
    at 25 most legs keep mass on other cells. The best cell is the same."""
    x, _ = _stones(np.random.default_rng(4), 64)
    net = _extractor()
    with torch.no_grad():
        s, _ = net.scores(torch.as_tensor(x))
    soft = {}
    for t in (1.0, 25.0):
        p = torch.softmax(s / t, dim=-1)
        soft[t] = float((p.amax(dim=-1) < 0.99).float().mean())
    assert soft[1.0] < 0.2 and soft[25.0] > 0.5, soft  # (on visited states: 3 %, docs)
    net.temperature = 25.0
    with torch.no_grad():
        mean = net.forward_actor(torch.as_tensor(x)).reshape(64, 4, 3)[..., 0:2]
        want = torch.softmax(s / 25.0, dim=-1) @ net.cell_act
        net.hard = True
        hard = net.forward_actor(torch.as_tensor(x)).reshape(64, 4, 3)[..., 0:2]
    torch.testing.assert_close(mean, want)
    torch.testing.assert_close(hard, net.cell_act[s.argmax(dim=-1)])
    with pytest.raises(ValueError):
        CellExtractor(OBS.size, **_cell_kw(), width=16, vf_arch=[8],
                      activation_fn=torch.nn.Tanh, temperature=0.0)  # fmt: skip
    with pytest.raises(ConfigError):
        TrainConfig(cell_temperature=-1.0)
    _, kw = policy_spec(TrainConfig(cell_temperature=25.0), ENV)
    assert kw["temperature"] == 25.0


def test_the_temperature_anneals_geometrically_rollout_by_rollout():
    """--cell-temperature 25 --cell-temperature-final 1: each rollout (and the update after it)
    runs at one temperature, 25 at the start and 25 ** (1 - progress) after; a temperature
    for an actor without cells, or one <= 0, is refused."""
    from stable_baselines3.common.callbacks import BaseCallback

    from policies.train_callbacks import make_callbacks

    assert annealed_temperature(25.0, 1.0, 0.0) == 25.0
    assert annealed_temperature(25.0, 1.0, 0.5) == pytest.approx(5.0)
    assert annealed_temperature(25.0, 1.0, 1.0) == pytest.approx(1.0)
    assert annealed_temperature(25.0, 1.0, 2.0) == pytest.approx(1.0)  # clipped (a longer resume)
    cfg = TrainConfig(vf_arch=(16,), cell_temperature=25.0, cell_temperature_final=1.0)
    cls, kwargs = policy_spec(cfg, ENV)
    venv = DummyVecEnv([lambda: ResidualFootstepEnv(ENV)])
    model = PPO(cls, venv, n_steps=8, batch_size=8, n_epochs=1, seed=0, device="cpu",
                policy_kwargs=kwargs)  # fmt: skip
    ex = model.policy.mlp_extractor
    assert ex.temperature == 25.0  # DAgger's warm start runs at the start's
    seen: list[tuple[int, float]] = []

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            seen.append((self.num_timesteps, ex.temperature))
            return True

    cbs = make_callbacks(32, Path("unused"), 10**9, 0.0, False, 8, temperature=(25.0, 1.0))
    assert [type(c).__name__ for c in cbs][:2] == ["Threads", "Temperature"]
    model.learn(total_timesteps=32, callback=[cbs[1], Record()])
    want = {step: 25.0 ** (1.0 - 8 * ((step - 1) // 8) / 32) for step in range(1, 33)}
    assert [s for s, _ in seen] == list(range(1, 33))
    assert [t for _, t in seen] == pytest.approx([want[s] for s, _ in seen])
    assert len({t for _, t in seen}) == 4
    for bad in ({"cell_temperature_final": 0.0}, {"cell_temperature_final": 1.0, "policy": "mlp"}):
        with pytest.raises(ConfigError):
            TrainConfig(**bad)


def _cell_kw() -> dict:
    _, kw = policy_spec(TrainConfig(), ENV)
    keys = ("n_common", "n_channels", "cell_n", "cell_res", "radius", "scale_xy", "deadband")
    return {k: kw[k] for k in keys}
