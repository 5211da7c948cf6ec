"""Three-legged stance: support geometry, the phase sequence, and the WBC's limp joint."""

import numpy as np
import pinocchio as pin

from controllers.fault_detect import DetectedFault
from controllers.three_leg import ThreeLegConfig, ThreeLegStance, incenter, support_margin
from controllers.wbc import LegPosture, WBCReference, WholeBodyController
from sim.robot import load_pinocchio
from sim.state import quat_wxyz_to_rot


def test_incenter_of_a_right_triangle_is_its_inradius_from_each_edge():
    tri = np.array([[0.0, 0.0], [0.38, 0.0], [0.0, 0.28]])
    c = incenter(tri)
    r = (0.38 + 0.28 - np.hypot(0.38, 0.28)) / 2
    assert np.allclose(c, [r, r])
    assert abs(support_margin(c, tri) - r) < 1e-12
    assert support_margin(np.array([0.3, 0.3]), tri) < 0  # outside


def _stance(leg=0):
    feet = np.array(
        [[0.19, 0.14, 0.02], [0.19, -0.14, 0.02], [-0.19, 0.14, 0.02], [-0.19, -0.14, 0.02]]
    )
    fault = DetectedFault(joint=3 * leg + 2, onset=1.0, time=1.012, capacity=0.0)
    return ThreeLegStance(ThreeLegConfig(), fault, 1.012, np.zeros(3), feet, 0.022)


def test_phases_lift_plant_brace_stand():
    s = _stance(0)
    cfg = s.cfg
    none = np.array([False, True, True, True])
    assert s.update(1.05, np.zeros(3), none) == "lift"
    assert not s.wbc_stance()[0] and s.leg_posture() is not None
    assert s.update(1.012 + cfg.lift_time, np.zeros(3), none) == "plant"
    assert s.update(1.2, np.zeros(3), np.ones(4, dtype=bool)) == "brace"
    assert s.wbc_stance().all() and s.leg_posture() is None
    inside = np.array([*s.target[0:2], 0.27])
    assert s.update(1.3, inside, np.ones(4, dtype=bool)) == "brace"  # brace_min not yet
    assert s.update(1.2 + cfg.brace_min, inside, np.ones(4, dtype=bool)) == "stand"
    p = s.leg_posture()
    assert p is not None and p.q[0] > 0  # left leg: the hip turns outward (+)
    assert not s.wbc_stance()[0]


def test_com_reference_ends_at_the_incentre():
    s = _stance(3)
    pos, vel = s.com_reference(5.0)
    assert np.allclose(pos[0:2], incenter(s.support)) and np.allclose(vel, 0.0)
    assert abs(pos[2] - (0.02 - 0.022 + s.cfg.com_height)) < 1e-12


def test_wbc_holds_a_limp_calf_at_zero_torque():
    robot = load_pinocchio("go2")
    wbc = WholeBodyController(robot)
    q = robot.neutral_stand(0.28)
    v = np.zeros(robot.model.nv)
    cap = np.ones(12)
    cap[2] = 0.0
    wbc.set_capacity(cap)
    wbc.set_leg_posture(LegPosture(leg=0, q=(0.15, 1.6, -1.6), weight=(2.0, 2.0, 0.0)))
    d = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d, q)
    feet = np.array([d.oMf[f].translation for f in robot.foot_frames])
    pin.centerOfMass(robot.model, d, q)
    stance = np.array([False, True, True, True])
    forces = np.zeros((4, 3))
    forces[1:, 2] = robot.mass * 9.81 / 3
    ref = WBCReference(
        com_pos=d.com[0].copy(),
        com_vel=np.zeros(3),
        com_acc=np.zeros(3),
        R=np.eye(3),
        omega=np.zeros(3),
        ang_acc=np.zeros(3),
        stance=stance,
        forces=forces,
        foot_pos=feet,
        foot_vel=np.zeros((4, 3)),
        foot_acc=np.zeros((4, 3)),
    )
    out = wbc.compute(q, v, ref, feet, quat_wxyz_to_rot(np.array([1.0, 0, 0, 0])))
    assert out.ok
    assert abs(out.tau[2]) <= 0.05 + 1e-6  # the lost calf
    assert np.allclose(out.forces[0], 0.0)  # the lifted foot carries nothing
    assert out.qdd[robot.v_idx[1]] > 0  # the thigh accelerates towards its lift target


