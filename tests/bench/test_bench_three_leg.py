"""A standing robot survives a lost calf on three legs (one short real trial)."""

from bench.three_leg import RecoveryCase, run_case


def test_standing_recovery_of_a_front_leg():
    row = run_case(RecoveryCase(leg="FL", seed=0, fault_window=(0.5, 0.6), after=1.6))
    assert row["survived"], row
    assert row["detected_joint"] == "FL_calf"
    assert row["detection_latency_s"] < 0.03
    assert row["recovered"]  # height within 5 cm of the three-legged stand by 1.5 s
    assert abs(row["final_height_m"] - row["stand_height_three_m"]) < 0.05


def test_trotting_recovery_of_a_front_leg():
    row = run_case(
        RecoveryCase(
            leg="FR",
            seed=1,
            mode="trot",
            vx=0.3,
            fault_window=(1.0, 1.2),
            duration=2.6,
        )
    )
    assert row["survived"], row
    assert row["detected_joint"] == "FR_calf"
    assert row["recovered"]


def test_recovery_time_is_the_start_of_the_first_hold_in_the_band():
    import numpy as np

    from bench.three_leg import recovery_time

    t = np.arange(0.0, 3.0, 0.01)
    z = np.full_like(t, 0.26)
    assert recovery_time(t, z, 1.0, 0.26, 0.05) == 0.0  # never left
    z[(t >= 1.0) & (t < 1.4)] = 0.15  # a dip after the fault
    z[(t >= 1.6) & (t < 1.7)] = 0.15  # and a second, shorter one
    assert abs(recovery_time(t, z, 1.0, 0.26, 0.05) - 0.7) < 1e-9
    z[t >= 2.0] = 0.15  # never settles again
    assert recovery_time(t, z, 1.0, 0.26, 0.05) is None


def test_a_lost_thigh_while_trotting_is_carried_on_three_legs():
    row = run_case(
        RecoveryCase(
            leg="RR",
            seed=0,
            mode="trot",
            vx=0.3,
            fault_window=(1.0, 1.2),
            duration=2.6,
            joint="thigh",
        )
    )
    assert row["detected_joint"] == "RR_thigh"
    assert row["three_leg_since_s"] is not None
    assert row["survived"], row


def test_a_locked_calf_is_reported_and_the_robot_stays_on_four_legs():
    row = run_case(
        RecoveryCase(leg="FL", seed=0, fault_window=(0.5, 0.6), after=1.0, fault_mode="lock")
    )
    assert row["detected_joint"] == "FL_calf"
    assert row["three_leg_since_s"] is None
    assert row["survived"]


def _walk_on_three_legs(dy: float, reach: float):
    """Trot into a lost FR calf at 1 s and walk on three legs to 2.35 s (the walk starts at
    about 1.75 s, its first step lands at about 2.14 s) with a Raibert planner whose footholds
    move dy sideways once it is shown the three-legged walk; the walk and the contexts the
    planner saw on it."""
    from controllers.stack import StackConfig
    from controllers.three_leg_gait import TripodGaitConfig
    from episode import Episode
    from planners.base import FootholdPlan
    from planners.raibert import RaibertPlanner
    from sim.faults import FaultInjector, JointFault
    from sim.state import Command
    from sim.terrain_families import make_terrain

    seen = []

    class Shifted(RaibertPlanner):
        def plan(self, ctx):
            fh = super().plan(ctx).footholds.copy()
            if ctx.command.vx < 0.2:  # the walk's 0.1 m/s, not the 0.3 m/s trot
                seen.append((ctx.contact.copy(), ctx.time_to_touchdown.copy()))
                fh[:, 1] += dy
            return FootholdPlan(fh)

    cfg = StackConfig(gait="trot", three_leg_gait=TripodGaitConfig(plan_reach=reach))
    ep = Episode(
        make_terrain("flat", 0.0, 0),
        Shifted(),
        seed=0,
        duration=2.35,
        command=Command(0.3, 0.0, 0.0),
        stack_cfg=cfg,
    )
    ep.faults = FaultInjector([JointFault("calf_zero", "FR", "calf", "zero", 1.0, 0.0)])
    assert ep.run() == "time_limit"
    assert ep.stack._walk3 is not None
    return ep.stack._walk3, seen


def test_planners_shape_the_three_legged_steps():
    """On three legs the planner is shown the walk (its speed, the lost leg in the air, each
    healthy leg's time to its next touchdown) and its footholds move the steps: the walk's
    first step lands 3 cm to the side when the planner's footholds are 3 cm to the side
    (plan_reach 0 ignoring them is tests/controllers/test_three_leg_gait.py's)."""
    import numpy as np

    base, seen = _walk_on_three_legs(0.0, 0.08)
    healthy = [0, 2, 3]
    assert seen
    for contact, ttd in seen:
        assert not contact[1] and np.all(ttd[healthy] > 0)
        assert np.all(ttd[healthy] <= base.period + 1e-9)
    first = base.order[0]
    moved, _ = _walk_on_three_legs(0.03, 0.08)
    assert abs(moved.stance_pos[first, 1] - base.stance_pos[first, 1] - 0.03) < 0.01
