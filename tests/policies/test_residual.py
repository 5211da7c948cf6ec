"""Residual planner and checkpoints: PPO smoke training, save -> load determinism, the
benchmark runs exactly the trained environment, and bad checkpoints fail loudly."""

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from bench.spec import TrialSpec
from bench.trial import run_trial
from planners import make_planner
from planners.residual import ResidualPlanner
from policies.env import EnvConfig, ResidualFootstepEnv
from policies.export import export
from policies.features import ObsConfig
from policies.imitation import ImitationConfig
from policies.residual import (
    DEFAULT_CHECKPOINT,
    DEFAULT_DEPLOY,
    config_from_dict,
    config_to_dict,
    load_policy,
    planner_from_checkpoint,
    read_manifest,
    write_manifest,
)
from policies.train import TrainConfig, save_policy, train
from sim.exceptions import ConfigError
from sim.terrain_families import TerrainConfig

TINY_IMITATION = ImitationConfig(steps=32, rounds=2, epochs=2, batch_size=16)
SMOKE = TrainConfig(
    total_steps=256,
    n_steps=128,
    batch_size=64,
    n_envs=1,
    checkpoint_every=128,
    imitation=TINY_IMITATION,
)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A 32-step DAgger warm start, then a 256-step PPO run (1 env, n_steps 128, batch 64)
    into a checkpoint directory."""
    root = tmp_path_factory.mktemp("train")
    out = train(
        SMOKE,
        EnvConfig(episode_time=1.0),
        root / "ckpt",
        run_dir=root / "run",
        command="pytest",
        progress_bar=False,
    )
    return out, root / "run"


def test_ppo_smoke_training_writes_a_complete_checkpoint(trained):
    out, run = trained
    m = json.loads((out / "manifest.json").read_text())
    assert m["steps"] == 256 and m["command"] == "pytest" and m["seed"] == 0
    assert set(m["files"]) == {"model.zip", "vecnormalize.pkl", "learning_curve.csv"}
    assert m["observation"]["size"] == EnvConfig().obs.size
    assert m["action"]["bounds_m"] == [0.25, 0.25, 0.02]
    rounds = m["imitation"]["rounds"]
    assert [r["runs"] for r in rounds] == ["teacher", "student"] and m["imitation"]["steps"] == 32
    assert all(np.isfinite(r["fit_mse"]) for r in rounds)
    assert (run / "imitation" / "manifest.json").is_file()  # the warm start alone, loadable
    ranges = {"training": [100_000, 2**31 - 1], "validation": [500, 600]}
    for manifest in (m, json.loads((run / "imitation" / "manifest.json").read_text())):
        assert ranges.items() <= manifest["seed_ranges"].items()
    load_policy(run / "imitation")
    with open(out / "learning_curve.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["timesteps"]) for r in rows] == [128, 256]
    assert all(np.isfinite(float(r["rew_prog"])) for r in rows)
    assert (run / "tb").is_dir() and any((run / "checkpoints").glob("step_*"))
    # a few MB: the critic's first layer reads the 2,050 entries of the cell observation
    assert sum(f.stat().st_size for f in out.iterdir()) < 4e6


def test_resume_continues_from_the_last_checkpoint(trained, tmp_path):
    out, run = trained
    run2 = tmp_path / "run"
    shutil.copytree(run, run2)
    with pytest.raises(ConfigError, match="--resume"):
        train(SMOKE, EnvConfig(), tmp_path / "x", run_dir=run2, progress_bar=False)
    cfg = TrainConfig(total_steps=384, n_steps=128, batch_size=64, n_envs=1)  # no re-imitation
    out2 = train(cfg, EnvConfig(), tmp_path / "ckpt2", run2, resume=True, command="again")
    m = json.loads((out2 / "manifest.json").read_text())
    assert m["steps"] == 384 and m["command"] == "pytest" and m["resumed_with"] == ["again"]
    assert m["env_config"]["episode_time"] == 1.0  # the resumed run keeps its env config


def test_a_periodic_checkpoint_exports_to_a_loadable_policy(trained, tmp_path):
    _, run = trained
    source = sorted((run / "checkpoints").glob("step_*"))[-1]
    out = export(source, tmp_path / "exported")
    policy = load_policy(out)
    m = json.loads((out / "manifest.json").read_text())
    assert m["steps"] == int(source.name.split("_")[1]) and m["command"] == "pytest"
    x = np.random.default_rng(0).random((1, EnvConfig().obs.size)).astype(np.float32)
    model = PPO.load(source / "model.zip", device="cpu")
    model.policy.mlp_extractor.hard = True  # deployed, a cell actor takes its best cell
    direct = model.predict(x, deterministic=True)[0]
    np.testing.assert_array_equal(policy.act(x[0]), np.clip(direct[0], -1, 1))
    with pytest.raises(ConfigError, match="exists"):
        export(source, out)
    with pytest.raises(ConfigError, match="not a training checkpoint"):
        export(tmp_path, tmp_path / "other")


def test_save_then_load_gives_identical_deterministic_actions(tmp_path):
    cfg = EnvConfig(episode_time=0.5)
    env = ResidualFootstepEnv(cfg)
    venv = VecNormalize(DummyVecEnv([lambda: env]), gamma=0.985)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, seed=0, device="cpu")
    venv.reset()
    raw = []
    for _ in range(6):  # move the normalisation statistics away from (0, 1)
        venv.step(np.array([venv.action_space.sample()]))
        raw.append(venv.get_original_obs()[0].copy())
    venv.training = False
    expected = [model.predict(venv.normalize_obs(o[None]), deterministic=True)[0][0] for o in raw]
    save_policy(model, venv, tmp_path / "ck", cfg, {"command": "test"})
    policy = load_policy(tmp_path / "ck")
    for o, e in zip(raw, expected, strict=True):
        np.testing.assert_array_equal(policy.act(o), np.clip(e, -1, 1))
    np.testing.assert_array_equal(policy.act(raw[0]), policy.act(raw[0]))
    assert policy.vecnorm.training is False and policy.vecnorm.norm_reward is False


def _without_deploy(out: Path, to: Path) -> Path:
    """A copy of checkpoint ``out`` whose manifest has no deploy switches."""
    shutil.copytree(out, to)
    m = read_manifest(to)
    files = list(m.pop("files"))
    m.pop("format")
    m.pop("deploy", None)
    write_manifest(to, m, files)
    return to


def test_benchmark_trial_runs_exactly_the_training_environment(trained, tmp_path):
    """Same terrain, command and policy: env.step and bench.trial end in the same state
    (without the deploy switches, which training does not use)."""
    out, _ = trained
    assert read_manifest(out)["deploy"] == DEFAULT_DEPLOY  # what policies.train writes
    out = _without_deploy(out, tmp_path / "nodeploy")
    policy = load_policy(out)
    cfg = config_from_dict(
        EnvConfig, {**config_to_dict(policy.env_cfg), "terrain": config_to_dict(TerrainConfig())}
    )
    env = ResidualFootstepEnv(cfg)
    opts = {"terrain": "rough", "difficulty": 0.4, "terrain_seed": 5, "command": (0.4, 0, 0)}
    obs, _ = env.reset(seed=0, options=opts)
    n = 16
    for _ in range(n):
        obs, *_ = env.step(policy.act(obs))
    spec = TrialSpec(planner="residual", terrain="rough", difficulty=0.4, seed=5, vx=0.4)
    spec = TrialSpec(**{**spec.to_dict(), "duration": n * 0.05, "faults": ()})
    seen = {}
    residuals = []

    class Last:
        def start(self, ctx, state):
            pass

        def on_step(self, ctx, state, cmd, plan, tau):
            residuals.append(plan.residual)
            seen["queries"] = seen.get("queries", 0) + plan.counters["policy_queries"]

        def summary(self, ctx, state):
            seen["pos"] = state.pos.copy()
            return {}

    row = run_trial(
        spec, observers=[Last()], planner_factory=lambda s: planner_from_checkpoint(out)
    )
    # no fall, the whole duration (0.8 s is too short to cover 80 % of the commanded distance)
    assert row["outcome"] == "no_progress" and row["duration_s"] == pytest.approx(n * 0.05)
    np.testing.assert_allclose(seen["pos"], env.state.pos, atol=1e-9)
    assert seen["queries"] == n * 5  # one query per 25 ticks, seen on its 5 ticks
    res = np.array(residuals)
    assert np.all(np.abs(res[..., 2]) <= 0.02 + 1e-12)
    # the box, plus for a held swing foothold the Raibert foothold's drift since the hold
    bound = policy.env_cfg.action.scale_xy * np.sqrt(2) + 0.05
    assert np.all(np.hypot(res[..., 0], res[..., 1]) <= bound)


def test_registry_builds_the_residual_planner_with_a_checkpoint(trained):
    out, _ = trained
    p = make_planner("residual", checkpoint=str(out / "manifest.json"))
    assert isinstance(p, ResidualPlanner) and p.policy.directory == out


def test_committed_default_checkpoint_loads():
    p = planner_from_checkpoint()
    assert p.policy.directory == DEFAULT_CHECKPOINT
    assert p.policy.manifest["steps"] >= 10_000
    assert p.cfg.hazard_only and p.cfg.guard_moved_only and p.hazard is not None


def test_bad_deploy_switches_are_a_clear_error(trained, tmp_path):
    out, _ = trained
    for i, deploy in enumerate(({"gate": True}, {"hazard_only": "yes"}, [1])):
        ck = _without_deploy(out, tmp_path / f"d{i}")
        m = json.loads((ck / "manifest.json").read_text())
        m["deploy"] = deploy
        (ck / "manifest.json").write_text(json.dumps(m))
        match = "valid: hazard_only, guard_moved_only" if i == 0 else "deploy"
        _one_line_config_error(lambda ck=ck: load_policy(ck), match)


def test_the_deployed_residual_leaves_safe_ground_to_raibert():
    """Flat ground, pushes at difficulty 0.75 (validation seed 500): every foothold safe, so
    the committed residual (hazard_only, guard_moved_only) walks exactly Raibert's trial."""
    kw = {"terrain": "flat", "difficulty": 0.75, "seed": 500, "duration": 3.0}
    rows = {p: run_trial(TrialSpec(planner=p, **kw)) for p in ("raibert", "residual")}
    for col in ("outcome", "distance_m", "cross_track_max", "vel_err_rms"):
        assert rows["residual"][col] == rows["raibert"][col]


