"""The imitation diagnosis's predictors on constructed data, and its bad input."""

import numpy as np

from policies import diagnose
from policies.env_config import EnvConfig


def test_knn_recovers_a_label_that_is_a_function_of_the_input_and_not_one_that_is_not():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, size=(400, 3)).astype(np.float32)
    y = np.stack([np.sign(x[:, 0]), x[:, 1] ** 2, np.zeros(400)], axis=1).astype(np.float32)
    pred = diagnose.knn_predict(x[:300], y[:300], x[300:], k=1)
    err = np.mean((pred - y[300:]) ** 2, axis=0)
    var = np.var(y[300:], axis=0)
    assert err[0] < 0.15 * var[0] and err[1] < 0.3 * var[1] and err[2] == 0.0
    noise = rng.standard_normal((400, 1)).astype(np.float32)  # a label the input cannot give
    pred = diagnose.knn_predict(x[:300], noise[:300], x[300:], k=5)
    assert np.mean((pred - noise[300:]) ** 2) > 0.8 * np.var(noise[300:])


def test_leg_views_give_each_leg_its_own_patch():
    cfg = EnvConfig()
    n = 5
    obs = np.zeros((n, cfg.obs.size), dtype=np.float32)
    lay = cfg.obs.layout
    k = cfg.obs.channels * cfg.obs.patch_n**2  # the leg's maps: heights, safe, feasible
    patches = np.arange(4 * k, dtype=np.float32)
    obs[:, lay["patches"]] = patches
    fine = np.full((n, 4, diagnose.FINE_N**2), 7.0, dtype=np.float32)
    coarse, fine_view = diagnose.leg_views({"obs": obs, "fine": fine}, cfg)
    n_common = cfg.obs.size - 4 * k
    assert coarse.shape == (n, 4, n_common + 4 + k)
    assert fine_view.shape == (n, 4, n_common + 4 + diagnose.FINE_N**2)
    for leg in range(4):
        assert np.array_equal(coarse[0, leg, n_common + 4 :], patches[leg * k : (leg + 1) * k])
        assert coarse[0, leg, n_common + leg] == 1.0  # the leg's one-hot
    assert (fine_view[:, :, n_common + 4 :] == 7.0).all()


def test_unknown_family_is_one_line_exit_2(capsys):
    assert diagnose.main(["--family", "moon", "--steps", "5"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "stones" in err and "moon" in err


def test_analytic_rule_reads_the_masks_of_the_observation():
    """One safe cell two cells forward of leg 1's nominal foothold, leg 0's centre safe:
    the rule's action moves leg 1 by 8 cm forward and leaves the others."""
    cfg = EnvConfig()
    o = cfg.obs
    grid = o.cell_grid()
    n = grid.cfg.n
    maps = np.zeros((4, o.channels, grid.size), dtype=np.float32)
    maps[:, 2] = 1.0  # feasible everywhere
    maps[0, 1, grid.centre] = 1.0
    maps[1, 1, grid.centre + 2] = 1.0  # row-major: +2 columns is 2 cells along heading x
    obs = np.zeros((1, o.size), dtype=np.float32)
    obs[0, o.layout["patches"]] = maps.ravel()
    a = diagnose.analytic_predict(obs, cfg).reshape(4, 3)
    res = cfg.action.residual(a.ravel(), 0.0)
    np.testing.assert_allclose(res[:, 0:2], [[0, 0], [2 * grid.cfg.res, 0], [0, 0], [0, 0]])
    assert n == 13


def test_unknown_driver_is_one_line_exit_2(capsys):
    assert diagnose.main(["--driver", "robot"]) == 2
    assert "valid: teacher, student" in capsys.readouterr().err


def test_a_driver_chooses_the_actions_and_the_teacher_still_labels():
    """Driven by a zero action (the prior alone), the states differ from the teacher's own
    trajectory, while every state carries the teacher's label."""
    seen = []

    def zero(obs):
        seen.append(obs)
        return np.zeros(12, dtype=np.float32)

    data = diagnose.collect("gaps", 6, (0.6, 0.6), 0, fine_n=3, fine_half=0.04, driver=zero)
    assert len(seen) == 6 and data["label"].shape == (6, 12)
    np.testing.assert_array_equal(np.asarray(seen), data["obs"])
