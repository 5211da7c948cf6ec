"""The three-legged walk's schedule, footholds, swing and MPC horizon."""

import numpy as np

from controllers.three_leg_gait import ThreeLegGait, TripodGaitConfig

FEET = np.array([[0.22, 0.0, 0.02], [0.19, -0.14, 0.02], [-0.19, 0.14, 0.02], [-0.19, -0.14, 0.02]])
HEALTHY = np.array([True, True, True, False])  # RR lost; FL is the partner at the midline


def _gait(speed=0.3, sway=0.0):
    cfg = TripodGaitConfig(sway=sway)
    return ThreeLegGait(cfg, (1, 2, 0), 0.0, np.zeros(3), FEET, 0.0, speed)


def test_speed_is_reduced_and_one_leg_swings_per_slot():
    g = _gait(0.3)
    cfg = g.cfg
    assert np.allclose(g.vel, [cfg.max_speed, 0, 0])
    assert g.swinging(0.5 * cfg.stance_time) == (-1, 0.0)
    leg, s = g.swinging(cfg.stance_time + 0.5 * cfg.swing_time)
    assert leg == 1 and abs(s - 0.5) < 1e-9
    assert g.swinging(g.slot + cfg.stance_time + 1e-6)[0] == 2
    assert g.swinging(2 * g.slot + cfg.stance_time + 1e-6)[0] == 0
    c = g.contact(cfg.stance_time + 0.01, HEALTHY)
    assert c.tolist() == [True, False, True, False]


def test_footholds_keep_the_offsets_half_a_cycle_ahead():
    g = _gait(0.1)
    f = g.foothold(0)  # FR, touching down at the end of slot 0
    com_td = g.vel * g.slot
    assert np.allclose(f[0:2], (com_td + FEET[1] + 0.5 * g.period * g.vel)[0:2])
    assert f[2] == FEET[1, 2]
    assert g.foothold(3)[0] - g.foothold(0)[0] > 0.9 * g.period * 0.1  # one cycle later


def test_swing_reaches_its_foothold_and_the_horizon_uses_it():
    g = _gait(0.1)
    cfg = g.cfg
    t_mid = cfg.stance_time + 0.5 * cfg.swing_time
    g.update(cfg.stance_time + 1e-6, FEET)  # lift-off of FR recorded
    pos, vel, _ = g.swing(t_mid)
    assert pos[1, 2] > FEET[1, 2] + 0.03 and vel[1, 0] > 0
    table, feet = g.horizon(0.0, 20, 0.03, HEALTHY, FEET)
    assert table.shape == (20, 4) and feet.shape == (20, 4, 3)
    assert not table[:, 3].any()  # the lost leg never supports
    j = int(np.ceil(g.slot / 0.03))  # first step after FR's touchdown
    assert np.allclose(feet[j, 1], g.foothold(0))
    assert np.allclose(feet[0, 2], FEET[2])


def test_sway_moves_towards_the_line_of_the_two_supports():
    g = _gait(0.0, sway=0.5)  # standing still: only the sway moves the reference
    cfg = g.cfg
    p, _ = g.com_reference(cfg.stance_time)  # FR steps next: RL and FL hold the robot
    a, b = FEET[2, 0:2], FEET[0, 0:2]
    e = (b - a) / np.linalg.norm(b - a)

    def cross(u, w):
        return u[0] * w[1] - u[1] * w[0]

    dist = abs(cross(e, -a))  # COM (origin) to the RL-FL line
    moved = abs(cross(e, p[0:2] - a))
    assert abs(moved - 0.5 * dist) < 1e-9
    p0, _ = g.com_reference(0.0)
    assert np.allclose(p0, 0.0)  # the sway ramps in from zero


def test_timing_shown_to_planners_follows_the_step_order():
    """Each healthy leg's time to touchdown is the end of its next slot (the swinging leg's:
    of this one); the lost leg is in the air with a finite time; the feet around the base
    are where they stand."""
    g = _gait(0.1)
    cfg = g.cfg
    t = cfg.stance_time + 0.5 * cfg.swing_time  # FR swings in slot 0
    contact, ttd = g.timing(t)
    assert contact.tolist() == [True, False, True, False]
    assert np.allclose(ttd[[1, 2, 0]], [g.slot - t, 2 * g.slot - t, 3 * g.slot - t])
    assert np.isfinite(ttd[3]) and ttd[3] > 0
    contact, ttd = g.timing(g.slot + 0.01)  # slot 1 (RL next), all three down
    assert contact.tolist() == [True, True, True, False]
    assert np.allclose(ttd[[2, 0, 1]], g.slot - 0.01 + np.array([0, 1, 2]) * g.slot)
    assert np.allclose(g.hips_body[:, 0:2], FEET[:, 0:2])  # base at the origin, yaw 0
    assert g.stance_time == g.period - cfg.swing_time


def test_a_planned_foothold_moves_the_next_step_within_plan_reach():
    g = _gait(0.1)
    own = g.foothold(0)  # FR's next step
    plan = np.tile(own, (4, 1))
    plan[1] = own + [0.03, -0.02, 0.05]  # inside the reach: taken as it is, height too
    g.set_plan(plan)
    assert np.allclose(g.foothold(0), plan[1])
    plan[1] = own + [0.3, 0.4, 0.0]  # 0.5 m away: moved plan_reach towards it
    g.set_plan(plan)
    f = g.foothold(0)
    assert np.allclose(f[0:2], own[0:2] + g.cfg.plan_reach * np.array([0.6, 0.8]))
    assert np.allclose(g.foothold(3), _gait(0.1).foothold(3))  # a later cycle: the walk's own
    g.set_plan(None)
    assert np.allclose(g.foothold(0), own)
    off = ThreeLegGait(
        TripodGaitConfig(sway=0.0, plan_reach=0.0), (1, 2, 0), 0.0, np.zeros(3), FEET, 0.0, 0.1
    )
    off.set_plan(plan)
    assert np.allclose(off.foothold(0), own)