def test_residual_100hz_asks_its_policy_at_every_planner_call():
    """The registered residual_100hz is the committed checkpoint's planner with the policy
    asked every 0.01 s (every planner call) instead of every 0.05 s; nothing else differs."""
    import dataclasses

    from episode.loop import PLAN_EVERY
    from policies.residual import PLAN_PERIOD

    slow, fast = make_planner("residual"), make_planner("residual_100hz")
    assert PLAN_PERIOD == pytest.approx(0.01)
    assert fast.cfg == dataclasses.replace(slow.cfg, policy_dt=PLAN_PERIOD)
    assert fast.policy.directory == slow.policy.directory == DEFAULT_CHECKPOINT
    from episode import Episode
    from planners.raibert import RaibertPlanner

    env = ResidualFootstepEnv(EnvConfig(episode_time=1.0))
    env.reset(seed=0, options={"terrain": "gaps", "difficulty": 0.6})
    ep = Episode(env.terrain, RaibertPlanner(), seed=0, duration=1.0, command=env.command)
    queries = {"slow": 0, "fast": 0}
    for _ in range(10):  # 0.1 s of planner calls
        ctx = ep.context()
        queries["slow"] += slow.plan(ctx).counters["policy_queries"]
        queries["fast"] += fast.plan(ctx).counters["policy_queries"]
        ep.advance(PLAN_EVERY)
    assert queries == {"slow": 2, "fast": 10}


