"""Safety guards: kinematic workspace, sagittal side, clearance, support margin."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from planners.base import PlanContext
from planners.guards import (
    GuardConfig,
    SafetyGuards,
    convex_hull,
    leg_workspace,
    support_geometry,
    support_margin,
)
from sim.robot import hip_positions_body, load_pinocchio, nominal_feet_body
from sim.state import Command, RobotState, rpy_to_rot
from sim.terrain import Heightfield

FOOT_R = 0.022
BASE = np.array([0.0, 0.0, 0.29])


def _ctx(contact=(True, True, True, True), com_xy=(0.0, 0.0), feet=None) -> PlanContext:
    """Level base at BASE, no motion, flat ground at 0; stand feet unless given."""
    R = rpy_to_rot(np.zeros(3))
    robot = load_pinocchio("go2")
    if feet is None:
        feet = BASE[None, :] + nominal_feet_body(robot)
    com = np.array([com_xy[0], com_xy[1], 0.27])
    state = RobotState(
        t=1.0, pos=BASE.copy(), quat=np.array([1.0, 0, 0, 0]), R=R, rpy=np.zeros(3),
        vel=np.zeros(3), omega=np.zeros(3), q=np.zeros(12), dq=np.zeros(12),
        q_pin=np.zeros(19), v_pin=np.zeros(18), foot_pos=np.asarray(feet, dtype=float),
        foot_contact=np.asarray(contact), foot_force=np.zeros((4, 3)), com=com,
        nonfoot_contact=False, trunk_contact=False,
    )  # fmt: skip
    hips = hip_positions_body(robot)
    hips[:, 2] = 0.0
    return PlanContext(
        state=state, terrain=Heightfield(np.zeros((60, 60)), 0.04, (-1.2, -1.2)),
        command=Command(), contact=np.asarray(contact, dtype=bool),
        time_to_touchdown=np.full(4, 0.1), stance_time=0.15, swing_time=0.15,
        hips_body=hips, body_height=0.27, foot_radius=FOOT_R,
    )  # fmt: skip


def _stand_footholds() -> np.ndarray:
    f = BASE[None, :] + nominal_feet_body(load_pinocchio("go2"))
    f[:, 2] = FOOT_R
    return f


# ----------------------------------------------------------------------------- workspace
def test_workspace_comes_from_the_kinematic_model():
    ws = leg_workspace()
    robot = load_pinocchio("go2")
    m = robot.model
    # Go2: hip-to-thigh offset 0.0955 m, thigh = calf = 0.213 m, knee limit -0.838 rad.
    calf = robot.q_idx[2]
    q_knee = float(m.upperPositionLimit[calf])
    r_leg = 2 * 0.213 * math.cos(0.5 * abs(q_knee))
    assert ws.r_max == pytest.approx(np.full(4, math.hypot(0.0955, r_leg)), abs=1e-6)
    # random joint configurations inside the limits are inside the region
    rng = np.random.default_rng(1)
    data = m.createData()
    q = robot.neutral_stand(height=0.0)
    for _ in range(50):
        leg = int(rng.integers(4))
        idx = robot.q_idx[3 * leg : 3 * leg + 3]
        q[idx] = rng.uniform(m.lowerPositionLimit[idx], m.upperPositionLimit[idx])
        pin.framesForwardKinematics(m, data, q)
        rel = data.oMf[robot.foot_frames[leg]].translation - ws.hip[leg]
        assert ws.contains(np.array([leg]), rel[None, :], tol=0.02)[0]
        q[idx] = robot.desc.stand_q


def test_clamp_projects_out_of_reach_target_onto_the_boundary():
    guards = SafetyGuards()
    ws = guards.workspace
    margin = guards.cfg.reach_margin
    target = _stand_footholds()
    target[0, 0] += 1.0  # FL 1 m ahead of its hip: out of reach
    res = guards.apply(_ctx(), target)
    assert res.workspace_clamps == 1 and res.clamps == 1 and res.counters["guard_clamps"] == 1
    np.testing.assert_allclose(res.footholds[1:], target[1:])  # reachable ones untouched
    p = res.footholds[0]
    assert p[2] == pytest.approx(FOOT_R)  # still on the ground
    rel = p - BASE - ws.hip[0]
    leg = np.array([0])
    assert ws.contains(leg, rel[None, :], margin=margin, tol=1e-6)[0]
    # on the boundary: 5 mm further out along the clamp direction leaves the region
    out = rel.copy()
    out[0:2] += 0.005 * (target[0, 0:2] - p[0:2]) / np.linalg.norm(target[0, 0:2] - p[0:2])
    assert not ws.contains(leg, out[None, :], margin=margin)[0]
    assert np.linalg.norm(rel) == pytest.approx(ws.r_max[0] - margin, abs=1e-6)
    assert p[0] > target[0, 0] - 1.0  # moved forward as far as it could


def test_a_target_below_the_reach_keeps_its_xy():
    """A foothold deeper below the hip than the leg reaches (the next stair down while the body
    is on the one above) is left where the planner put it: no xy reaches it, and pulling it
    in under the hip put the foot on the stair's edge. A shallower one is still clamped."""
    ws = SafetyGuards().workspace
    leg = np.array([0, 0])
    r_hi = ws.r_max[0] - 0.02
    rel = np.array([[0.15, 0.02, -(r_hi + 0.03)], [0.35, 0.02, -0.25]])
    out, changed = ws.clamp(leg, rel, margin=0.02)
    np.testing.assert_allclose(out[0], rel[0])
    assert not changed[0]
    assert changed[1] and np.hypot(out[1, 0], out[1, 1]) < np.hypot(rel[1, 0], rel[1, 1])


