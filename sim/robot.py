"""Robot descriptions and the Pinocchio model built from example-robot-data's URDF.

One URDF is the single source of the robot: Pinocchio loads it here with a free-flyer root and
`sim.mjcf` builds the MuJoCo model from the same file. Joints, feet and actuators are always
addressed by NAME through `JointMap`; qpos order and actuator order differ between files.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from sim.exceptions import AssetError, ConfigError

LEGS: tuple[str, ...] = ("FL", "FR", "RL", "RR")
"""Canonical leg order used by every per-leg array in stepbench."""
JOINT_KINDS: tuple[str, ...] = ("hip", "thigh", "calf")


@dataclass(frozen=True)
class RobotDescription:
    """What stepbench needs to know about a quadruped beyond its URDF."""

    name: str
    """Registry name."""
    urdf: str
    """Path of the URDF inside example-robot-data's `robots/` folder."""
    joint_pattern: str = "{leg}_{kind}_joint"
    foot_pattern: str = "{leg}_foot"
    base_link: str = "base"
    foot_radius: float = 0.022
    """Contact sphere radius at each foot frame [m] (Go2's rubber foot is ~0.022 m)."""
    armature: float = 0.01
    """Reflected rotor inertia added to every leg joint [kg m^2]. The URDF models rotors as
    fixed links (mass, no reflected inertia); Go2's rotor inertia times its 6.33:1 gear ratio
    squared is of this order, and it keeps the explicit integrator stable at 2 ms."""
    damping: float = 0.05
    """Viscous joint damping in the simulator [N m s / rad]: gearbox friction order; small
    enough (<1 N m at 20 rad/s) that the controllers need not model it."""
    stand_q: tuple[float, float, float] = (0.0, 0.9, -1.8)
    """Hip, thigh, calf angles of the nominal stand [rad]."""
    stand_height: float = 0.27
    """Base height above the ground at the stand pose [m] (spawn reference)."""
    excluded_collision_links: tuple[str, ...] = field(default=())


ROBOTS: dict[str, RobotDescription] = {
    "go2": RobotDescription(name="go2", urdf="go2_description/urdf/go2.urdf", stand_height=0.27),
    "go1": RobotDescription(name="go1", urdf="go1_description/urdf/go1.urdf", stand_height=0.27),
    "a1": RobotDescription(name="a1", urdf="a1_description/urdf/a1.urdf", stand_height=0.27),
}


def get_description(name: str) -> RobotDescription:
    """Look a robot up by registry name."""
    try:
        return ROBOTS[name]
    except KeyError:
        raise ConfigError(
            f"unknown robot {name!r}; valid robots: {', '.join(sorted(ROBOTS))}"
        ) from None


@cache
def robots_dir() -> Path:
    """Folder `robots/` of the installed example-robot-data distribution."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise AssetError("example-robot-data is not installed; run `make setup`") from exc
    for f in dist.files or ():
        parts = Path(str(f)).parts
        if "robots" in parts and parts[-1].endswith(".urdf"):
            path = Path(str(dist.locate_file(f)))
            return path.parents[len(parts) - parts.index("robots") - 2]
    raise AssetError("example-robot-data ships no robots/ folder")


def urdf_path(desc: RobotDescription) -> Path:
    path = robots_dir() / desc.urdf
    if not path.is_file():
        raise AssetError(f"URDF of robot {desc.name!r} not found at {path}")
    return path


def joint_names(desc: RobotDescription) -> tuple[str, ...]:
    return tuple(desc.joint_pattern.format(leg=leg, kind=k) for leg in LEGS for k in JOINT_KINDS)


def foot_names(desc: RobotDescription) -> tuple[str, ...]:
    return tuple(desc.foot_pattern.format(leg=leg) for leg in LEGS)


@dataclass(frozen=True)
class PinRobot:
    """Pinocchio model of a robot with its description and canonical index maps."""

    desc: RobotDescription
    model: pin.Model
    foot_frames: tuple[int, ...]
    """Frame ids of the feet in canonical leg order."""
    q_idx: np.ndarray
    """q index of each canonical joint."""
    v_idx: np.ndarray
    """v index of each canonical joint."""

    @property
    def mass(self) -> float:
        """Total mass [kg]."""
        return float(sum(inert.mass for inert in self.model.inertias))

    def torque_limits(self) -> np.ndarray:
        """Effort limit of each canonical joint [N m]."""
        return np.asarray(self.model.effortLimit)[self.v_idx].copy()

    def neutral_stand(self, height: float | None = None) -> np.ndarray:
        """Configuration of the stand pose (base at `height`, level)."""
        q = pin.neutral(self.model)
        q[2] = self.desc.stand_height if height is None else height
        q[self.q_idx] = np.tile(self.desc.stand_q, 4)
        return q


@cache
def load_pinocchio(name: str = "go2") -> PinRobot:
    """Pinocchio model of robot `name` with a free-flyer root and armature set."""
    desc = get_description(name)
    model = pin.buildModelFromUrdf(str(urdf_path(desc)), pin.JointModelFreeFlyer())
    q_idx, v_idx = [], []
    for jn in joint_names(desc):
        if not model.existJointName(jn):
            raise AssetError(f"joint {jn!r} missing from the {desc.name} URDF")
        j = model.joints[model.getJointId(jn)]
        q_idx.append(j.idx_q)
        v_idx.append(j.idx_v)
    feet = []
    for fn in foot_names(desc):
        if not model.existFrame(fn):
            raise AssetError(f"foot frame {fn!r} missing from the {desc.name} URDF")
        feet.append(model.getFrameId(fn))
    arm = np.zeros(model.nv)
    arm[v_idx] = desc.armature
    model.armature = arm
    return PinRobot(
        desc=desc,
        model=model,
        foot_frames=tuple(int(f) for f in feet),
        q_idx=np.asarray(q_idx),
        v_idx=np.asarray(v_idx),
    )


def nominal_feet_body(robot: PinRobot) -> np.ndarray:
    """Foot positions (4, 3) in the base frame at the stand pose, canonical leg order [m]."""
    data = robot.model.createData()
    q = robot.neutral_stand(height=0.0)
    pin.framesForwardKinematics(robot.model, data, q)
    return np.array([data.oMf[f].translation for f in robot.foot_frames])


def hip_positions_body(robot: PinRobot) -> np.ndarray:
    """Thigh-joint (hip) positions (4, 3) in the base frame, canonical leg order [m]."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, pin.neutral(robot.model))
    names = [robot.desc.joint_pattern.format(leg=leg, kind="thigh") for leg in LEGS]
    return np.array([data.oMi[robot.model.getJointId(n)].translation for n in names])


def body_inertia(robot: PinRobot) -> tuple[np.ndarray, np.ndarray]:
    """Whole-body inertia about the COM (3, 3) [kg m^2] and the COM offset from the base
    origin (3,) [m], body frame, at the stand pose."""
    data = robot.model.createData()
    q = robot.neutral_stand(height=0.0)
    pin.ccrba(robot.model, data, q, np.zeros(robot.model.nv))
    com = pin.centerOfMass(robot.model, data, q)
    return np.array(data.Ig.inertia), com