def _one_line_config_error(fn, match):
    with pytest.raises(ConfigError, match=match) as exc:
        fn()
    assert "\n" not in str(exc.value)


def test_missing_checkpoint_is_a_clear_error(trained, tmp_path):
    _one_line_config_error(lambda: planner_from_checkpoint(tmp_path / "nope"), "no such directory")
    _one_line_config_error(
        lambda: make_planner("residual", checkpoint=str(tmp_path / "nope")), "no such"
    )
    empty = tmp_path / "empty"
    empty.mkdir()
    _one_line_config_error(lambda: planner_from_checkpoint(empty), "no manifest.json")
    out, _ = trained
    ck = tmp_path / "nomodel"
    shutil.copytree(out, ck)
    (ck / "model.zip").unlink()
    _one_line_config_error(lambda: planner_from_checkpoint(ck), "missing model.zip")


def test_hash_mismatch_is_a_clear_error(trained, tmp_path):
    out, _ = trained
    for name in ("model.zip", "vecnormalize.pkl"):
        ck = tmp_path / name
        shutil.copytree(out, ck)
        with open(ck / name, "ab") as fh:
            fh.write(b"\0")
        _one_line_config_error(lambda ck=ck: load_policy(ck), "sha256")


def test_space_mismatch_is_a_clear_error(trained, tmp_path):
    out, _ = trained
    ck = tmp_path / "blind"
    shutil.copytree(out, ck)
    m = json.loads((ck / "manifest.json").read_text())
    m["env_config"]["obs"] = config_to_dict(ObsConfig(terrain=False))
    (ck / "manifest.json").write_text(json.dumps(m))
    _one_line_config_error(lambda: load_policy(ck), "observation space")


