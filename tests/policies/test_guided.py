"""Teacher-guided PPO (policies.guided) and the warm start of PPO from a checkpoint."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from policies.env import EnvConfig, ResidualFootstepEnv
from policies.guided import GuidanceConfig, actor_parameters, make_guidance
from policies.imitation import ImitationConfig
from policies.train import TrainConfig, train
from sim.exceptions import ConfigError


def test_env_labels_the_state_it_returns_only_when_asked():
    env = ResidualFootstepEnv(EnvConfig(episode_time=1.0))
    env.reset(seed=0, options={"terrain": "gaps", "difficulty": 0.5})
    *_, info = env.step(np.zeros(12))
    assert "teacher_label" not in info
    env.set_labels(True)
    *_, info = env.step(np.zeros(12))
    np.testing.assert_array_equal(info["teacher_label"], env.teacher_action())
    np.testing.assert_array_equal(info["label_mask"], env.label_mask())


def test_guidance_aligns_labels_with_the_rollout_and_fits():
    """Labels land on the observation they belong to: the first observation of every
    episode (a reset's) has none, every other one has some; one fit runs per rollout."""
    env = ResidualFootstepEnv(EnvConfig(episode_time=0.5))  # 10 policy steps per episode
    venv = VecNormalize(DummyVecEnv([lambda: env]), gamma=0.985)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=16, n_epochs=1, seed=0, device="cpu")
    cb = make_guidance(GuidanceConfig(epochs=1, critic_warmup=0, batch_size=16), seed=0)
    model.learn(total_timesteps=32, callback=cb)
    starts = model.rollout_buffer.episode_starts[:, 0] > 0
    labelled = cb.masks[:, 0].any(axis=1)
    assert starts.sum() >= 3
    np.testing.assert_array_equal(labelled, ~starts)
    assert len(cb.losses) == 1 and np.isfinite(cb.losses[0])


def test_critic_warmup_freezes_the_actor_of_a_warm_start(tmp_path):
    """PPO from a warm-start checkpoint with the actor frozen for every rollout: the actor
    ends exactly as the warm start, the value network does not; the manifest names it."""
    base = dict(n_steps=64, batch_size=32, n_envs=1, checkpoint_every=10_000)
    env_cfg = EnvConfig(episode_time=1.0)
    im = ImitationConfig(steps=16, rounds=1, epochs=1, batch_size=16)
    first = TrainConfig(total_steps=64, imitation=im, **base)
    train(first, env_cfg, tmp_path / "a", tmp_path / "run_a", command="one", progress_bar=False)
    start = tmp_path / "run_a" / "imitation"
    frozen = TrainConfig(
        total_steps=128,
        imitation=ImitationConfig(steps=0),
        guidance=GuidanceConfig(epochs=0, critic_warmup=10),
        **base,
    )
    out = train(
        frozen, env_cfg, tmp_path / "b", tmp_path / "run_b", command="two",
        progress_bar=False, warm_start=start,
    )  # fmt: skip
    before = PPO.load(start / "model.zip").policy.state_dict()
    after = PPO.load(out / "model.zip").policy.state_dict()
    actor = [n for n in before if n.startswith(("mlp_extractor.policy_net", "action_net"))]
    critic = [n for n in before if n.startswith(("mlp_extractor.value_net", "value_net"))]
    assert actor and critic
    assert all(torch.equal(before[n], after[n]) for n in [*actor, "log_std"])
    assert not all(torch.equal(before[n], after[n]) for n in critic)
    m = json.loads((out / "manifest.json").read_text())
    assert m["warm_start"]["command"] == "one" and m["imitation"]["steps"] == 16
    with pytest.raises(ConfigError, match="another environment"):
        train(
            frozen, EnvConfig(episode_time=2.0), tmp_path / "c", tmp_path / "run_c",
            progress_bar=False, warm_start=start,
        )  # fmt: skip


def test_guidance_config_rejects_bad_values():
    with pytest.raises(ConfigError):
        GuidanceConfig(replay=0)
    with pytest.raises(ConfigError):
        GuidanceConfig(epochs=-1)
    assert not GuidanceConfig(epochs=0, critic_warmup=0).active


def test_actor_parameters_exclude_the_critic():
    env = ResidualFootstepEnv(EnvConfig(episode_time=0.5))
    model = PPO("MlpPolicy", DummyVecEnv([lambda: env]), n_steps=16, batch_size=16)
    names = {id(p) for p in actor_parameters(model.policy)}
    critic = [
        p
        for n, p in model.policy.named_parameters()
        if n.startswith(("value_net", "mlp_extractor.value_net"))
    ]
    assert critic and not any(id(p) in names for p in critic)


