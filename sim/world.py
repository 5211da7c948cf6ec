"""The simulated world: robot + terrain in one MjModel, stepping and state readout.

Stepping is split (`mj_step2` then `mj_step1`) so that after `step()` the kinematics and the
contact list in `data` belong to the NEW state: the controller reads a consistent state and
no second forward pass is paid. Contact forces are those of the step just taken: they are
read between the two halves (after `mj_step1`, `efc_force` no longer belongs to the contact
list), the foot forces always, the terrain load (`sim.terrain_load`) when tracked.

MuJoCo's autoreset is disabled and the warning counters are checked after every step: a
divergence is reported (`World.diverged`), never hidden by a silent reset.

A low-friction patch (`set_friction_patch`, the "ice" scenario of `sim.faults`) edits the
friction of the contacts inside it right after collision detection. MuJoCo mixes two geoms'
friction by taking the maximum, so a low-friction terrain geom could not lower it; and
`mj_step1` already builds the constraint rows (the pyramid edges n ± mu t) from the contact
list, so after editing it the rows are rebuilt (`mj_makeConstraint`, `mj_island`,
`mj_projectConstraint`, `mj_fwdVelocity`: the tail of `mj_step1` that depends on contacts).
Without a patch nothing of this runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pinocchio as pin
from numba import njit

from sim import native
from sim.mjcf import TERRAIN_CONTYPE, ContactParams, MjIndex, robot_spec
from sim.robot import PinRobot, load_pinocchio
from sim.state import RobotState, rot_to_rpy
from sim.terrain import Heightfield
from sim.terrain_load import terrain_load

_DIVERGENCE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADCTRL,
)
_TRUNK_KEYWORDS = ("base", "hip", "thigh", "trunk")


@dataclass(frozen=True)
class FrictionPatch:
    """A region of the ground with a different sliding friction (axis-aligned box in xy)."""

    xmin: float
    """[m]."""
    xmax: float
    """[m]."""
    ymin: float
    """[m]."""
    ymax: float
    """[m]."""
    mu: float
    """Sliding friction coefficient of contacts whose point lies inside."""

    def contains(self, x, y):
        """Whether (x, y) [m] lies inside (numpy arrays broadcast)."""
        return (self.xmin <= x) & (x <= self.xmax) & (self.ymin <= y) & (y <= self.ymax)


@dataclass(frozen=True)
class WorldConfig:
    """Configuration of the simulated world."""

    robot: str = "go2"
    """Robot registry name (sim.robot.ROBOTS)."""
    contact: ContactParams = field(default_factory=ContactParams)
    spawn_clearance: float = 0.005
    """Gap between the lowest foot and the ground at spawn [m]."""
    max_speed: float = 500.0
    """|qvel| above which the state counts as diverged [rad/s or m/s]. Far above anything
    physical: a leg whipping into a hole reaches ~50 rad/s and is a fall, not a divergence."""
    native: bool = True
    """Step and read the state in one compiled call each (sim.native, bit for bit the Python
    path) when it is built; False, or not built: the Python path."""


MIN_BASE_CLEARANCE = 0.10
"""Base height above the terrain under it below which the robot has fallen [m]."""
MAX_TILT = 1.0
"""|roll| or |pitch| beyond which the robot has fallen [rad]."""


def has_fallen(
    state: RobotState,
    terrain: Heightfield,
    min_clearance: float = MIN_BASE_CLEARANCE,
    max_tilt: float = MAX_TILT,
) -> bool:
    """Trunk, hip or thigh on the ground, base too low over the terrain, or tipped over."""
    ground = float(terrain.height(state.pos[0], state.pos[1]))
    return (
        state.trunk_contact
        or state.pos[2] - ground < min_clearance
        or abs(state.rpy[0]) > max_tilt
        or abs(state.rpy[1]) > max_tilt
    )


@njit(cache=True, nogil=True)
def _all_finite(x):  # pragma: no cover - compiled
    """Whether every entry of the 1-D array ``x`` is finite."""
    for v in x:
        if not math.isfinite(v):
            return False
    return True


@njit(cache=True, nogil=True)
def _diverged(warn_number, warn_idx, qpos, qvel, max_speed):  # pragma: no cover - compiled
    """World.step's divergence test in one pass: a divergence warning counted, a qpos entry
    not finite, or the largest |qvel| above ``max_speed`` (a NaN in qvel makes numpy's max
    NaN, which compares False: the same here; a NaN there is MuJoCo's bad-qvel warning)."""
    for i in warn_idx:
        if warn_number[i] != 0:
            return True
    for v in qpos:
        if not math.isfinite(v):
            return True
    m = 0.0
    for v in qvel:
        a = abs(v)
        if a != a:
            return False
        if a > m:
            m = a
    return m > max_speed


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """A contiguous index array as a slice (a view instead of a fancy-index copy)."""
    if idx.size and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


class World:
    """Robot + terrain. `reset()`, then `state()` / `step(tau)` at `dt`."""

    def __init__(self, terrain: Heightfield, cfg: WorldConfig = WorldConfig()) -> None:
        self.cfg = cfg
        self.terrain = terrain
        self.robot: PinRobot = load_pinocchio(cfg.robot)
        spec = robot_spec(self.robot.desc, cfg.contact)
        self.terrain_geom_name = "terrain"
        terrain.add_to_spec(spec, name=self.terrain_geom_name)
        tg = spec.geom(self.terrain_geom_name)
        tg.contype = TERRAIN_CONTYPE
        tg.conaffinity = 2
        tg.friction = cfg.contact.friction
        tg.condim = cfg.contact.condim
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.index = MjIndex.build(self.model, self.robot.desc)
        self.terrain_geom = mujoco.mj_name2id(
            self.model, mujoco.mjtObj.mjOBJ_GEOM, self.terrain_geom_name
        )
        self._pin_data = self.robot.model.createData()
        self._classify_geoms()
        self.diverged = False
        self._patch: FrictionPatch | None = None
        self._foot_force = np.zeros((4, 3))
        self._track_load = False
        self.terrain_impulse: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
        """∫ dt of `sim.terrain_load` over the steps since `reset` (while tracked) [N s, N m s]."""
        self._warn_idx = np.array([int(w) for w in _DIVERGENCE_WARNINGS])
        self._jq = _as_slice(self.index.qpos)
        self._jv = _as_slice(self.index.dof)
        self._pin_maps = (
            self._jq,
            self._jv,
            _as_slice(self.robot.q_idx),
            _as_slice(self.robot.v_idx),
            self.robot.model.nq,
            self.robot.model.nv,
        )
        # sim.state.mj_to_pin as one gather each: Pinocchio q[i] = qpos[_pin_from_qpos[i]]
        # (base position, quaternion xyzw, joints), v[i] = qvel[_pin_from_qvel[i]] (the base
        # linear velocity is then rotated into the base frame).
        nq, nv = self.robot.model.nq, self.robot.model.nv
        self._pin_from_qpos = np.zeros(nq, dtype=np.intp)
        self._pin_from_qpos[0:7] = [0, 1, 2, 4, 5, 6, 3]
        self._pin_from_qpos[self.robot.q_idx] = self.index.qpos
        self._pin_from_qvel = np.arange(nv, dtype=np.intp)
        self._pin_from_qvel[self.robot.v_idx] = self.index.dof
        # Views of the MjData buffers (the bindings return the same arrays every time) and
        # per-geom tables as lists: the state readout runs every tick.
        d = self.data
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl
        self._xmat, self._geom_xpos, self._subtree_com = d.xmat, d.geom_xpos, d.subtree_com
        self._cfrc_ext = d.cfrc_ext
        self._warn_number = d.warning.number
        self._geom_leg_list = self._geom_leg.tolist()
        self._dt = float(self.model.opt.timestep)
        self._geom_trunk_list = self._geom_trunk.tolist()
        self._native = self._native_step() if cfg.native else None

    @property
    def engine(self) -> str:
        """ "native" (the compiled step and readout) or "python"."""
        return "python" if self._native is None else "native"

    def _native_step(self):
        """The compiled step and readout of this world (None: not built)."""
        module = native.module()
        if module is None:
            return None
        m, d, ix = self.model, self.data, self.index
        return module.WorldStep(
            m._address, d._address, m, d, ix.act.tolist(), ix.foot_bodies.tolist(),
            ix.foot_geoms.tolist(), int(ix.base_body), int(self.terrain_geom),
            self._geom_leg_list, self._geom_trunk_list, self._pin_from_qpos.tolist(),
            self._pin_from_qvel.tolist(), ix.qpos.tolist(), ix.dof.tolist(),
            self._warn_idx.tolist(), float(self.cfg.max_speed), self._foot_force,
        )  # fmt: skip

    @property
    def dt(self) -> float:
        """Simulation step [s] (the model's, read once: nothing changes it after the build)."""
        return self._dt

    def _classify_geoms(self) -> None:
        m = self.model
        self._geom_leg = np.full(m.ngeom, -1, dtype=int)
        self._geom_trunk = np.zeros(m.ngeom, dtype=bool)
        for leg, g in enumerate(self.index.foot_geoms):
            self._geom_leg[g] = leg
        for g in range(m.ngeom):
            if g == self.terrain_geom or self._geom_leg[g] >= 0:
                continue
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g]) or ""
            self._geom_trunk[g] = any(k in name for k in _TRUNK_KEYWORDS)

    def stand_configuration(self, xy: tuple[float, float] = (0.0, 0.0), yaw: float = 0.0):
        """MuJoCo qpos of the stand pose with the lowest foot `spawn_clearance` above ground."""
        robot = self.robot
        q = robot.neutral_stand(height=0.0)
        pin.framesForwardKinematics(robot.model, self._pin_data, q)
        foot_z = min(self._pin_data.oMf[f].translation[2] for f in robot.foot_frames)
        ground = float(np.max(self.terrain.height(np.full(4, xy[0]), np.full(4, xy[1]))))
        qpos = np.zeros(self.model.nq)
        qpos[0:2] = xy
        qpos[2] = ground - foot_z + robot.desc.foot_radius + self.cfg.spawn_clearance
        qpos[3:7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        qpos[self.index.qpos] = np.tile(robot.desc.stand_q, 4)
        return qpos

    def reset(self, qpos: np.ndarray | None = None, qvel: np.ndarray | None = None) -> RobotState:
        """Put the robot at `qpos` (default: the stand pose above the spawn point); its state."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.stand_configuration() if qpos is None else qpos
        if qvel is not None:
            self.data.qvel[:] = qvel
        mujoco.mj_forward(self.model, self.data)
        if self._patch is not None:
            self._apply_friction_patch()
        self.diverged = False
        self.terrain_impulse = (0.0, 0.0, 0.0, 0.0)
        self._read_forces()
        return self.state()

    def track_terrain_load(self, on: bool = True) -> None:
        """Integrate the terrain's vertical load and its moments into `terrain_impulse` per step.

        Read between `mj_step2` and `mj_step1`, where the constraint forces belong to the
        contact list: the impulse of a step is exactly what moved the momentum in that step.
        """
        self._track_load = on

    def step(self, tau: np.ndarray) -> None:
        """Apply joint torques `tau` (12, canonical order) [N m] for one step."""
        nat = self._native
        if nat is not None and self._patch is None:
            bad_tau, diverged, load = nat.step(tau, self._track_load, self.diverged)
            if bad_tau or diverged:
                self.diverged = True
            if load is not None:
                h = self._dt
                self.terrain_impulse = tuple(
                    a + h * b for a, b in zip(self.terrain_impulse, load, strict=True)
                )
            return
        d = self.data
        if not _all_finite(tau):
            self.diverged = True
            tau = np.zeros(12)
        self._ctrl[self.index.act] = tau
        mujoco.mj_step2(self.model, d)
        self._read_forces()
        if self._track_load:
            h = self.model.opt.timestep
            load = terrain_load(self.model, d, self.terrain_geom)
            self.terrain_impulse = tuple(
                a + h * b for a, b in zip(self.terrain_impulse, load, strict=True)
            )
        mujoco.mj_step1(self.model, d)
        if self._patch is not None:
            self._apply_friction_patch()
        if not self.diverged and _diverged(
            self._warn_number, self._warn_idx, self._qpos, self._qvel, self.cfg.max_speed
        ):
            self.diverged = True

    @property
    def friction_patch(self) -> FrictionPatch | None:
        """The low-friction patch in force (None: the model's friction everywhere)."""
        return self._patch

    def set_friction_patch(self, patch: FrictionPatch | None) -> None:
        """Give contacts inside `patch` its friction from now on (None: remove the patch).

        Applies to the current contact list at once, so the next `step` already uses it.
        """
        self._patch = patch
        if patch is not None:
            self._apply_friction_patch()

    def _apply_friction_patch(self) -> None:
        d, patch = self.data, self._patch
        n = d.ncon
        if n == 0 or patch is None:
            return
        pos = d.contact.pos[:n]
        inside = patch.contains(pos[:, 0], pos[:, 1])
        if not inside.any():
            return
        idx = np.flatnonzero(inside)
        friction = d.contact.friction
        old = friction[idx, 0].copy()
        friction[idx, 0:2] = patch.mu
        # torsional / rolling friction (unused at condim 3) scale with the sliding one
        friction[idx, 2:5] *= (patch.mu / np.maximum(old, 1e-12))[:, None]
        d.contact.mu[idx] = patch.mu
        m = self.model
        mujoco.mj_makeConstraint(m, d)
        mujoco.mj_island(m, d)
        mujoco.mj_projectConstraint(m, d)
        mujoco.mj_fwdVelocity(m, d)

    def apply_base_force(self, force: np.ndarray) -> None:
        """Set an external force on the base COM, world frame [N] (until changed)."""
        self.data.xfrc_applied[self.index.base_body, 0:3] = force

    def _read_forces(self) -> None:
        """Contact force on each foot body, world frame, from MuJoCo's cfrc_ext."""
        d = self.data
        if d.ncon == 0:
            self._foot_force[:] = 0.0
            return
        mujoco.mj_rnePostConstraint(self.model, d)
        self._foot_force[:] = self._cfrc_ext[self.index.foot_bodies, 3:6]

    def state(self) -> RobotState:
        """State of the robot now (the contact list belongs to this state)."""
        if self._native is not None:
            return self._native.state()
        d = self.data
        ix = self.index
        qpos, qvel = self._qpos, self._qvel
        R = self._xmat[ix.base_body].reshape(3, 3).copy()
        contact = [False, False, False, False]
        nonfoot = trunk = False
        if d.ncon:
            tg, geom_leg, geom_trunk = self.terrain_geom, self._geom_leg_list, self._geom_trunk_list
            for g0, g1 in d.contact.geom.tolist():
                other = g1 if g0 == tg else g0
                leg = geom_leg[other]
                if leg >= 0:
                    contact[leg] = True
                else:
                    nonfoot = True
                if geom_trunk[other]:
                    trunk = True
        # sim.state.mj_to_pin, with the index maps folded into one gather each
        q_pin = qpos[self._pin_from_qpos]
        v_pin = qvel[self._pin_from_qvel]
        v_pin[0:3] = R.T.dot(qvel[0:3])
        return RobotState(
            t=float(d.time),
            pos=qpos[0:3].copy(),
            quat=qpos[3:7].copy(),
            R=R,
            rpy=rot_to_rpy(R),
            vel=qvel[0:3].copy(),
            omega=R.dot(qvel[3:6]),
            q=qpos[self._jq].copy(),
            dq=qvel[self._jv].copy(),
            q_pin=q_pin,
            v_pin=v_pin,
            foot_pos=self._geom_xpos[ix.foot_geoms],
            foot_contact=np.array(contact),
            foot_force=self._foot_force.copy(),
            com=self._subtree_com[ix.base_body].copy(),
            nonfoot_contact=nonfoot,
            trunk_contact=trunk,
        )
