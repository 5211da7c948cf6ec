"""The compiled WBC set-up (sim.native) gives the Python path's numbers bit for bit."""

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

import sim.native as native
from bench.spec import TrialSpec
from bench.trial import run_trial
from controllers.wbc import LegPosture, WBCConfig, WBCReference, WholeBodyController
from sim.robot import load_pinocchio
from sim.state import rpy_to_rot

TIMING = {"wall_s", "rtf", "mpc_ms_p50", "mpc_ms_p99", "wbc_us_p50", "wbc_us_p99"}


def test_the_module_is_built():
    # `make setup` builds it; a checkout without it runs the (identical, slower) Python path
    assert native.available(), "run `python -m sim.native.build`"


def _front():
    robot = load_pinocchio("go2")
    return WholeBodyController(robot, WBCConfig(native=True))._front


@pytest.mark.parametrize("seed", [0, 1])
def test_products_are_numpys_bit_for_bit(seed):
    """The BLAS calls the front makes give numpy's dot exactly (random, full-mantissa data
    on which a different summation order shows in the last bits)."""
    front = _front()
    rng = np.random.default_rng(seed)
    for _ in range(200):
        a, b = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
        assert np.array_equal(a.dot(b.T), front.dot_nt(a, b))
        x = rng.normal(size=3)
        assert np.array_equal(a.dot(x), front.dot_mv(a, x, False))
        J, v = rng.normal(size=(12, 18)), rng.normal(size=18)
        assert np.array_equal(J.dot(v), front.dot_mv(J, v, False))
        T, W = rng.normal(size=(18, 18)), rng.normal(size=(18, 18))
        assert np.array_equal(np.dot(T.T, W, out=np.empty((18, 18))), front.dot_tn(T, W))
        r = rng.normal(size=18)
        assert np.array_equal(W.T.dot(r), front.dot_mv(W, r, True))
    # and a summation order that differs does show: the same sums by a Python loop
    loop = np.array([[sum(T[:, i] * W[:, j]) for j in range(18)] for i in range(18)])
    assert not np.array_equal(loop, front.dot_tn(T, W))


def _random_case(robot, rng, stance):
    q = robot.neutral_stand(0.28)
    q[robot.q_idx] += rng.uniform(-0.2, 0.2, 12)
    q[3:7] = rng.normal(size=4)
    q[3:7] /= np.linalg.norm(q[3:7])
    v = rng.normal(0.0, 0.5, robot.model.nv)
    x, y, z, w = q[3:7]
    R = rpy_to_rot(rng.uniform(-0.2, 0.2, 3))
    ref = WBCReference(
        com_pos=q[0:3] + rng.normal(0, 0.02, 3),
        com_vel=rng.normal(0, 0.3, 3),
        com_acc=rng.normal(0, 0.5, 3),
        R=rpy_to_rot(rng.uniform(-0.2, 0.2, 3)),
        omega=rng.normal(0, 0.3, 3),
        ang_acc=rng.normal(0, 0.5, 3),
        stance=np.asarray(stance),
        forces=rng.uniform(0.0, 60.0, (4, 3)),
        foot_pos=rng.normal(0, 0.2, (4, 3)),
        foot_vel=rng.normal(0, 0.5, (4, 3)),
        foot_acc=rng.normal(0, 2.0, (4, 3)),
    )
    return q, v, ref, rng.normal(0, 0.2, (4, 3)), R