def test_the_cell_actors_parameters_are_the_actors():
    """The cell actor's scores, mask gains and z head are in the actor's parameters (they
    were missed once, and DAgger then fitted nothing), its critic is not."""
    from policies.train import TrainConfig, policy_spec

    cfg = EnvConfig(episode_time=0.3)
    cls, kwargs = policy_spec(TrainConfig(vf_arch=(16,)), cfg)
    venv = DummyVecEnv([lambda: ResidualFootstepEnv(cfg)])
    model = PPO(cls, venv, n_steps=16, batch_size=16, seed=0, device="cpu", policy_kwargs=kwargs)
    actor = {id(p) for p in actor_parameters(model.policy)}
    named = dict(model.policy.named_parameters())
    ex = ("dist_cost", "safe_gain", "z_head.weight", "conv.4.weight", "film.weight")
    for name in [f"mlp_extractor.{n}" for n in ex] + ["log_std"]:
        assert id(named[name]) in actor, name
    for name in ("mlp_extractor.value_net.0.weight", "value_net.weight"):
        assert id(named[name]) not in actor, name


def test_missing_warm_start_is_a_clear_error_before_anything_is_written(tmp_path):
    with pytest.raises(ConfigError, match="manifest"):
        train(
            TrainConfig(total_steps=64, n_steps=64, batch_size=32, n_envs=1),
            EnvConfig(), tmp_path / "out", tmp_path / "run", progress_bar=False,
            warm_start=tmp_path / "nothing",
        )  # fmt: skip
    assert not (tmp_path / "run").exists() and not (tmp_path / "out").exists()


def test_the_learner_updates_with_its_own_thread_count():
    """make_callbacks' ``threads``: the rollout's forward passes run with the first count,
    PPO's update (after the rollout's end) with the second, and the next rollout with the
    first again."""
    from stable_baselines3.common.callbacks import BaseCallback

    from policies.train_callbacks import make_callbacks

    seen: dict[str, set[int]] = {"rollout": set(), "update": set()}

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            seen["rollout"].add(torch.get_num_threads())
            return True

    env = EnvConfig(episode_time=0.3)
    model = PPO("MlpPolicy", DummyVecEnv([lambda: ResidualFootstepEnv(env)]), n_steps=8,
                batch_size=8, n_epochs=1, seed=0, device="cpu")  # fmt: skip
    update = model.train

    def train() -> None:
        seen["update"].add(torch.get_num_threads())
        update()

    model.train = train  # type: ignore[method-assign]
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        cbs = make_callbacks(24, Path("unused"), 10**9, 0.0, False, 8, threads=(1, 2))
        cbs = [c for c in cbs if type(c).__name__ in ("Threads", "Curriculum")] + [Record()]
        model.learn(total_timesteps=24, callback=cbs)
    finally:
        torch.set_num_threads(before)
    assert seen == {"rollout": {1}, "update": {2}}


def test_a_run_resumed_past_its_critic_warmup_trains_its_actor(tmp_path):
    """--resume after the warm-up rollouts: the guidance's fit and PPO update the actor (the
    callback froze it on every start, so a resumed run's fit found nothing to train)."""
    base = dict(n_steps=64, batch_size=32, n_envs=1, checkpoint_every=64)
    env_cfg = EnvConfig(episode_time=1.0)
    guide = GuidanceConfig(epochs=1, critic_warmup=1, replay=2)
    im = ImitationConfig(steps=16, rounds=1, epochs=1, batch_size=16)
    cfg = TrainConfig(total_steps=192, imitation=im, guidance=guide, **base)
    run = tmp_path / "run"
    train(cfg, env_cfg, tmp_path / "a", run, command="one", progress_bar=False)
    last = sorted((run / "checkpoints").glob("step_*"))[-1]
    before = PPO.load(last / "model.zip").policy.state_dict()
    more = TrainConfig(total_steps=320, imitation=im, guidance=guide, **base)
    out = train(more, env_cfg, tmp_path / "b", run, resume=True, command="two",
                progress_bar=False)  # fmt: skip
    after = PPO.load(out / "model.zip").policy.state_dict()
    actor = [n for n in before if n.startswith("mlp_extractor.") and "value_net" not in n]
    assert actor
    assert not all(torch.equal(before[n], after[n]) for n in actor)
    assert json.loads((out / "manifest.json").read_text())["resumed_with"] == ["two"]
    curve = np.genfromtxt(run / "learning_curve.csv", delimiter=",", names=True)
    assert list(curve["timesteps"]) == [64, 128, 192, 256, 320]
    assert np.all(np.diff(curve["wall_s"]) > 0)  # the resumed rows go on from the first run's
