"""The vertical load the terrain puts on the robot, and its first moments, from MuJoCo's solution.

`terrain_load(model, data, terrain_geom)` = (Σ f_z, Σ f_z x, Σ f_z y, Σ f_z z) over the contacts
between the robot and the terrain geom, f_z > 0 only (the vertical component, world frame, of
the force on the robot; x, y, z the contact point). Their ratio is the centre of pressure.

It is only meaningful where `data.efc_force` belongs to `data.contact`: right after the
constraint solve (`mj_forward`, or `mj_step2` before the next `mj_step1`). After `mj_step1`
the contact list is the new state's and `efc_force` is whatever the arena held there (that
is what `World.step` avoids by reading it between the two).

Contact by contact with `mj_contactForce` (any cone, any condim): ~9 µs for the 8 contacts of
a trotting Go2, a third of what a vectorised numpy decode of the same rows costs here.
"""

from __future__ import annotations

import mujoco
import numpy as np

_F6 = np.zeros(6)  # mj_contactForce's output buffer (one process, one thread of control)


def terrain_load(
    model: mujoco.MjModel, data: mujoco.MjData, terrain_geom: int
) -> tuple[float, float, float, float]:
    """(Σ f_z [N], Σ f_z x, Σ f_z y, Σ f_z z [N m]) of the robot-terrain contacts, f_z > 0."""
    n = data.ncon
    if n == 0:
        return 0.0, 0.0, 0.0, 0.0
    con = data.contact
    geom, frame, pos = con.geom.tolist(), con.frame.tolist(), con.pos.tolist()
    tg, f6 = terrain_geom, _F6
    fz = sx = sy = sz = 0.0
    for i in range(n):
        g0, g1 = geom[i]
        if (g0 == tg) == (g1 == tg):
            continue
        mujoco.mj_contactForce(model, data, i, f6)  # contact frame; the force on geom2
        a, b, c = f6[0:3].tolist()
        fr = frame[i]  # rows: normal, tangent 1, tangent 2 (world)
        z = fr[2] * a + fr[5] * b + fr[8] * c
        if g0 != tg:  # the robot is geom1: the force on it is minus that
            z = -z
        if z <= 0.0:
            continue
        p = pos[i]
        fz += z
        sx += z * p[0]
        sy += z * p[1]
        sz += z * p[2]
    return fz, sx, sy, sz
