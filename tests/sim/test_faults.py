"""Tests of sim.faults and World's friction patch: each fault does to the physics what it says."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim.exceptions import ConfigError
from sim.faults import (
    FAULTS,
    Course,
    FaultInjector,
    Ice,
    JointFault,
    Push,
    check_fault_names,
    draw_faults,
)
from sim.robot import LEGS
from sim.terrain_families import TerrainConfig, make_terrain
from sim.world import FrictionPatch, World

COURSE = Course((0.0, 0.0), (-1.5, 12.5, -2.0, 2.0))


@pytest.fixture(scope="module")
def flat():
    return make_terrain("flat", 0.0, 0, TerrainConfig())


def _rng_for(seed: int):
    def rng(stream: str) -> np.random.Generator:
        return np.random.default_rng([seed, sum(map(ord, stream))])

    return rng


def _pd(world: World, q0: np.ndarray, state) -> np.ndarray:
    """Stiff joint PD to the stand pose: a controller that gives every joint a torque."""
    return 60.0 * (q0 - state.q) - 2.0 * state.dq


def _stand(world: World, injector: FaultInjector, ticks: int, record=None):
    state = world.state()
    q0 = state.q.copy()
    injector.start(world)
    for _ in range(ticks):
        tau = injector.apply(world, state, _pd(world, q0, state))
        world.step(tau)
        state = world.state()
        if record is not None:
            record(world, state)
    return state


def test_unknown_or_repeated_fault_names_list_the_valid_ones():
    with pytest.raises(ConfigError, match="valid faults: hip_loss, thigh_loss, calf_loss"):
        check_fault_names(["calf_loss", "lava"])
    with pytest.raises(ConfigError, match="listed twice"):
        check_fault_names(["push", "push"])
    assert {"calf_loss", "thigh_weak", "hip_lock", "push", "ice"} <= set(FAULTS)


def test_draws_are_reproducible_and_within_the_scenario_ranges():
    names = ("calf_loss", "thigh_weak", "hip_lock", "push", "ice")
    for seed in range(20):
        a = draw_faults(names, _rng_for(seed), COURSE)
        assert a == draw_faults(names, _rng_for(seed), COURSE)
        calf, thigh, hip, push, ice = a
        assert calf.joint == "calf" and calf.mode == "zero" and 4.0 <= calf.time <= 8.0
        assert calf.leg in LEGS and thigh.mode == "weak" and thigh.scale == 0.3
        assert hip.joint == "hip" and hip.mode == "lock"
        assert 60.0 <= math.hypot(*push.force[0:2]) <= 120.0 and push.force[2] == 0.0
        assert 0.1 <= push.duration <= 0.2 and 3.0 <= push.time <= 10.0
        p = ice.patch
        assert p.mu == 0.1 and 1.0 <= p.xmax - p.xmin <= 2.0 and 1.5 <= p.xmin <= 3.0
        assert (p.ymin, p.ymax) == (-2.0, 2.0)
    legs = {draw_faults(["calf_loss"], _rng_for(s), COURSE)[0].leg for s in range(40)}
    assert legs == set(LEGS)


def test_zero_torque_removes_that_joints_torque_from_the_applied_control(flat):
    world = World(flat)
    world.reset()
    fault = JointFault("calf_loss", "RL", "calf", "zero", time=0.1)
    act = world.index.act
    j = fault.index
    seen = {"before": [], "after": []}

    def record(w, state):
        key = "after" if state.t > 0.1 + 1e-9 else "before"
        seen[key].append((w.data.ctrl[act].copy(), w.data.actuator_force[act].copy()))

    _stand(world, FaultInjector([fault], world.dt), 150, record)
    before = np.array([c for c, _ in seen["before"]])
    ctrl = np.array([c for c, _ in seen["after"]])
    force = np.array([f for _, f in seen["after"]])
    assert np.abs(before[10:, j]).max() > 1.0  # the calf carried load before the fault
    assert np.all(ctrl[:, j] == 0.0) and np.all(force[:, j] == 0.0)
    others = np.delete(np.arange(12), j)
    assert np.all(ctrl[:, others] != 0.0) and np.all(force[:, others] != 0.0)


def test_weak_motor_keeps_its_fraction_of_the_command(flat):
    world = World(flat)
    state = world.reset()
    fault = JointFault("thigh_weak", "FL", "thigh", "weak", time=0.0, scale=0.3)
    inj = FaultInjector([fault], world.dt)
    tau = np.linspace(-30.0, 30.0, 12)
    out = inj.apply(world, state, tau)
    j = fault.index
    limit = world.index.ctrl_limit[j]
    assert out[j] == pytest.approx(0.3 * np.clip(tau[j], -limit, limit))
    assert np.array_equal(np.delete(out, j), np.delete(tau, j))
    assert inj.capacity()[j] == 0.3 and inj.onsets == {"thigh_weak": 0.0}


def _knee_drift(flat, mode: str) -> float:
    world = World(flat)
    world.reset()
    fault = JointFault("calf_x", "RL", "calf", mode, time=0.3)
    qadr = world.index.qpos[fault.index]
    angles = []

    def record(w, state):
        if state.t >= 0.3:
            angles.append(float(w.data.qpos[qadr]))

    _stand(world, FaultInjector([fault], world.dt), 400, record)
    return float(np.abs(np.array(angles) - angles[0]).max())


def test_locked_joint_holds_its_angle_where_a_lost_one_folds(flat):
    locked, lost = _knee_drift(flat, "lock"), _knee_drift(flat, "zero")
    assert locked < 0.02
    assert lost > 10 * locked and lost > 0.2


def test_push_applies_the_stated_impulse_in_zero_gravity(flat):
    world = World(flat)
    world.model.opt.gravity[:] = 0.0
    world.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    world.reset()
    push = draw_faults(["push"], _rng_for(3), COURSE)[0]
    push = Push(push.name, push.force, time=0.05, duration=push.duration)
    inj = FaultInjector([push], world.dt)
    m, d, base = world.model, world.data, world.index.base_body
    mass = float(m.body_subtreemass[base])

    def momentum() -> np.ndarray:
        mujoco.mj_subtreeVel(m, d)
        return mass * d.subtree_linvel[base].copy()

    p0 = momentum()
    state = world.state()
    n = int(round((push.time + push.duration + 0.1) / world.dt))
    for _ in range(n):
        world.step(inj.apply(world, state, np.zeros(12)))
        state = world.state()
    dp = momentum() - p0
    stated = push.impulse(world.dt)
    assert np.linalg.norm(dp - stated) < 0.05 * np.linalg.norm(stated)
    assert np.linalg.norm(dp - stated) < 1e-3 * np.linalg.norm(stated)  # nothing else acts
    assert np.all(d.xfrc_applied == 0.0)  # cleared after its ticks
    assert f"{np.linalg.norm(stated):.1f} N s" in push.describe(world.dt)


def _slide(flat, patch: FrictionPatch | None, force: float = 40.0):
    """(qpos at the end, mean foot displacement along x under a push from 0.5 s on [m])."""
    world = World(flat)
    state = world.reset()
    q0 = state.q.copy()
    world.set_friction_patch(patch)
    for k in range(500):
        if k == 250:
            world.apply_base_force(np.array([force, 0.0, 0.0]))
            feet = state.foot_pos.copy()
        world.step(_pd(world, q0, state))
        state = world.state()
    return world.data.qpos.copy(), float((state.foot_pos - feet)[:, 0].mean())


def test_friction_patch_changes_only_what_it_covers(flat):
    base, base_slip = _slide(flat, None)
    # a patch with the model's own friction, or one nowhere near: bit-identical physics
    assert np.array_equal(_slide(flat, FrictionPatch(-1, 1, -1, 1, 0.8))[0], base)
    assert np.array_equal(_slide(flat, FrictionPatch(3, 4, -1, 1, 0.1))[0], base)
    # ice under the robot: the same push makes the feet slide
    _, ice_slip = _slide(flat, FrictionPatch(-1, 1, -1, 1, 0.05))
    assert ice_slip > 0.1 and ice_slip > 5 * abs(base_slip)


def test_friction_patch_edits_the_contacts_inside_it_only(flat):
    world = World(flat)
    state = world.reset()
    q0 = state.q.copy()
    for _ in range(100):
        world.step(_pd(world, q0, state))
        state = world.state()
    world.set_friction_patch(FrictionPatch(0.0, 1.0, -1.0, 1.0, 0.1))  # front feet only
    for _ in range(5):
        world.step(_pd(world, q0, state))
        state = world.state()
    d = world.data
    x = d.contact.pos[: d.ncon, 0]
    mu = d.contact.friction[: d.ncon, 0]
    assert (x > 0).any() and (x < 0).any()
    assert np.all(mu[x > 0] == 0.1) and np.all(mu[x < 0] == 0.8)
    assert np.all(d.contact.mu[: d.ncon][x > 0] == 0.1)


def test_ice_takes_effect_when_a_foot_in_contact_stands_on_it(flat):
    world = World(flat)
    world.reset()
    ice = Ice("ice", FrictionPatch(0.1, 2.0, -2.0, 2.0, 0.1))  # under the front feet
    inj = FaultInjector([ice], world.dt)
    state = _stand(world, inj, 60)
    assert world.friction_patch == ice.patch
    assert "ice" in inj.onsets and 0.0 < inj.onsets["ice"] < state.t
    mu = inj.friction_at(np.array([0.0, 0.5]), np.array([0.0, 0.0]), 0.8)
    assert mu.tolist() == [0.8, 0.1]
