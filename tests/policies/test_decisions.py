"""policies.decisions: how far training moved a cell actor's deployed decisions."""

import numpy as np
import pytest

from policies.decisions import compare, main, score_margins


def test_score_margins_of_constructed_scores():
    scores = np.array([[3.0, 1.0, 0.0], [5.0, 5.0, -1.0], [0.0, 50.0, 0.0]])
    gap, pmax = score_margins(scores)
    np.testing.assert_allclose(gap, [2.0, 0.0, 50.0])
    e = np.exp([0.0, -2.0, -3.0])
    np.testing.assert_allclose(pmax[0], 1.0 / e.sum())
    np.testing.assert_allclose(pmax[1], 1.0 / (2.0 + np.exp(-6.0)))
    assert pmax[2] == pytest.approx(1.0, abs=1e-20)


def test_compare_counts_the_legs_whose_xy_differs_or_moves():
    def base(obs: np.ndarray) -> np.ndarray:
        return np.zeros(12)

    def later(obs: np.ndarray) -> np.ndarray:
        a = np.zeros((4, 3))
        a[1, 0] = obs[0]  # leg FR moves by the observation's first entry
        a[:, 2] = 0.3  # z alone is not an x-y decision
        return a.ravel()

    states = [np.array([0.0]), np.array([0.2]), np.array([-0.5])]
    assert compare(base, later, states) == {
        "legs": 12, "differ": 2, "moved_base": 0, "moved_later": 2,
    }  # fmt: skip
    assert compare(later, later, states)["differ"] == 0


def test_the_shipped_checkpoint_against_itself_differs_nowhere(capsys):
    import json

    from policies.residual import DEFAULT_CHECKPOINT

    ck = str(DEFAULT_CHECKPOINT)
    assert main([ck, ck, "--families", "stones", "--episodes", "1", "--steps", "4"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["legs"] > 0 and out["differ"] == 0
    assert 0.0 <= out["soft_share"] <= 1.0 and out["margin_median"] > 0.0


@pytest.mark.parametrize("args", [["--families", "lava"], ["--episodes", "0"], ["--seed", "-1"]])
def test_bad_input_is_a_one_line_error(args, capsys, tmp_path):
    assert main([str(tmp_path), str(tmp_path), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "valid families" in err


def test_a_missing_checkpoint_is_a_one_line_error(capsys, tmp_path):
    assert main([str(tmp_path / "none"), str(tmp_path / "none")]) == 2
    assert capsys.readouterr().err.startswith("error:")


def test_the_initial_rule_is_the_actor_with_its_learned_terms_reset():
    import torch

    from policies.cellnet import PRIOR
    from policies.decisions import initial_rule
    from policies.residual import load_policy

    shipped = load_policy()
    rule = initial_rule(shipped)
    ex, ex0 = rule.model.policy.mlp_extractor, shipped.model.policy.mlp_extractor
    assert ex.dist_cost.item() == PRIOR["dist"] and ex.safe_gain.item() == PRIOR["safe"]
    assert (
        torch.count_nonzero(ex.conv[-1].weight) == 0 and torch.count_nonzero(ex.z_head.weight) == 0
    )
    assert torch.count_nonzero(ex0.conv[-1].weight) > 0  # the shipped actor is untouched
    obs = np.zeros(shipped.model.observation_space.shape, dtype=np.float32)
    assert np.all(rule.act(obs).reshape(4, 3)[:, 2] == 0.0)  # the initial z head gives 0
