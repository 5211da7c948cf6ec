"""The whole-body QP recovers known accelerations and forces; limits are respected."""

import numpy as np
import pinocchio as pin
import pytest

from controllers.wbc import WBCConfig, WBCReference, WholeBodyController
from sim.robot import load_pinocchio
from sim.state import quat_wxyz_to_rot

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _consistent_case(robot, rng):
    """A state, contact forces f* and accelerations qdd* that satisfy the floating-base
    dynamics and the four-foot no-slip constraint exactly."""
    m, d = robot.model, robot.model.createData()
    q = robot.neutral_stand(0.28)
    q[robot.q_idx] += rng.uniform(-0.1, 0.1, 12)
    v = np.zeros(m.nv)
    v[robot.v_idx] = rng.normal(0, 0.3, 12)
    v[0:6] = rng.normal(0, 0.1, 6)
    pin.computeAllTerms(m, d, q, v)
    pin.centerOfMass(m, d, q, v, np.zeros(m.nv))
    Jc = np.vstack([pin.getFrameJacobian(m, d, f, LWA)[0:3] for f in robot.foot_frames])
    dJv = np.concatenate(
        [pin.getFrameClassicalAcceleration(m, d, f, LWA).linear for f in robot.foot_frames]
    )
    f_star = np.tile([0.0, 0.0, robot.mass * 9.81 / 4], 4) + rng.uniform(-3, 3, 12)
    # Rows: base dynamics (6) and no-slip (12) in qdd (18): a square system.
    K = np.vstack([d.M[0:6], Jc])
    rhs = np.concatenate([Jc[:, 0:6].T @ f_star - d.nle[0:6], -dJv])
    qdd_star = np.linalg.solve(K, rhs)
    return q, v, d, Jc, dJv, f_star, qdd_star


@pytest.mark.parametrize("backend", ["daqp", "proxsuite", "qpsolvers:quadprog"])
def test_recovers_known_qdd_and_forces(backend):
    robot = load_pinocchio("go2")
    q, v, d, Jc, dJv, f_star, qdd_star = _consistent_case(robot, np.random.default_rng(3))
    cfg = WBCConfig(
        backend=backend,
        kp_com=(0, 0, 0),
        kd_com=(0, 0, 0),
        kp_ori=(0, 0, 0),
        kd_ori=(0, 0, 0),
        w_posture=0.0,
        w_force=1.0,
        w_reg=1e-9,
        mu=0.9,
    )
    wbc = WholeBodyController(robot, cfg)
    x, y, z, w = q[3:7]
    R = quat_wxyz_to_rot(np.array([w, x, y, z]))
    com_acc = d.Jcom @ qdd_star + d.acom[0]
    ang_acc = R @ qdd_star[3:6]  # body angular acceleration -> world (omega x omega = 0)
    zero = np.zeros((4, 3))
    ref = WBCReference(
        com_pos=d.com[0].copy(),
        com_vel=d.vcom[0].copy(),
        com_acc=com_acc,
        R=R,
        omega=R @ v[3:6],
        ang_acc=ang_acc,
        stance=np.ones(4, bool),
        forces=f_star.reshape(4, 3),
        foot_pos=zero,
        foot_vel=zero,
        foot_acc=zero,
    )
    out = wbc.compute(q, v, ref, zero, R)
    assert out.ok, out.status
    assert np.allclose(out.forces.reshape(12), f_star, atol=1e-3)
    assert np.allclose(out.qdd, qdd_star, atol=1e-3)
    # Torques reproduce the dynamics: M qdd + h = S^T tau + Jc^T f (joint rows).
    tau_full = d.M @ out.qdd + d.nle - Jc.T @ out.forces.reshape(12)
    damping = robot.desc.damping * v[robot.v_idx]
    assert np.allclose(out.tau, tau_full[robot.v_idx] + damping, atol=1e-6)


def test_friction_and_torque_limits_hold_and_swing_forces_vanish():
    robot = load_pinocchio("go2")
    q, v, d, *_ = _consistent_case(robot, np.random.default_rng(5))
    wbc = WholeBodyController(robot, WBCConfig(mu=0.3))
    x, y, z, w = q[3:7]
    R = quat_wxyz_to_rot(np.array([w, x, y, z]))
    zero = np.zeros((4, 3))
    # Ask for large sideways forces: the pyramid must cut them; FR and RL in swing.
    wanted = np.tile([40.0, 30.0, 80.0], (4, 1))
    stance = np.array([True, False, False, True])
    ref = WBCReference(
        com_pos=d.com[0] + [0.05, 0, 0],
        com_vel=np.zeros(3),
        com_acc=np.zeros(3),
        R=R,
        omega=np.zeros(3),
        ang_acc=np.zeros(3),
        stance=stance,
        forces=wanted,
        foot_pos=zero,
        foot_vel=zero,
        foot_acc=zero,
    )
    out = wbc.compute(q, v, ref, zero, R)
    assert out.ok
    f = out.forces
    assert np.allclose(f[~stance], 0.0, atol=1e-6)
    fz = f[stance, 2]
    assert (fz >= -1e-6).all()
    assert (np.abs(f[stance, 0]) <= 0.3 * fz + 1e-5).all()
    assert (np.abs(f[stance, 1]) <= 0.3 * fz + 1e-5).all()
    assert (np.abs(out.tau) <= robot.torque_limits() + 1e-5).all()


def test_wbc_alone_holds_a_stand_and_rejects_a_shove():
    from sim.terrain_families import make_terrain
    from sim.world import World, has_fallen

    world = World(make_terrain("flat", 0.0, 0))
    state = world.reset()
    wbc = WholeBodyController(world.robot)
    mg = world.robot.mass * 9.81
    com_ref = state.com.copy()
    com_ref[2] = 0.27
    z3, z43 = np.zeros(3), np.zeros((4, 3))
    ref = WBCReference(
        com_pos=com_ref,
        com_vel=z3,
        com_acc=z3,
        R=np.eye(3),
        omega=z3,
        ang_acc=z3,
        stance=np.ones(4, bool),
        forces=np.tile([0.0, 0.0, mg / 4], (4, 1)),
        foot_pos=z43,
        foot_vel=z43,
        foot_acc=z43,
    )
    peak = 0.0
    for k in range(1500):
        if k == 500:
            world.apply_base_force(np.array([60.0, 0.0, 0.0]))  # 6 N s shove
        if k == 550:
            world.apply_base_force(np.zeros(3))
        out = wbc.compute(state.q_pin, state.v_pin, ref, state.foot_pos, state.R)
        assert out.ok
        world.step(out.tau)
        state = world.state()
        assert not has_fallen(state, world.terrain)
        if k > 500:
            peak = max(peak, abs(state.com[0] - com_ref[0]))
    assert peak > 0.003  # the shove really moved the body ...
    assert np.linalg.norm(state.com - com_ref) < 0.01  # ... and the WBC brought it back
    assert state.foot_force[:, 2].sum() == pytest.approx(mg, rel=0.02)
