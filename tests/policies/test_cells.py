"""The candidate cells: the teacher's rule on constructed masks, and the label as a function
of what the policy observes."""

import numpy as np
import pytest

from policies.cellnet import cell_actions
from policies.cells import CellConfig, CellGrid
from policies.env import EnvConfig, ResidualFootstepEnv
from sim.exceptions import ConfigError

GRID = CellGrid()  # 13 x 13 at 4 cm, disk 0.25 m
N = GRID.cfg.n


def _cell(ix: int, iy: int) -> int:
    """Index of the cell ix columns forward and iy rows left of the centre."""
    return (N // 2 + iy) * N + (N // 2 + ix)


def _masks(safe_cells: list[list[int]], feasible: bool = True) -> tuple[np.ndarray, np.ndarray]:
    safe = np.zeros((4, GRID.size), dtype=bool)
    for leg, cells in enumerate(safe_cells):
        safe[leg, cells] = True
    return safe, np.full((4, GRID.size), feasible)


def test_nearest_safe_cell_wins_and_a_safe_centre_stays():
    safe, feas = _masks(
        [
            [GRID.centre, _cell(1, 0)],  # centre safe: stay
            [_cell(3, 0), _cell(0, 2)],  # 2 cells left beats 3 forward
            [_cell(-1, -1), _cell(2, 2)],  # the diagonal neighbour
            [],  # nothing safe: not found
        ]
    )
    k, found, masked = GRID.choose(safe, feas)
    assert list(k[:3]) == [GRID.centre, _cell(0, 2), _cell(-1, -1)]
    assert list(found) == [True, True, True, False] and not masked.any()


def test_ties_go_forward_then_outward():
    # forward and backward at the same distance: forward; left and right: outward
    safe, feas = _masks(
        [[_cell(-2, 0), _cell(2, 0)], [_cell(0, 2), _cell(0, -2)]] * 2
    )  # FL, FR, RL, RR
    k, _, _ = GRID.choose(safe, feas)
    assert k[0] == _cell(2, 0) and k[2] == _cell(2, 0)
    assert k[1] == _cell(0, -2)  # FR: outward is heading -y
    safe, feas = _masks([[_cell(0, 2), _cell(0, -2)]] * 4)
    k, _, _ = GRID.choose(safe, feas)
    assert list(k) == [_cell(0, 2), _cell(0, -2), _cell(0, 2), _cell(0, -2)]


def test_feasible_cells_first_then_any_safe_one():
    safe, feas = _masks([[_cell(1, 0), _cell(3, 0)]] * 4)
    feas[:, _cell(1, 0)] = False
    feas[3, :] = False
    k, found, masked = GRID.choose(safe, feas)
    assert list(k) == [_cell(3, 0)] * 3 + [_cell(1, 0)]
    assert found.all() and list(masked) == [True, True, True, False]
    safe, feas = _masks([[_cell(6, 2)]] * 4)  # outside the 0.25 m disk: never chosen
    assert not GRID.choose(safe, feas)[1].any()


def test_cell_actions_are_the_action_onto_each_cell():
    env_cfg = EnvConfig()
    acts = cell_actions(N, GRID.cfg.res, env_cfg.action.scale_xy, env_cfg.action.deadband)
    for k in range(GRID.size):
        a = np.zeros((4, 3))
        a[:, 0:2] = acts[k]
        res = env_cfg.action.residual(a.ravel(), 0.0)
        np.testing.assert_allclose(res[:, 0:2], np.tile(GRID.offsets[k], (4, 1)), atol=1e-12)
    assert np.all(acts[GRID.centre] == 0.0)
    with pytest.raises(ConfigError):
        CellConfig(n=12)


def test_the_teacher_label_is_the_rule_applied_to_the_observation():
    """Walking onto stones, the labels of the legs the teacher moves are the actions onto the
    cells the grid's rule picks from the safe and feasible masks the policy observes (all
    but the few that the guards then clamp toward the hip)."""
    env = ResidualFootstepEnv(EnvConfig(episode_time=3.0))
    obs, _ = env.reset(
        seed=0, options={"terrain": "stones", "difficulty": 0.6, "command": (0.5, 0.0, 0.0)}
    )
    o = env.cfg.obs
    grid = o.cell_grid()
    acts = cell_actions(grid.cfg.n, grid.cfg.res, env.cfg.action.scale_xy, env.cfg.action.deadband)
    checked, same = 0, 0
    for _ in range(40):
        label = env.teacher_action().reshape(4, 3)
        live = env.label_mask().reshape(4, 3)[:, 0] > 0
        maps = obs[o.layout["patches"]].reshape(4, o.channels, grid.size)
        cell, found, _ = grid.choose(maps[:, 1] > 0.5, maps[:, 2] > 0.5)
        for leg in np.flatnonzero(live & found & np.any(label[:, 0:2] != 0.0, axis=1)):
            same += bool(np.abs(label[leg, 0:2] - acts[cell[leg]]).max() < 1e-3)
            checked += 1
        obs, _, term, trunc, _ = env.step(label.ravel())
        if term or trunc:
            break
    assert checked >= 5 and same >= 0.8 * checked, (same, checked)