def test_compute_is_the_python_paths_bit_for_bit():
    """Random states, both stance patterns of a trot, all four feet, a limp-leg posture
    override and reduced torque capacity: every QP array and the output are identical."""
    robot = load_pinocchio("go2")
    fast = WholeBodyController(robot, WBCConfig(native=True))
    slow = WholeBodyController(robot, WBCConfig(native=False))
    assert (fast.engine, slow.engine) == ("native", "python")
    rng = np.random.default_rng(7)
    stances = ([True] * 4, [True, False, False, True], [False, True, True, False])
    for k in range(60):
        if k == 40:  # fault mode: a weak leg and a joint-space posture on another
            for wbc in (fast, slow):
                wbc.set_capacity(np.r_[np.ones(6), 0.0, 0.3, 1.0, np.ones(3)])
                wbc.set_leg_posture(LegPosture(leg=1, q=(0.0, 1.2, -2.2), weight=(1, 1, 0)))
        case = _random_case(robot, rng, stances[k % 3])
        a, b = fast.compute(*case), slow.compute(*case)
        assert a.status == b.status
        np.testing.assert_array_equal(a.tau, b.tau)
        np.testing.assert_array_equal(a.qdd, b.qdd)
        for name in ("_H", "_g", "_A", "_b", "_C", "_l", "_u", "_hj", "_rt", "_Jw", "_Jt"):
            np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
        np.testing.assert_array_equal(fast.data.M, slow.data.M)
        for x, y in zip(fast.joint_terms(case[1]), slow.joint_terms(case[1]), strict=True):
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(
    "cfg",
    [WBCConfig(fz_min=200.0, fz_max=150.0), WBCConfig(fz_max=1.0)],
    ids=["crossed bounds", "no torque"],
)
def test_failures_are_the_python_paths(cfg):
    """Crossed bounds (no solve) and a QP with no solution (every joint unactuated, feet
    that may carry 1 N): the same status, iterations and NaN torques from both."""
    robot = load_pinocchio("go2")
    fast = WholeBodyController(robot, replace(cfg, native=True))
    slow = WholeBodyController(robot, replace(cfg, native=False))
    if cfg.fz_min <= cfg.fz_max:
        for wbc in (fast, slow):
            wbc.set_capacity(np.zeros(12))
    rng = np.random.default_rng(11)
    for _ in range(5):
        case = _random_case(robot, rng, [True] * 4)
        a, b = fast.compute(*case), slow.compute(*case)
        assert a.status == b.status != "solved"
        assert a.iterations == b.iterations
        assert np.isnan(a.tau).all() and np.isnan(b.tau).all()
        np.testing.assert_array_equal(a.qdd, b.qdd)
        assert a.problem is not None


def test_a_closed_loop_trial_is_the_same_row(monkeypatch):
    """A stepping-stones trial that falls (where any difference grows) gives the same row
    with the compiled set-up and without it."""
    spec = TrialSpec(planner="raibert", terrain="stones", difficulty=0.5, seed=0, duration=3.0)
    fast = run_trial(spec)
    monkeypatch.setattr(native, "module", lambda: None)
    slow = run_trial(spec)
    assert fast["outcome"] == "fall"
    assert fast["wbc_us_p50"] > 0 and slow["wbc_us_p50"] > 0
    assert fast.keys() == slow.keys()
    differ = [k for k in fast if k not in TIMING and not _same(fast[k], slow[k])]
    assert differ == []


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)


def test_a_lost_calf_trial_is_the_same_row(monkeypatch):
    """A calf lost mid-walk: the compiled detector sees it at the same tick, the stack goes
    over to its (Python) three-legged mode from the compiled nominal tick, and the rows
    agree in every column, the fault columns included."""
    spec = TrialSpec(planner="raibert", terrain="flat", seed=0, duration=9.0, faults=("calf_loss",))
    fast = run_trial(spec)
    monkeypatch.setattr(native, "module", lambda: None)
    slow = run_trial(spec)
    assert fast["detection_time_s"] == fast["detection_time_s"]  # detected (not NaN)
    differ = [k for k in fast if k not in TIMING and not _same(fast[k], slow[k])]
    assert differ == []


