"""The residual-policy environment: real stack, finite on every terrain, API checkers,
support checks that leave a normal trot alone, curriculum and action bounds."""

import math
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import bench.trial as trial
from policies.env import (
    PLAN_EVERY,
    ActionConfig,
    Curriculum,
    EnvConfig,
    ResidualFootstepEnv,
    Stage,
    TerminationConfig,
)
from policies.features import ObsConfig
from sim.exceptions import ConfigError
from sim.terrain_families import TERRAINS

SHORT = EnvConfig(episode_time=1.0)


@pytest.fixture(scope="module")
def env():
    return ResidualFootstepEnv(SHORT)


@pytest.mark.parametrize("family", list(TERRAINS))
def test_reset_and_step_are_finite_on_every_family(env, family):
    obs, info = env.reset(seed=3, options={"terrain": family, "difficulty": 1.0})
    assert info["terrain"] == family and info["terrain_seed"] >= 100_000
    assert env.observation_space.contains(obs) and np.all(np.isfinite(obs))
    env.action_space.seed(3)
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        assert math.isfinite(reward)
        terms = info["reward_terms"]
        assert set(terms) == {"prog", "track", "stab", "res", "coll", "alive", "foot"}
        assert reward == pytest.approx(sum(terms.values()))
        assert np.all(np.isfinite(info["residual"]))
        if terminated or truncated:
            break


def _no_user_warnings(check) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check()
    assert not [str(w.message) for w in caught if issubclass(w.category, UserWarning)]


def test_gymnasium_env_checker_passes(env):
    _no_user_warnings(lambda: gym_check_env(env, skip_render_check=True))


def test_sb3_env_checker_passes(env):
    _no_user_warnings(lambda: sb3_check_env(env, warn=True))


def test_observation_layout_and_blind_variant():
    cfg = ObsConfig()
    assert cfg.size == 14 + 8 + 4 * 81 == 346
    assert [(k, s.stop - s.start) for k, s in cfg.layout.items()] == [
        ("vel", 2),
        ("yaw", 2),
        ("goal", 2),
        ("feet", 8),
        ("phase", 8),
        ("patches", 324),
    ]
    blind = ResidualFootstepEnv(EnvConfig(obs=ObsConfig(terrain=False), episode_time=0.5))
    obs, _ = blind.reset(seed=0, options={"terrain": "stones", "difficulty": 0.5})
    assert obs.shape == (22,)
    lay = ObsConfig().layout
    yaw = blind.state.rpy[2]  # the seeded start heading, within sim.start.START_YAW of +x
    assert abs(yaw) <= 0.1 and obs[lay["yaw"]] == pytest.approx(
        [np.sin(yaw), np.cos(yaw)], abs=1e-3
    )
    assert obs[lay["goal"]][0] > 0.9  # commanded mostly forward


def test_normal_trot_triggers_no_support_termination():
    """Raibert + guards (zero residual) trotting 3 s on flat: no termination of any kind."""
    env = ResidualFootstepEnv(EnvConfig(episode_time=3.0))
    env.reset(seed=0, options={"terrain": "flat", "difficulty": 0.0, "command": (0.5, 0, 0)})
    stab = []
    for _ in range(60):
        _, _, terminated, truncated, info = env.step(np.zeros(12))
        stab.append(info["reward_terms"]["stab"])
        assert not terminated, info["termination"]
        if truncated:
            break
    assert info["termination"] == "time_limit"
    assert env.state.pos[0] > 1.0
    assert np.mean(stab) > -0.5 * env.cfg.reward.w_stab  # margin mostly within 2.5 cm


def test_support_checks_apply_only_where_they_make_sense(env):
    env.reset(seed=0, options={"terrain": "flat", "difficulty": 0.0})
    feet = np.array(
        [[0.19, 0.14, 0.02], [0.19, -0.14, 0.02], [-0.19, 0.14, 0.02], [-0.19, -0.14, 0.02]]
    )

    def check(contact, com=(0.0, 0.0), foot_pos=feet):
        st = SimpleNamespace(foot_pos=foot_pos, foot_contact=np.array(contact), com=np.array(com))
        return env._support_checks(st)[0]

    assert check([True, False, False, True]) == ""  # trot diagonal: a segment, fine
    assert check([True, False, False, True], com=(0.0, 0.8)) == "support_margin"
    assert check([True, False, False, False], com=(0.0, 0.8)) == ""  # one foot: no polygon
    # three feet almost on a line: area collapse (only checked with >= 3 feet in contact)
    sliver = np.array([[0.19, 0.14, 0.0], [0.0, 0.005, 0.0], [-0.19, -0.14, 0.0], [0.0, 0.4, 0.0]])
    assert check([True, True, True, False], foot_pos=sliver) == "support_area"
    assert check([True, False, True, False], foot_pos=sliver) == ""
    close = feet.copy()
    close[2, 0:2] = close[0, 0:2] - [0.02, 0.0]
    assert check([True, False, False, True], foot_pos=close) == "support_edge"


