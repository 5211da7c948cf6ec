"""The torque-residual detector: silent on healthy joints and fault-free motion, fires on a
constructed fault with a known onset, and measures the applied fraction of the command."""

import numpy as np

from controllers.fault_detect import ActuatorFaultDetector, DetectorConfig
from controllers.stack import StackConfig
from episode import Episode
from planners import make_planner
from sim.faults import FaultInjector, JointFault
from sim.state import Command
from sim.terrain_families import make_terrain

DT = 0.002


def _feed(det, tau, applied, ticks, t0=0.0):
    """A unit-inertia joint model: q̈ = applied torque; one record / observe per tick.
    `applied` may be a function of the tick index."""
    M = np.zeros((12, 18))
    M[:, 6:18] = np.eye(12)
    v = np.zeros(18)
    for k in range(ticks):
        det.record(t0 + k * DT, v, M, np.zeros(12), np.zeros((12, 18)), tau)
        v = v.copy()
        v[6:18] += (applied(k) if callable(applied) else applied) * DT
        det.observe(v, np.zeros((4, 3)))
    return det


def test_healthy_joints_give_zero_residual():
    tau = np.linspace(-20, 20, 12)
    det = _feed(ActuatorFaultDetector(DT), tau, tau, 50)
    assert det.detected is None
    assert np.abs(det.max_abs_residual).max() < 1e-9


def test_lost_joint_detected_after_persist_ticks_with_its_capacity():
    tau = np.full(12, 8.0)
    applied = tau.copy()
    applied[5] = 0.3 * tau[5]  # FR calf keeps 30 %
    cfg = DetectorConfig(persist=5)
    det = _feed(ActuatorFaultDetector(DT, cfg), tau, applied, 4)
    assert det.detected is None  # four fault ticks: not yet
    det = _feed(det, tau, applied, 1, t0=4 * DT)
    f = det.detected
    assert f is not None and f.joint == 5 and f.kind == "calf" and f.leg == 1
    assert abs(f.capacity - 0.3) < 1e-9
    assert f.onset == 0.0 and abs(f.time - 5 * DT) < 1e-12


def test_a_brake_whose_torque_grows_is_reported_locked():
    tau = np.full(12, 8.0)

    def applied(k):
        a = tau.copy()
        a[2] = (0.1 + 0.08 * k) * tau[2]  # FL calf: a brake winding up
        return a

    f = _feed(ActuatorFaultDetector(DT), tau, applied, 6).detected
    assert f is not None and f.joint == 2 and f.locked
    weak = tau.copy()
    weak[2] = 0.3 * tau[2]
    f = _feed(ActuatorFaultDetector(DT), tau, weak, 6).detected
    assert f is not None and not f.locked


def test_small_commands_do_not_trigger():
    tau = np.full(12, 2.0)  # below r_min even when fully lost
    det = _feed(ActuatorFaultDetector(DT), tau, np.zeros(12), 100)
    assert det.detected is None


def _episode(gait, vx, faults=(), duration=1.0, terrain="flat"):
    ep = Episode(
        make_terrain(terrain, 0.6 if terrain != "flat" else 0.0, 1),
        make_planner("raibert"),
        seed=1,
        duration=duration,
        command=Command(vx, 0.0, 0.0),
        stack_cfg=StackConfig(gait=gait),
    )
    ep.faults = FaultInjector(list(faults))
    return ep


def test_silent_in_a_fault_free_trot_on_rough_ground():
    ep = _episode("trot", 0.5, duration=1.5, terrain="rough")
    assert ep.run() == "time_limit"
    det = ep.stack.detector
    assert det.detected is None
    assert det.max_abs_residual.max() < det.cfg.r_min / 2


def test_detects_a_calf_loss_at_its_onset():
    onset = 0.6
    ep = _episode("stand", 0.0, [JointFault("calf_loss", "RR", "calf", "zero", onset)], 0.7)
    ep.run()
    f = ep.stack.detector.detected
    assert f is not None and f.joint == 11
    assert onset - DT <= f.onset <= onset + 2 * DT
    assert f.time - onset < 0.02  # latency: persist + 1 ticks
    assert f.capacity < 0.05
