"""Robot state read from MuJoCo, and base-state conversions MuJoCo <-> Pinocchio.

MuJoCo free joint: qpos = [p (3), quat wxyz (4)], qvel = [v world (3), omega body (3)].
Pinocchio free flyer: q = [p (3), quat xyzw (4)], v = [v body (3), omega body (3)].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def quat_wxyz_to_rot(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rot_to_rpy(R: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (ZYX convention) of a rotation matrix [rad]."""
    r = R.tolist()  # scalar math on Python floats: ~4x faster than numpy on 3 numbers
    pitch = -math.asin(min(1.0, max(-1.0, r[2][0])))
    roll = math.atan2(r[2][1], r[2][2])
    yaw = math.atan2(r[1][0], r[0][0])
    return np.array([roll, pitch, yaw])


def rpy_to_rot(rpy: np.ndarray) -> np.ndarray:
    """Rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy.tolist()
    cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def mj_to_pin(
    qpos: np.ndarray,
    qvel: np.ndarray,
    mj_qpos: np.ndarray,
    mj_dof: np.ndarray,
    pin_q: np.ndarray,
    pin_v: np.ndarray,
    nq: int,
    nv: int,
    R: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Convert a MuJoCo (qpos, qvel) to a Pinocchio (q, v); joints mapped by index arrays.

    mj_qpos/mj_dof: MuJoCo indices of the canonical joints; pin_q/pin_v: Pinocchio indices;
    R: the base rotation if already known (else computed from the quaternion).
    """
    q = np.empty(nq)
    v = np.empty(nv)
    q[0:3] = qpos[0:3]
    q[3:6] = qpos[4:7]
    q[6] = qpos[3]
    if R is None:
        R = quat_wxyz_to_rot(qpos[3:7])
    v[0:3] = R.T @ qvel[0:3]
    v[3:6] = qvel[3:6]
    q[pin_q] = qpos[mj_qpos]
    v[pin_v] = qvel[mj_dof]
    return q, v


def pin_to_mj(
    q: np.ndarray,
    v: np.ndarray,
    mj_qpos: np.ndarray,
    mj_dof: np.ndarray,
    pin_q: np.ndarray,
    pin_v: np.ndarray,
    nq: int,
    nv: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `mj_to_pin`."""
    qpos = np.empty(nq)
    qvel = np.empty(nv)
    qpos[0:3] = q[0:3]
    qpos[3] = q[6]
    qpos[4:7] = q[3:6]
    R = quat_wxyz_to_rot(qpos[3:7])
    qvel[0:3] = R @ v[0:3]
    qvel[3:6] = v[3:6]
    qpos[mj_qpos] = q[pin_q]
    qvel[mj_dof] = v[pin_v]
    return qpos, qvel


@dataclass(frozen=True, slots=True)
class RobotState:
    """Everything the controllers and planners may know about the robot at one instant.

    Per-leg arrays are in canonical leg order FL, FR, RL, RR; joint arrays in canonical joint
    order (leg-major, hip/thigh/calf).
    """

    t: float
    """Simulation time [s]."""
    pos: np.ndarray
    """Base origin position, world [m]."""
    quat: np.ndarray
    """Base orientation, quaternion (w, x, y, z)."""
    R: np.ndarray
    """Base rotation matrix, body -> world."""
    rpy: np.ndarray
    """Roll, pitch, yaw [rad]."""
    vel: np.ndarray
    """Base origin linear velocity, world [m/s]."""
    omega: np.ndarray
    """Base angular velocity, world [rad/s]."""
    q: np.ndarray
    """Joint positions (12) [rad]."""
    dq: np.ndarray
    """Joint velocities (12) [rad/s]."""
    q_pin: np.ndarray
    """Pinocchio configuration."""
    v_pin: np.ndarray
    """Pinocchio velocity."""
    foot_pos: np.ndarray
    """Foot sphere centres (4, 3), world [m]."""
    foot_contact: np.ndarray
    """Per-foot contact flag (4,) bool."""
    foot_force: np.ndarray
    """Contact force on each foot (4, 3), world [N]."""
    com: np.ndarray
    """Whole-body centre of mass, world [m]."""
    nonfoot_contact: bool
    """A robot body other than a foot touches the terrain."""
    trunk_contact: bool
    """The base (trunk) or a hip/thigh touches the terrain: a fall."""


@dataclass(frozen=True, slots=True)
class Command:
    """Locomotion command in the base's heading frame."""

    vx: float = 0.0
    """Forward velocity [m/s]."""
    vy: float = 0.0
    """Lateral velocity [m/s]."""
    yaw_rate: float = 0.0
    """Yaw rate [rad/s]."""

    def world_velocity(self, yaw: float) -> np.ndarray:
        """Commanded planar velocity in the world frame (3,) [m/s], z = 0."""
        c, s = np.cos(yaw), np.sin(yaw)
        return np.array([c * self.vx - s * self.vy, s * self.vx + c * self.vy, 0.0])
