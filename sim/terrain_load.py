"""The vertical load the terrain puts on the robot, and its first moments, from MuJoCo's solution.

`terrain_load(model, data, terrain_geom)` = (Σ f_z, Σ f_z x, Σ f_z y, Σ f_z z) over the contacts
between the robot and the terrain geom, f_z > 0 only (the vertical component, world frame, of
the force on the robot; x, y, z the contact point). Their ratio is the centre of pressure.

It is only meaningful where `data.efc_force` belongs to `data.contact`: right after the
constraint solve (`mj_forward`, or `mj_step2` before the next `mj_step1`). After `mj_step1`
the contact list is the new state's and `efc_force` is whatever the arena held there (that
is what `World.step` avoids by reading it between the two).

Contact by contact, with `mj_contactForce`'s decode of the constraint forces (any cone, any
condim) compiled (numba): ~15 µs for the 8 contacts of a trotting Go2 through
`mj_contactForce` from Python, a few µs compiled, the same numbers bit for bit.
"""

from __future__ import annotations

import mujoco
from numba import njit


def terrain_load(
    model: mujoco.MjModel, data: mujoco.MjData, terrain_geom: int
) -> tuple[float, float, float, float]:
    """(Σ f_z [N], Σ f_z x, Σ f_z y, Σ f_z z [N m]) of the robot-terrain contacts, f_z > 0."""
    n = data.ncon
    if n == 0:
        return 0.0, 0.0, 0.0, 0.0
    con = data.contact
    return _load(
        con.geom,
        con.frame,
        con.pos,
        con.efc_address,
        con.dim,
        con.friction,
        data.efc_force,
        terrain_geom,
        model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL,
    )


@njit(cache=True, nogil=True)
def _load(geom, frame, pos, efc_address, dim, friction, efc_force, tg, pyramidal):
    """The sums of `terrain_load`, contact by contact, with mj_contactForce's decode of the
    contact-frame force (mju_decodePyramid: the normal force the sum of the pyramid's edge
    forces in order, a tangential one (edge⁺ − edge⁻) μ; an elliptic cone's rows as they
    are), in the operations and order of the Python loop it replaces (bit for bit: a test
    holds it to mj_contactForce)."""
    fz = sx = sy = sz = 0.0
    for i in range(geom.shape[0]):
        g0, g1 = geom[i, 0], geom[i, 1]
        if (g0 == tg) == (g1 == tg):
            continue
        adr = efc_address[i]
        a = b = c = 0.0
        if adr >= 0:
            k = dim[i]
            if not pyramidal:
                a = efc_force[adr]
                if k > 1:
                    b = efc_force[adr + 1]
                    c = efc_force[adr + 2]
            elif k == 1:
                a = efc_force[adr]
            else:
                for e in range(2 * (k - 1)):
                    a += efc_force[adr + e]
                b = (efc_force[adr] - efc_force[adr + 1]) * friction[i, 0]
                c = (efc_force[adr + 2] - efc_force[adr + 3]) * friction[i, 1]
        fr = frame[i]  # rows: normal, tangent 1, tangent 2 (world)
        z = fr[2] * a + fr[5] * b + fr[8] * c
        if g0 != tg:  # the robot is geom1: the force on it is minus that
            z = -z
        if z <= 0.0:
            continue
        fz += z
        sx += z * pos[i, 0]
        sy += z * pos[i, 1]
        sz += z * pos[i, 2]
    return fz, sx, sy, sz