def test_fall_checks_equal_the_benchmark():
    tc = TerminationConfig()
    assert tc.min_base_clearance == trial.MIN_BASE_CLEARANCE
    assert tc.max_tilt == trial.MAX_TILT
    assert tc.solver_failure_ticks == trial.SOLVER_FAILURE_TICKS
    assert PLAN_EVERY == trial.PLAN_EVERY


def test_curriculum_starts_where_the_prior_fails_with_training_seeds():
    cur = Curriculum()
    rng = np.random.default_rng(0)
    early = [cur.draw(0.0, rng) for _ in range(50)]
    assert {f for f, _, _ in early} <= {"rough", "stones", "gaps"}
    assert sum(f in ("stones", "gaps") for f, _, _ in early) > 25
    assert max(d for _, d, _ in early) <= 0.6
    late = {cur.draw(0.99, rng)[0] for _ in range(200)}
    assert late == set(TERRAINS) - {"mixed"}  # the shipped curriculum predates `mixed`
    assert min(s for _, _, s in early) >= 100_000
    a = [Curriculum().draw(0.5, np.random.default_rng(7)) for _ in range(2)]
    assert a[0] == a[1]
    with pytest.raises(ConfigError):
        Curriculum(stages=(Stage(1.0, ("lava",), (1.0,), (0.0, 1.0)),))
    with pytest.raises(ConfigError):
        Curriculum(seed_low=5)


def test_action_bounds_and_heading_frame():
    ac = ActionConfig(scale_xy=0.05, scale_z=0.02)
    r = ac.residual(np.ones(12), yaw=0.0)
    assert r == pytest.approx(np.tile([0.05, 0.05, 0.02], (4, 1)))
    r = ac.residual(np.tile([1.0, 0.0, -1.0], 4), yaw=math.pi / 2)
    assert r == pytest.approx(np.tile([0.0, 0.05, -0.02], (4, 1)), abs=1e-12)
    assert ac.residual(10 * np.ones(12), 0.0).max() == pytest.approx(0.05)  # clipped


def test_foothold_term_penalises_swing_feet_over_holes_only():
    """Zero residual: the foot term is 0 on flat ground and < 0 once Raibert's swing
    footholds reach the gaps between stepping stones."""
    env = ResidualFootstepEnv(EnvConfig(episode_time=2.0))
    zero = np.zeros(12)
    env.reset(seed=0, options={"terrain": "flat", "difficulty": 0.0, "command": (0.5, 0, 0)})
    flat = [env.step(zero)[4]["reward_terms"]["foot"] for _ in range(10)]
    assert all(f == 0.0 for f in flat)
    env.reset(seed=0, options={"terrain": "stones", "difficulty": 0.8, "command": (0.5, 0, 0)})
    stones = []
    for _ in range(40):
        _, _, terminated, truncated, info = env.step(zero)
        stones.append(info["reward_terms"]["foot"])
        if terminated or truncated:
            break
    assert min(stones) < -0.1 and max(stones) <= 0.0


def test_pushes_in_training_are_the_benchmarks_push_train():
    """With EnvConfig.pushes a flat episode at 0.75 is pushed as the benchmark's flat trials
    are (22.5 N s lateral every ~2 s): the base's lateral speed jumps; without, it does not."""
    opts = {"terrain": "flat", "difficulty": 0.75, "terrain_seed": 100_001, "command": (0.4, 0, 0)}
    peaks = {}
    for pushes in (False, True):
        e = ResidualFootstepEnv(EnvConfig(episode_time=3.0, pushes=pushes))
        _, info = e.reset(seed=3, options=opts)
        assert info["pushes"] == (1 if pushes else 0)  # one push before 3 s
        vy = []
        for _ in range(55):
            _, _, term, trunc, _ = e.step(np.zeros(12))
            st = e.state
            c, s = math.cos(st.rpy[2]), math.sin(st.rpy[2])
            vy.append(abs(-s * st.vel[0] + c * st.vel[1]))
            if term or trunc:
                break
        peaks[pushes] = max(vy)
    assert peaks[False] < 0.3 < peaks[True]
