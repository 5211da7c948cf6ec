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
