"""bench.manifest.version_mismatches and the warnings of bench.report / bench.replay."""

from __future__ import annotations

import json
from importlib import metadata

from bench import replay, report
from bench.manifest import PACKAGES, package_versions, version_mismatches, write_manifest


def test_a_manifest_made_on_these_versions_has_no_mismatch():
    real = {"packages": package_versions()}
    assert real["packages"]["mujoco"] == metadata.version("mujoco")
    assert version_mismatches(real) == []
    assert version_mismatches({}) == []  # a manifest that records no versions


def test_each_differing_package_is_one_line_naming_both_versions():
    packages = package_versions()
    running = packages["mujoco"]
    packages["mujoco"] = "0.0.1"
    packages["numpy"] = None  # recorded as not installed
    packages["no-such-dist-stepbench"] = "1.2.3"  # recorded, not installed now
    lines = version_mismatches({"packages": packages})
    assert lines == [
        f"mujoco: results made with 0.0.1, running {running}",
        "no-such-dist-stepbench: results made with 1.2.3, not installed now",
        f"numpy: results made without it, running {metadata.version('numpy')}",
    ]
    assert set(PACKAGES) - {"mujoco", "numpy"} <= set(packages)  # the rest agree


def _results_dir_with_stale_mujoco(tmp_path):
    d = tmp_path / "run"
    d.mkdir()
    write_manifest(d, {"packages": {**package_versions(), "mujoco": "0.0.1"}})
    return d


def test_report_and_replay_warn_on_stderr_and_carry_on(tmp_path, capsys):
    d = _results_dir_with_stale_mujoco(tmp_path)
    want = f"warning: mujoco: results made with 0.0.1, running {metadata.version('mujoco')}"
    # no trials.csv: both go on past the warning to their usual one-line error (exit 2)
    assert report.main([str(d)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0] == want and len(err) == 2 and err[1].startswith("error: cannot read")
    assert replay.main([str(d), "some-trial"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0] == want and len(err) == 2 and err[1].startswith("error: cannot read")


def test_no_warning_when_the_versions_agree(tmp_path, capsys):
    d = tmp_path / "run"
    d.mkdir()
    (d / "manifest.json").write_text(json.dumps({"packages": package_versions()}))
    assert report.main([str(d)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
