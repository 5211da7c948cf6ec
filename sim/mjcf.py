"""MuJoCo model of a robot built from the same URDF Pinocchio reads (`mujoco.MjSpec`).

The URDF is rewritten in memory: visuals dropped (MuJoCo cannot read DAE), `package://` mesh
paths made absolute, foot collision meshes replaced by spheres at the foot frames, and the
root link kept as a body (`fusestatic="false"`) so it can carry a free joint. Every leg joint
gets a torque motor with the URDF effort limit as ctrlrange.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cache

import mujoco
import numpy as np

from sim.robot import LEGS, RobotDescription, foot_names, joint_names, robots_dir, urdf_path

ROBOT_CONTYPE = 2
"""Robot geoms collide with the terrain only (no self-collision: the Go2 base mesh overlaps
both front thighs at the stand pose, and self-contact is 40% of mj_step's cost)."""
TERRAIN_CONTYPE = 1


@dataclass(frozen=True)
class ContactParams:
    """Contact model of the feet and the terrain."""

    friction: tuple[float, float, float] = (0.8, 0.02, 0.01)
    """Sliding, torsional, rolling friction."""
    condim: int = 3
    timestep: float = 0.002
    """Simulation step [s]."""
    pyramidal: bool = True
    """Pyramidal friction cone (matches the controllers' pyramid and is cheaper)."""
    impratio: float = 1.0


@cache
def _clean_urdf(desc: RobotDescription) -> str:
    """URDF text with visuals and foot collisions removed and absolute mesh paths (made once
    per robot in a process: every trial's world is built from it)."""
    root = ET.parse(urdf_path(desc)).getroot()
    feet = set(foot_names(desc))
    base = str(robots_dir())
    for link in root.findall("link"):
        for vis in link.findall("visual"):
            link.remove(vis)
        inertial = link.find("inertial")
        mass = None if inertial is None else inertial.find("mass")
        inertia = None if inertial is None else inertial.find("inertia")
        if mass is not None and inertia is not None and float(mass.get("value", "1")) < 1e-4:
            # Dummy root links (go1, a1) carry a non-positive-definite 1e-6 inertia.
            for key in ("ixy", "ixz", "iyz"):
                inertia.set(key, "0")
        if link.get("name") in feet:
            for col in link.findall("collision"):
                link.remove(col)
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename", "")
        if fn.startswith("package://"):
            rel = fn.split("/robots/", 1)[1]
            mesh.set("filename", f"{base}/{rel}")
    ext = ET.SubElement(root, "mujoco")
    comp = ET.SubElement(ext, "compiler")
    comp.set("fusestatic", "false")
    comp.set("discardvisual", "true")
    comp.set("strippath", "false")
    return ET.tostring(root, encoding="unicode")


def robot_spec(desc: RobotDescription, contact: ContactParams = ContactParams()) -> mujoco.MjSpec:
    """MjSpec of the robot alone: free joint, motors, foot spheres, contact settings."""
    spec = mujoco.MjSpec.from_string(_clean_urdf(desc))
    spec.option.timestep = contact.timestep
    spec.option.cone = (
        mujoco.mjtCone.mjCONE_PYRAMIDAL if contact.pyramidal else mujoco.mjtCone.mjCONE_ELLIPTIC
    )
    spec.option.impratio = contact.impratio
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    base = spec.body(desc.base_link)
    base.add_freejoint(name="root")
    for geom in spec.geoms:
        geom.contype = ROBOT_CONTYPE
        geom.conaffinity = 0
        geom.friction = contact.friction
        geom.condim = contact.condim
    for fn in foot_names(desc):
        body = spec.body(fn)
        body.add_geom(
            name=fn,
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[desc.foot_radius, 0, 0],
            contype=ROBOT_CONTYPE,
            conaffinity=0,
            friction=contact.friction,
            condim=contact.condim,
            mass=0.0,
            density=0.0,
        )
    for jn in joint_names(desc):
        joint = spec.joint(jn)
        joint.armature = desc.armature
        joint.damping = [desc.damping, 0.0, 0.0]
        lo, hi = joint.actfrcrange
        limit = float(hi) if hi > 0 else 0.0
        motor = spec.add_actuator(name=jn.replace("_joint", "_motor"), target=jn)
        motor.trntype = mujoco.mjtTrn.mjTRN_JOINT
        motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        motor.ctrlrange = [-limit, limit]
        motor.gainprm[0] = 1.0
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return spec


@dataclass(frozen=True)
class MjIndex:
    """Name-based index maps of one compiled MjModel, canonical order FL FR RL RR × (hip,
    thigh, calf)."""

    qpos: np.ndarray
    """qpos index of each canonical joint."""
    dof: np.ndarray
    """qvel index of each canonical joint."""
    act: np.ndarray
    """actuator index of each canonical joint."""
    foot_bodies: np.ndarray
    """body id of each foot."""
    foot_geoms: np.ndarray
    """geom id of each foot sphere."""
    base_body: int
    ctrl_limit: np.ndarray
    """Torque limit of each canonical joint [N m]."""

    @staticmethod
    def build(model: mujoco.MjModel, desc: RobotDescription) -> MjIndex:
        qpos, dof, act = [], [], []
        for jn in joint_names(desc):
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jn)
            aid = mujoco.mj_name2id(
                model, mujoco.mjtObj.mjOBJ_ACTUATOR, jn.replace("_joint", "_motor")
            )
            qpos.append(model.jnt_qposadr[jid])
            dof.append(model.jnt_dofadr[jid])
            act.append(aid)
        feet = foot_names(desc)
        bodies = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f) for f in feet]
        geoms = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f) for f in feet]
        act_a = np.asarray(act)
        return MjIndex(
            qpos=np.asarray(qpos),
            dof=np.asarray(dof),
            act=act_a,
            foot_bodies=np.asarray(bodies),
            foot_geoms=np.asarray(geoms),
            base_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, desc.base_link),
            ctrl_limit=model.actuator_ctrlrange[act_a, 1].copy(),
        )


__all__ = ["LEGS", "ContactParams", "MjIndex", "robot_spec"]