def test_a_copied_buffer_is_refused():
    """The front writes into the controller's arrays: one it would only see a copy of (not
    C-contiguous) is an error, not a silent copy."""
    robot = load_pinocchio("go2")
    wbc = WholeBodyController(robot, WBCConfig(native=False))
    module = native.module()
    args = wbc_args(wbc)
    args[0] = np.asfortranarray(wbc._Jt)
    with pytest.raises(ValueError, match="Jt: not a writeable C-contiguous"):
        module.Front(robot.model, wbc.data, list(robot.foot_frames), *args)
    with pytest.raises(ValueError, match="not a Pinocchio Model"):
        module.Front(object(), wbc.data, [0, 0, 0, 0], *wbc_args(wbc))


def wbc_args(wbc):
    return [
        wbc._Jt, wbc._dJv, wbc._A, wbc._b, wbc._C, wbc._l, wbc._u, wbc._hj, wbc._rt,
        wbc._Jw, wbc._g, wbc._H, wbc._Hc_qq, wbc._JtJw, wbc._wt, wbc._damping12,
        wbc._gains, wbc._q_nom,
    ]  # fmt: skip


def test_build_without_a_compiler_is_a_one_line_error(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "sim.native.build", "--force"],
        capture_output=True,
        text=True,
        env={"CXX": str(tmp_path / "no-such-compiler"), "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "no C++ compiler" in proc.stderr
    assert native.available()  # the built module is left as it was


def _world_pair(terrain="stones"):
    from sim.world import World, WorldConfig

    spec = TrialSpec(terrain=terrain, difficulty=0.5, seed=3)
    from bench.trial import terrain_for

    fast = World(terrain_for(spec), WorldConfig(native=True))
    slow = World(terrain_for(spec), WorldConfig(native=False))
    assert (fast.engine, slow.engine) == ("native", "python")
    return fast, slow


def _same_state(a, b):
    for name in a.__slots__:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, name
            np.testing.assert_array_equal(x, y, err_msg=name)
        else:
            assert x == y, name


def test_world_step_and_state_are_the_python_paths():
    """A torque sequence that walks the stand pose into a collapse (hips and thighs on the
    stones, loads tracked, then a friction patch that the compiled step hands back to the
    Python path, then a NaN torque): every state field, the foot forces, the terrain
    impulse and the divergence flag agree at every step."""
    from sim.world import FrictionPatch

    fast, slow = _world_pair()
    rng = np.random.default_rng(5)
    s_fast, s_slow = fast.reset(), slow.reset()
    _same_state(s_fast, s_slow)
    for world in (fast, slow):
        world.track_terrain_load(True)
    kp = 30.0
    q0 = s_fast.q.copy()
    for k in range(400):
        if k == 250:
            for world in (fast, slow):
                world.set_friction_patch(FrictionPatch(-5.0, 5.0, -5.0, 5.0, 0.1))
        if k == 300:
            for world in (fast, slow):
                world.set_friction_patch(None)
        tau = kp * (q0 - s_fast.q) - 1.0 * s_fast.dq + rng.normal(0.0, 2.0, 12)
        tau *= max(0.0, 1.0 - k / 200.0)  # the legs give way: trunk and thigh contacts
        if k == 390:
            tau[3] = np.nan
        fast.step(tau)
        slow.step(tau)
        s_fast, s_slow = fast.state(), slow.state()
        _same_state(s_fast, s_slow)
        assert fast.terrain_impulse == slow.terrain_impulse
        assert fast.diverged == slow.diverged
    assert s_fast.trunk_contact and s_fast.nonfoot_contact
    assert fast.diverged  # the NaN torque
    assert fast.terrain_impulse[0] > 0.0


def test_reference_and_swing_are_the_python_paths():
    """BodyReference.update over a command that accelerates, turns past its yaw lead and
    reverses, on footholds over slopes (the pitch filter, the lead clamp), and the swing
    references of every phase: bit for bit the Python arithmetic."""
    from controllers.gait import make_gait
    from controllers.reference import BodyReference, ReferenceConfig
    from controllers.swing import SwingConfig, swing_apex, swing_reference
    from sim.state import Command

    rng = np.random.default_rng(13)
    fast = BodyReference(ReferenceConfig(), native=True)
    slow = BodyReference(ReferenceConfig(), native=False)
    assert fast._native is not None and slow._native is None
    com = np.array([0.0, 0.0, 0.3])
    yaw = 0.0
    for k in range(600):
        cmd = Command(vx=1.5 * np.sin(k / 60), vy=0.3 * np.cos(k / 40), yaw_rate=2.0 * (k > 300))
        feet = rng.normal(0.0, 0.25, (4, 3)) + np.array([com[0], com[1], 0.1 * np.sin(k / 50)])
        a = fast.update(0.002, com, yaw, cmd, feet, 0.022)
        b = slow.update(0.002, com, yaw, cmd, feet, 0.022)
        for name in ("pos", "vel", "rpy", "omega"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        com = com + rng.normal(0.0, 0.004, 3)  # the robot lags and wanders
        yaw = float(yaw + rng.normal(0.0, 0.01))
    assert abs(a.pos[0] - com[0]) > 0 and a.rpy[1] != 0.0
    module = native.module()
    gait, cfg = make_gait("trot"), SwingConfig()
    for t in np.linspace(0.0, 0.6, 97):
        phase = gait.phase(float(t))
        p0, pf = rng.normal(0, 0.3, (4, 3)), rng.normal(0, 0.3, (4, 3))
        base_z = float(rng.uniform(0.1, 0.4))
        s = gait.swing_progress_of(phase)
        apex = swing_apex(p0[:, 2], pf[:, 2], cfg, base_z)
        want = swing_reference(p0, pf, apex, s, gait.swing_time)
        got = module.swing(
            phase, gait.duty, gait.swing_time, p0, pf, base_z, cfg.clearance,
            cfg.max_apex_below_hip,
        )  # fmt: skip
        for x, y in zip(got, want, strict=True):
            np.testing.assert_array_equal(x, y)
        rpy = rng.uniform(-3, 3, 3)
        np.testing.assert_array_equal(module.rpy_to_rot(rpy), rpy_to_rot(rpy))


def test_another_daqp_release_solves_through_python(monkeypatch):
    """The compiled solve declares DAQP 0.11's structs: with another release installed the
    set-up stays compiled and the solve goes through `daqp.solve`, with the same result."""
    from controllers.hotqp import DaqpHot

    monkeypatch.setattr(DaqpHot, "version", lambda self: "0.12.0")
    robot = load_pinocchio("go2")
    other = WholeBodyController(robot, WBCConfig(native=True))
    assert other.engine == "native" and not other._native_solve
    monkeypatch.undo()
    fast = WholeBodyController(robot, WBCConfig(native=True))
    assert fast._native_solve
    case = _random_case(robot, np.random.default_rng(2), [True, False, False, True])
    np.testing.assert_array_equal(other.compute(*case).tau, fast.compute(*case).tau)


def test_the_compiled_state_is_a_frozen_robot_state():
    """World.state's object, made without RobotState's __init__, is one: equal field by field
    to the one its __init__ makes from the same values, frozen, replaceable, and its arrays
    freed with it (no reference leaked)."""
    import dataclasses
    import gc
    import weakref

    from bench.trial import terrain_for
    from sim.state import RobotState
    from sim.world import World, WorldConfig

    spec = TrialSpec(planner="raibert", terrain="rough", difficulty=0.5, seed=0, duration=0.3)
    world = World(terrain_for(spec), WorldConfig())
    world.reset(world.stand_configuration((0.0, 0.0), 0.3))
    for _ in range(20):
        world.step(np.zeros(12))
    state = world.state()
    assert type(state) is RobotState
    _same_state(state, RobotState(*world._native.state_fields()))
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.t = 0.0  # type: ignore[misc]
    assert dataclasses.replace(state, t=1.0).pos is state.pos
    ref = weakref.ref(state.pos)
    del state
    gc.collect()
    assert ref() is None
