"""The imitation teacher (Quad-SDK's search around Raibert) and the DAgger warm start."""

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from policies.env import ActionConfig, EnvConfig, ResidualFootstepEnv
from policies.imitation import ImitationConfig, collect, fit, pretrain
from policies.teacher import teacher_action
from sim.exceptions import ConfigError


def _env(terrain: str, difficulty: float, time: float = 1.0, **opts) -> ResidualFootstepEnv:
    env = ResidualFootstepEnv(EnvConfig(episode_time=time))
    env.reset(seed=0, options={"terrain": terrain, "difficulty": difficulty, **opts})
    return env


def test_teacher_action_round_trips_through_the_action_scaling():
    rng = np.random.default_rng(0)
    nominal = rng.uniform(-1, 1, (4, 3))
    shift = rng.uniform(-0.2, 0.2, (4, 2))
    target = nominal.copy()
    target[:, 0:2] += shift
    yaw = 0.7
    ac = ActionConfig(scale_xy=0.25)
    a = teacher_action(target, nominal, yaw, ac)
    assert a.shape == (12,) and np.all(a.reshape(4, 3)[:, 2] == 0.0)
    np.testing.assert_allclose(ac.residual(a, yaw)[:, 0:2], shift, atol=1e-12)
    far = nominal.copy()
    far[:, 0] += 1.0  # beyond the box: clipped
    assert np.all(np.abs(teacher_action(far, nominal, 0.0, ac)) <= 1.0)
    # with a dead zone, the moves of at least deadband * scale_xy still round-trip
    dz = ActionConfig(scale_xy=0.25, deadband=0.08)
    target[:, 0:2] = nominal[:, 0:2] + np.where(np.abs(shift) < 0.03, 0.03, shift)
    a = teacher_action(target, nominal, 0.0, dz)
    np.testing.assert_allclose(dz.residual(a, 0.0)[:, 0:2], target[:, 0:2] - nominal[:, 0:2])


def test_dead_zone_drops_small_moves_and_inverts_the_rest():
    ac = ActionConfig(scale_xy=0.25, deadband=0.08)
    heading = np.array([[0.01, -0.015], [0.05, -0.2], [0.0, 0.3], [-0.019, 0.021]])
    a = ac.action(heading)
    r = ac.residual(a, 0.0)[:, 0:2]
    expect = np.where(np.abs(heading) >= 0.02, np.clip(heading, -0.25, 0.25), 0.0)
    np.testing.assert_allclose(r, expect, atol=1e-12)
    assert np.all(ac.residual(np.full(12, 0.079), 0.3) == 0.0)  # inside the dead zone
    assert ac.residual(np.ones(12), 0.0)[0, 0] == pytest.approx(0.25)  # the box is kept
    with pytest.raises(ConfigError):
        ActionConfig(deadband=1.0)


def test_teacher_keeps_raibert_on_flat_ground():
    """No hole: the search keeps the Raibert foothold; only a swing foothold held over its
    second half (while Raibert's moves on) and the guards leave a few mm."""
    env = _env("flat", 0.0)
    for _ in range(10):
        assert np.abs(env.teacher_action()).max() < 0.04  # 1 cm of the ±25 cm box
        env.step(np.zeros(12))


@pytest.mark.parametrize(("terrain", "difficulty"), [("gaps", 0.6), ("stairs", 0.8)])
def test_teacher_moves_footholds_off_holes_and_step_edges(terrain: str, difficulty: float):
    """Walking into gaps or up stairs, the teacher moves some footholds (by at least the
    dead zone's 2 cm), never onto a hazard."""
    env = _env(terrain, difficulty, time=3.0, command=(0.5, 0.0, 0.0))
    moved = 0
    for _ in range(60):
        a = env.teacher_action()
        assert np.all(np.abs(a) <= 1.0)
        if np.any(a != 0.0):
            moved += 1
            ctx, nominal = env._context_nominal()
            res = env.cfg.action.residual(a, float(env.state.rpy[2]))
            xy = nominal[:, 0:2] + res[:, 0:2]
            moved_legs = np.any(a.reshape(4, 3) != 0.0, axis=1)
            inside = np.all(np.abs(a.reshape(4, 3)[:, 0:2]) < 1.0, axis=1)
            sel = moved_legs & inside
            assert np.all(env.hazard(xy[sel, 0], xy[sel, 1]) < 1.0)  # not on a hole or edge
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    assert moved > 0


def test_teacher_action_needs_a_reset():
    with pytest.raises(ConfigError, match="before reset"):
        ResidualFootstepEnv(EnvConfig()).teacher_action()


def test_collect_labels_every_state_with_the_teacher():
    venv = DummyVecEnv([lambda: ResidualFootstepEnv(EnvConfig(episode_time=0.3))])
    obs, labels, mask, stats = collect(venv, 10, None, np.random.default_rng(0), explore_std=0.1)
    assert obs.shape == (10, EnvConfig().obs.size) and labels.shape == mask.shape == (10, 12)
    assert set(np.unique(mask)) <= {0.0, 1.0} and mask.reshape(10, 4, 3).std(axis=2).max() == 0
    assert np.all(np.isfinite(obs)) and np.all(np.abs(labels) <= 1.0)
    assert stats["episodes"] >= 1  # 0.3 s episodes: 6 steps each


def test_fit_drives_the_policy_mean_to_the_labels():
    venv = DummyVecEnv([lambda: ResidualFootstepEnv(EnvConfig(episode_time=0.3))])
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, seed=0, device="cpu")
    rng = np.random.default_rng(1)
    x = rng.standard_normal((256, EnvConfig().obs.size)).astype(np.float32)
    y = np.tanh(x[:, :12]).astype(np.float32)
    before = model.policy.value_net.weight.detach().clone()
    cfg = ImitationConfig(epochs=1, batch_size=64, learning_rate=1e-3)
    first = fit(model.policy, x, y, cfg, rng)
    last = fit(model.policy, x, y, ImitationConfig(epochs=40, batch_size=64), rng)
    assert last < 0.3 * first
    assert torch.equal(before, model.policy.value_net.weight)  # the critic is untouched


def test_pretrain_updates_the_policy_and_the_normalisation():
    venv = VecNormalize(
        DummyVecEnv([lambda: ResidualFootstepEnv(EnvConfig(episode_time=0.3))]), gamma=0.985
    )
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, seed=0, device="cpu")
    w0 = model.policy.action_net.weight.detach().clone()
    log = pretrain(model, venv, ImitationConfig(steps=12, rounds=2, epochs=1, batch_size=8), 0)
    assert log.steps == 12 and [r["runs"] for r in log.rounds] == ["teacher", "student"]
    assert "student_mse" in log.rounds[1]
    assert venv.obs_rms.count > 6  # round 0's states
    assert not torch.equal(w0, model.policy.action_net.weight)
