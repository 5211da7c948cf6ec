"""bench.qp_scan: ProxSuite's variants solve the WBC's recorded QPs to DAQP's solutions."""

from __future__ import annotations

from bench import qp_scan


def test_scan_solves_the_recorded_qps_like_daqp():
    res = qp_scan.scan(duration=0.3, repeats=1)
    assert res["problems"] == 150  # 0.3 s at 500 Hz
    assert res["daqp_solve_us"] > 0
    rows = res["proxsuite"]
    assert set(rows) == {v.name for v in qp_scan.VARIANTS}
    for name, r in rows.items():
        assert r["failures"] == 0, name
        assert r["iterations_mean"] >= 0.0
    # the WBC's own settings (eps_abs 1e-6) reproduce DAQP's solution; a loose tolerance less
    default = rows[qp_scan.VARIANTS[0].name]["max_dev_from_daqp"]
    assert default < 1e-3
    assert rows["eps_abs 1e-4"]["max_dev_from_daqp"] >= default


def test_bad_arguments_exit_2(capsys):
    assert qp_scan.main(["--repeats", "0"]) == 2
    assert "repeats" in capsys.readouterr().err