def test_reachable_targets_are_untouched():
    guards = SafetyGuards()
    res = guards.apply(_ctx(), _stand_footholds())
    np.testing.assert_allclose(res.footholds, _stand_footholds())
    assert res.clamps == 0 and res.scalings == 0 and res.residual_scale == 1.0


def test_side_guard_keeps_legs_on_their_side():
    guards = SafetyGuards(cfg=GuardConfig(side_margin=0.02, clearance=False))
    target = _stand_footholds()
    target[0, 1] = -0.05  # FL (left) across the sagittal plane
    target[3, 1] = 0.01  # RR (right) across it
    res = guards.apply(_ctx(), target)
    assert res.side_clamps == 2
    assert res.footholds[0, 1] == pytest.approx(0.02)
    assert res.footholds[3, 1] == pytest.approx(-0.02)
    np.testing.assert_allclose(res.footholds[[1, 2]], target[[1, 2]])


def test_clearance_guard_pushes_footholds_apart_symmetrically():
    guards = SafetyGuards(cfg=GuardConfig(side_margin=0.0))
    target = _stand_footholds()
    target[2, 0:2] = [0.05, 0.10]  # RL right behind FL... 0.02 m from it
    target[0, 0:2] = [0.07, 0.10]
    mid = 0.5 * (target[0, 0:2] + target[2, 0:2])
    res = guards.apply(_ctx(), target)
    assert res.clearance_pushes == 1
    d = np.linalg.norm(res.footholds[0, 0:2] - res.footholds[2, 0:2])
    assert d == pytest.approx(0.08)
    np.testing.assert_allclose(0.5 * (res.footholds[0, 0:2] + res.footholds[2, 0:2]), mid)
    xy = res.footholds[:, 0:2]
    dist = np.linalg.norm(xy[:, None] - xy[None, :], axis=-1)
    assert dist[np.triu_indices(4, 1)].min() >= 0.08 - 1e-9


# ----------------------------------------------------------------------------- support
def test_support_margin_square_segment_triangle():
    sq = np.array([[0.2, 0.2], [-0.2, 0.2], [-0.2, -0.2], [0.2, -0.2]])
    assert support_margin(sq, [0.0, 0.0]) == pytest.approx(0.2)  # + half side
    assert support_margin(sq, [0.1, 0.05]) == pytest.approx(0.1)
    assert support_margin(sq, [0.3, 0.0]) == pytest.approx(-0.1)  # outside
    assert support_margin(sq, [0.3, 0.3]) == pytest.approx(-0.1 * math.sqrt(2))
    geo = support_geometry(sq, [0.0, 0.0])
    assert geo.area == pytest.approx(0.16) and geo.min_edge == pytest.approx(0.4)
    assert geo.vertices.shape == (4, 2)
    seg = np.array([[0.2, 0.1], [-0.2, -0.1]])
    assert support_margin(seg, [0.0, 0.0]) == pytest.approx(0.0)
    n = np.array([-0.1, 0.2]) / math.hypot(0.1, 0.2)
    assert support_margin(seg, 0.05 * n) == pytest.approx(-0.05)
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    assert support_margin(tri, [0.25, 0.25]) == pytest.approx(0.25)
    assert support_margin(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), [1.0, 0.5]) == (
        pytest.approx(-0.5)
    )  # collinear: a segment
    assert convex_hull(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])).shape == (2, 2)
    assert math.isnan(support_margin(np.zeros((0, 2)), [0.0, 0.0]))  # sim.geometry: no polygon


def test_support_guard_scales_motion_and_residual():
    guards = SafetyGuards()
    fh = _stand_footholds()
    res = guards.apply(_ctx(), fh, residual=np.ones((4, 3)))
    assert res.margin == pytest.approx(0.142) and res.residual_scale == 1.0
    # trot diagonal FL-RR, COM 0.1 m off the diagonal: margin -0.1 -> scale 2/3
    feet = fh.copy()
    ctx = _ctx(contact=(True, False, False, True), feet=feet)
    diag = feet[3, 0:2] - feet[0, 0:2]
    normal = np.array([-diag[1], diag[0]]) / np.linalg.norm(diag)
    com = 0.5 * (feet[0, 0:2] + feet[3, 0:2]) + 0.1 * normal
    ctx = _ctx(contact=(True, False, False, True), feet=feet, com_xy=com)
    res = guards.apply(ctx, fh, residual=np.ones((4, 3)))
    assert res.margin == pytest.approx(-0.1)
    assert res.residual_scale == pytest.approx((-0.1 + 0.2) / (-0.05 + 0.2))
    assert res.scalings == 1 and res.counters["guard_scalings"] == 1
    np.testing.assert_allclose(res.residual, res.residual_scale)
    far = 0.5 * (feet[0, 0:2] + feet[3, 0:2]) + 0.5 * normal
    res = guards.apply(_ctx(contact=(True, False, False, True), feet=feet, com_xy=far), fh)
    assert res.residual_scale == 0.0 and res.residual is None
