"""The MuJoCo and Pinocchio models built from one URDF agree."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from sim.exceptions import ConfigError
from sim.mjcf import MjIndex, robot_spec
from sim.robot import LEGS, get_description, load_pinocchio
from sim.state import mj_to_pin, pin_to_mj, quat_wxyz_to_rot


@pytest.fixture(scope="module")
def models():
    robot = load_pinocchio("go2")
    model = robot_spec(robot.desc).compile()
    return robot, model, MjIndex.build(model, robot.desc)


def _random_state(rng, model, ix):
    qpos = np.zeros(model.nq)
    qpos[0:3] = rng.normal(size=3)
    quat = rng.normal(size=4)
    qpos[3:7] = quat / np.linalg.norm(quat)
    qpos[ix.qpos] = rng.uniform(-1.0, 1.0, 12)
    qvel = rng.normal(size=model.nv)
    return qpos, qvel


def test_total_mass(models):
    robot, model, _ = models
    assert abs(model.body_mass.sum() - robot.mass) < 1e-8
    assert abs(robot.mass - 16.085) < 1e-6


def test_name_maps_follow_names(models):
    robot, model, ix = models
    for k, jn in enumerate(
        f"{leg}_{kind}_joint" for leg in LEGS for kind in ("hip", "thigh", "calf")
    ):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jn)
        assert model.jnt_qposadr[jid] == ix.qpos[k]
        assert model.actuator_trnid[ix.act[k], 0] == jid
        assert robot.model.names[robot.model.getJointId(jn)] == jn
        assert robot.model.joints[robot.model.getJointId(jn)].idx_q == robot.q_idx[k]
    assert np.allclose(ix.ctrl_limit, [23.7, 23.7, 45.43] * 4)


def test_state_conversion_roundtrip(models):
    robot, model, ix = models
    rng = np.random.default_rng(1)
    maps = (ix.qpos, ix.dof, robot.q_idx, robot.v_idx)
    for _ in range(5):
        qpos, qvel = _random_state(rng, model, ix)
        q, v = mj_to_pin(qpos, qvel, *maps, robot.model.nq, robot.model.nv)
        qpos2, qvel2 = pin_to_mj(q, v, *maps, model.nq, model.nv)
        assert np.allclose(qpos, qpos2) and np.allclose(qvel, qvel2)


def test_models_agree_on_random_states(models):
    """Foot positions, mass matrix (minus armature), nonlinear effects agree to 1e-8."""
    robot, model, ix = models
    pm = robot.model
    pdata = pm.createData()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    maps = (ix.qpos, ix.dof, robot.q_idx, robot.v_idx)
    for _ in range(20):
        qpos, qvel = _random_state(rng, model, ix)
        data.qpos[:] = qpos
        data.qvel[:] = qvel
        mujoco.mj_forward(model, data)
        q, v = mj_to_pin(qpos, qvel, *maps, pm.nq, pm.nv)
        pin.framesForwardKinematics(pm, pdata, q)
        for leg, f in enumerate(robot.foot_frames):
            assert np.allclose(
                pdata.oMf[f].translation, data.geom_xpos[ix.foot_geoms[leg]], atol=1e-8
            )
        # Velocity map v_mj = T v_pin with T = blockdiag(R, I, P) (P a permutation).
        R = quat_wxyz_to_rot(qpos[3:7])
        T = np.zeros((model.nv, pm.nv))
        T[0:3, 0:3] = R
        T[3:6, 3:6] = np.eye(3)
        T[ix.dof, robot.v_idx] = 1.0
        Mmj = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, Mmj)
        Mmj -= np.diag(model.dof_armature)
        pdata_m = pm.createData()
        arm = pm.armature.copy()
        pm.armature = np.zeros(pm.nv)
        Mpin = pin.crba(pm, pdata_m, q)
        pm.armature = arm
        Mpin = np.triu(Mpin) + np.triu(Mpin, 1).T
        assert np.allclose(T.T @ Mmj @ T, Mpin, atol=1e-8)
        # Bias: h_pin = T^T (h_mj + M_mj * [R (w x v_b); 0]).
        acc_corr = np.zeros(model.nv)
        acc_corr[0:3] = R @ np.cross(v[3:6], v[0:3])
        h_mj = data.qfrc_bias + (Mmj + np.diag(model.dof_armature)) @ acc_corr
        h_pin = pin.nonLinearEffects(pm, pdata, q, v)
        # Armature multiplies only joint accelerations, and acc_corr is zero there.
        assert np.allclose(T.T @ h_mj, h_pin, atol=1e-8)


def test_other_robots_build_from_descriptions():
    for name in ("go1", "a1"):
        robot = load_pinocchio(name)
        model = robot_spec(robot.desc).compile()
        assert model.nu == 12 and model.nq == 19
        assert abs(model.body_mass.sum() - robot.mass) < 1e-8


def test_unknown_robot_lists_valid_names():
    with pytest.raises(ConfigError, match="go2"):
        get_description("spot")