def test_capture_step_goes_to_the_midline_and_ends_in_stand():
    feet = np.array(
        [[0.19, 0.14, 0.02], [0.19, -0.14, 0.05], [-0.19, 0.14, 0.02], [-0.19, -0.14, 0.02]]
    )
    fault = DetectedFault(joint=2, onset=1.0, time=1.012, capacity=0.0)  # FL calf
    contact = np.array([True, True, False, True])  # RL in the air
    footholds = feet.copy()
    footholds[2, 0] += 0.05
    capture = np.array([0.25, 0.0, 0.02])
    s = ThreeLegStance(
        ThreeLegConfig(), fault, 1.0, np.zeros(3), feet, 0.022, contact, footholds, capture
    )
    assert s.strategy == "capture" and s.phase == "capture" and s.partner == 1
    assert np.allclose(s.feet[1], capture) and np.allclose(s.feet[2], footholds[2])
    assert not s.wbc_stance()[1] and not s.wbc_stance()[2]  # partner and RL not supports yet
    pos, vel, acc = s.landing(1.0 + s.cfg.capture_time / 2)
    assert pos[1, 2] > capture[2] + 0.01  # the capture step lifts the foot
    end, _, _ = s.landing(1.0 + 1.0)
    assert np.allclose(end[1], capture - [0, 0, 0.01])
    down = np.ones(4, dtype=bool)
    assert s.update(1.01, np.zeros(3), down) == "capture"  # too early to count as landed
    landed = feet.copy()
    landed[1] = capture
    assert s.update(1.0 + s.cfg.capture_time, np.zeros(3), down, landed) == "stand"
    assert support_margin(np.zeros(2), s.support) > 0.05  # the tricycle holds the COM


def _step_field(step_x: float = 0.0, rise: float = 0.1):
    """A field 2 m x 2 m (1 cm vertices) that rises by `rise` at x = step_x."""
    from sim.terrain import Heightfield

    xs = -1.0 + 0.01 * np.arange(201)
    heights = np.where(xs[None, :] >= step_x, rise, 0.0) * np.ones((201, 1))
    return Heightfield(heights=heights, resolution=0.01, origin=(-1.0, -1.0))


def test_flattest_spot_steps_off_an_edge_to_the_nearest_flat_ground():
    from controllers.three_leg import FOOT_SPAN, flattest_spot

    field = _step_field()
    at_edge = np.array([0.005, 0.3])
    assert np.array_equal(flattest_spot(field, at_edge, 0.0), at_edge)  # no search: as is
    spot = flattest_spot(field, at_edge, 0.06)
    # the nearest candidate whose foot span lies on one side of the step: 4 cm up the step
    # (x = 0.045; the -x side needs 0.035 + the 1 cm ramp of the triangles)
    assert abs(spot[0] - at_edge[0]) >= FOOT_SPAN and np.hypot(*(spot - at_edge)) <= 0.06
    assert spot[1] == at_edge[1]
    h = field.height(spot[0] + FOOT_SPAN * np.array([0, 1, -1, 0, 0]), spot[1] + np.zeros(5))
    assert np.ptp(h) == 0.0
    flat = np.array([0.5, 0.3])
    assert np.array_equal(flattest_spot(field, flat, 0.06), flat)  # already flat: stays


def test_the_capture_foothold_stands_on_the_map_at_its_own_place():
    """The partner's capture step takes the map's height where it lands (+ the foot radius),
    not that of the partner's planned foothold elsewhere; without a map, the latter."""
    from controllers.stack import LocomotionStack
    from sim.state import Command
    from sim.world import World

    field = _step_field(step_x=0.22, rise=0.06)  # the feet stand below it, FR's capture above
    world = World(field)
    state = world.reset(world.stand_configuration((0.0, 0.0), 0.0))
    stack = LocomotionStack(world.robot, world.dt)
    stack.step(state, state.foot_pos.copy(), Command(0.3, 0.0, 0.0))
    stack._footholds = state.foot_pos.copy()  # planned footholds on the low ground
    blind = stack._capture_foothold(state, 0)  # FL lost: FR captures
    assert blind[2] == stack._footholds[1, 2]
    stack.terrain = field
    seen = stack._capture_foothold(state, 0)
    assert np.allclose(seen[0:2], blind[0:2])  # capture_search 0: the same place
    assert seen[0] > 0.23  # beyond FR's hip (0.19 m ahead of the base) by capture_lead
    assert seen[2] == field.height(seen[0], seen[1]) + stack.foot_radius
    assert abs(seen[2] - (0.06 + stack.foot_radius)) < 1e-9
    assert blind[2] < 0.03  # what the stack aimed at before: the low ground
