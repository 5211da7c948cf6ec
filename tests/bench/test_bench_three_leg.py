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
