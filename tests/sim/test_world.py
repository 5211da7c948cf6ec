"""The simulated world: standing under a joint PD, state readout, divergence never hidden."""

import numpy as np
import pytest

from sim.robot import load_pinocchio
from sim.terrain_families import make_terrain
from sim.world import World, has_fallen


def _pd_stand(world: World, seconds: float, kp: float = 60.0, kd: float = 2.0):
    q_des = np.tile(world.robot.desc.stand_q, 4)
    state = world.reset()
    lowest = state.pos[2]
    for _ in range(int(seconds / world.dt)):
        tau = kp * (q_des - state.q) - kd * state.dq
        world.step(tau)
        state = world.state()
        lowest = min(lowest, state.pos[2])
        assert not world.diverged
        assert not has_fallen(state, world.terrain)
    return state, lowest


@pytest.mark.parametrize("terrain, difficulty", [("flat", 0.0), ("rough", 0.5)])
def test_joint_pd_holds_a_stand_for_5_s(terrain, difficulty):
    world = World(make_terrain(terrain, difficulty, 0))
    state, lowest = _pd_stand(world, 5.0)
    ground = float(world.terrain.height(state.pos[0], state.pos[1]))
    assert state.pos[2] - ground > 0.2 and lowest - ground > 0.18
    assert state.foot_contact.all() and not state.nonfoot_contact
    assert np.abs(state.rpy[0:2]).max() < 0.1
    # Standing still: the feet carry the weight, vertically.
    mg = world.robot.mass * 9.81
    assert state.foot_force[:, 2].sum() == pytest.approx(mg, rel=0.02)
    assert np.abs(state.foot_force[:, 0:2].sum(axis=0)).max() < 0.05 * mg


def test_state_matches_pinocchio_and_mujoco_names():
    world = World(make_terrain("flat", 0.0, 0))
    state = world.reset()
    robot = load_pinocchio("go2")
    assert np.allclose(state.q, np.tile(robot.desc.stand_q, 4))
    # Quaternion conventions: MuJoCo (w, x, y, z) -> Pinocchio (x, y, z, w).
    assert np.allclose(state.q_pin[3:7], [*state.quat[1:4], state.quat[0]])
    assert np.allclose(state.R, np.eye(3)) and state.foot_pos.shape == (4, 3)
    # Left feet (FL, RL) at +y, front feet (FL, FR) at +x.
    assert state.foot_pos[0, 1] > 0 and state.foot_pos[2, 1] > 0 and state.foot_pos[1, 1] < 0
    assert state.foot_pos[0, 0] > 0 and state.foot_pos[3, 0] < 0


def test_divergence_is_reported_not_reset():
    world = World(make_terrain("flat", 0.0, 0))
    world.reset()
    world.data.qvel[6] = 1e12  # a blown-up joint velocity
    world.step(np.zeros(12))
    assert world.diverged
    # MuJoCo's autoreset is disabled: the bad state is still there, not a fresh stand.
    assert not np.isfinite(world.data.qvel).all() or np.abs(world.data.qvel).max() > 1e6


def test_nan_torque_marks_divergence():
    world = World(make_terrain("flat", 0.0, 0))
    world.reset()
    world.step(np.full(12, np.nan))
    assert world.diverged


def test_trunk_on_the_ground_is_a_fall():
    world = World(make_terrain("flat", 0.0, 0))
    state = world.reset()
    for _ in range(400):  # no torque: the robot collapses onto its belly
        world.step(np.zeros(12))
        state = world.state()
    assert has_fallen(state, world.terrain) and not world.diverged