def test_env_config_round_trips_through_json():
    cfg = EnvConfig(obs=ObsConfig(terrain=False), episode_time=3.0)
    back = config_from_dict(EnvConfig, json.loads(json.dumps(config_to_dict(cfg))))
    assert back == cfg
    with pytest.raises(ConfigError, match="unknown fields"):
        config_from_dict(EnvConfig, {"bogus": 1})


def test_the_deployed_action_is_predicts_mean_bit_for_bit() -> None:
    """ResidualPolicy's lean path (the actor's mean by the same network calls, traced)
    returns what stable-baselines3's deterministic predict returns, on observations across
    the box, from the first call on, and again after the extractor's deployment switch
    flips (the trace is remade)."""
    policy = load_policy()
    rng = np.random.default_rng(4)
    shape = policy.model.policy.observation_space.shape
    extractor = policy.model.policy.mlp_extractor
    deployed = extractor.hard
    try:
        for n in range(90):
            extractor.hard = deployed if n < 60 else not deployed  # the trace follows it
            x = rng.normal(0.0, 1.0 + 2.0 * (n % 3), (1, *shape)).astype(np.float32)
            a = policy._mean_action(x)
            b, _ = policy.model.predict(x, deterministic=True)
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
            assert policy._traced is not None and policy._traced[0] == extractor.hard
    finally:
        extractor.hard = deployed


def test_the_keep_safe_deploy_switch_reaches_the_planner(trained, tmp_path):
    out, _ = trained
    to = tmp_path / "keep"
    shutil.copytree(out, to)
    m = read_manifest(to)
    files = list(m.pop("files"))
    m.pop("format")
    m["deploy"] = {**m["deploy"], "keep_safe": True}
    write_manifest(to, m, files)
    planner = planner_from_checkpoint(to)
    assert planner.cfg.keep_safe and planner.keep is not None and planner.hazard is not None
    assert not planner_from_checkpoint(out).cfg.keep_safe  # what policies.train writes
