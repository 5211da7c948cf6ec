"""The terrain's vertical load: the vectorised decode equals mj_contactForce, and its impulse
moves the momentum."""

import math

import mujoco
import numpy as np
import pytest

from sim.terrain_families import make_terrain
from sim.terrain_load import terrain_load
from sim.world import World


def _by_contact_force(world: World) -> tuple[float, float, float, float]:
    """The same sums, contact by contact with mj_contactForce (the definition)."""
    m, d, tg = world.model, world.data, world.terrain_geom
    f6 = np.zeros(6)
    out = [0.0, 0.0, 0.0, 0.0]
    for i in range(d.ncon):
        c = d.contact[i]
        if (c.geom1 == tg) == (c.geom2 == tg):
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        world_f = c.frame.reshape(3, 3).T @ f6[0:3]
        fz = world_f[2] if c.geom1 == tg else -world_f[2]
        if fz > 0.0:
            out[0] += fz
            for k in range(3):
                out[k + 1] += fz * c.pos[k]
    return tuple(out)


def _stand_torque(world: World, state) -> np.ndarray:
    q_des = np.tile(world.robot.desc.stand_q, 4)
    return 60.0 * (q_des - state.q) - 2.0 * state.dq


def test_decode_matches_mj_contact_force_on_rough_ground():
    world = World(make_terrain("rough", 0.6, 3))
    state = world.reset()
    checked = 0
    for k in range(400):
        world.step(_stand_torque(world, state))
        state = world.state()
        if k % 20 == 19:
            # a full forward pass: constraint forces that belong to the contact list
            mujoco.mj_forward(world.model, world.data)
            got = terrain_load(world.model, world.data, world.terrain_geom)
            want = _by_contact_force(world)
            assert got == pytest.approx(want, rel=1e-9, abs=1e-9)
            checked += got[0] > 0.0
    assert checked >= 15
    # standing: the feet carry the weight and the COP lies under the robot
    fz, sx, sy, _ = got
    assert fz == pytest.approx(world.robot.mass * 9.81, rel=0.03)
    feet = state.foot_pos[:, 0:2]
    assert feet[:, 0].min() < sx / fz < feet[:, 0].max()
    assert feet[:, 1].min() < sy / fz < feet[:, 1].max()


def test_the_impulse_is_what_moves_the_momentum_through_a_landing():
    world = World(make_terrain("flat", 0.0, 0))
    world.track_terrain_load(True)
    state = world.reset()
    mass = float(world.model.body_subtreemass[world.index.base_body])

    def momentum_z() -> float:
        mujoco.mj_subtreeVel(world.model, world.data)
        return mass * float(world.data.subtree_linvel[world.index.base_body][2])

    p0, t0 = momentum_z(), world.data.time
    for _ in range(250):  # the drop from the spawn clearance and the landing impact
        world.step(_stand_torque(world, state))
        state = world.state()
    dp, span = momentum_z() - p0, world.data.time - t0
    impulse = world.terrain_impulse[0]
    assert impulse > 0.5 * mass * 9.81 * span  # the ground did carry it
    # Δp = ∫ F_contact − m g T, to the integrator's O(dt) per step
    assert dp == pytest.approx(impulse - mass * 9.81 * span, abs=0.01 * mass * 9.81 * span)
    assert math.isfinite(world.terrain_impulse[1])
    world.track_terrain_load(False)
    before = world.terrain_impulse
    world.step(_stand_torque(world, state))
    assert world.terrain_impulse == before


def _python_loop(world: World) -> tuple[float, float, float, float]:
    """The Python loop the compiled sums replaced: mj_contactForce per contact, the same
    operations in the same order (so equal bit for bit, not just close)."""
    m, d, tg = world.model, world.data, world.terrain_geom
    f6 = np.zeros(6)
    fz = sx = sy = sz = 0.0
    for i in range(d.ncon):
        g0, g1 = d.contact.geom[i].tolist()
        if (g0 == tg) == (g1 == tg):
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        a, b, c = f6[0:3].tolist()
        fr = d.contact.frame[i].tolist()
        z = fr[2] * a + fr[5] * b + fr[8] * c
        z = -z if g0 != tg else z
        if z <= 0.0:
            continue
        p = d.contact.pos[i].tolist()
        fz, sx, sy, sz = fz + z, sx + z * p[0], sy + z * p[1], sz + z * p[2]
    return fz, sx, sy, sz


@pytest.mark.parametrize("cone", ["pyramidal", "elliptic"])
def test_compiled_sums_equal_mj_contact_force_bit_for_bit(cone):
    world = World(make_terrain("rough", 0.6, 5))
    if cone == "elliptic":
        world.model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    state = world.reset()
    loaded = 0
    for k in range(300):
        # a push now and then, so that the feet slide and the tangential forces matter
        world.apply_base_force(np.array([40.0, -30.0, 0.0]) if k % 60 < 5 else np.zeros(3))
        world.step(_stand_torque(world, state))
        state = world.state()
        if k % 10 == 9:
            mujoco.mj_forward(world.model, world.data)
            got = terrain_load(world.model, world.data, world.terrain_geom)
            assert got == _python_loop(world)
            loaded += got[0] > 0.0
    assert loaded >= 25
