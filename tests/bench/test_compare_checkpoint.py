"""bench.compare refuses a bad residual checkpoint before any trial: one line on stderr,
exit code 2, no output directory."""

from __future__ import annotations

import json
import shutil

import pytest

from bench import compare
from bench.grid import GridConfig
from bench.runner import check_learned_planners
from policies.features import ObsConfig
from policies.residual import DEFAULT_CHECKPOINT, config_to_dict, file_sha256

ARGS = [
    "--planners",
    "raibert,residual",
    "--terrain",
    "flat",
    "--difficulties",
    "0",
    "--seeds",
    "1",
    "--duration",
    "0.5",
    "--workers",
    "1",
    "--no-progress",
    "--no-report",
]


def _copy(tmp_path, name):
    ck = tmp_path / name
    shutil.copytree(DEFAULT_CHECKPOINT, ck)
    return ck


def _rehash(ck):
    """Make the manifest's hashes match the (altered) files again."""
    m = json.loads((ck / "manifest.json").read_text())
    m["files"] = {name: file_sha256(ck / name) for name in m["files"]}
    (ck / "manifest.json").write_text(json.dumps(m))


def missing(tmp_path):
    return tmp_path / "nope"


def garbage_files(tmp_path):
    ck = tmp_path / "garbage"
    ck.mkdir()
    for name in ("model.zip", "vecnormalize.pkl", "manifest.json"):
        (ck / name).write_bytes(b"\x00garbage\xff")
    return ck


def truncated_model(tmp_path):
    ck = _copy(tmp_path, "truncated")
    data = (ck / "model.zip").read_bytes()
    (ck / "model.zip").write_bytes(data[: len(data) // 2])
    return ck


def truncated_model_rehashed(tmp_path):
    ck = truncated_model(tmp_path)
    _rehash(ck)
    return ck


def garbage_vecnormalize_rehashed(tmp_path):
    ck = _copy(tmp_path, "vecnorm")
    (ck / "vecnormalize.pkl").write_bytes(b"not a pickle")
    _rehash(ck)
    return ck


def observation_size_mismatch(tmp_path):
    """The model was trained on the terrain patches; the manifest says blind (fewer inputs)."""
    ck = _copy(tmp_path, "blind")
    m = json.loads((ck / "manifest.json").read_text())
    m["env_config"]["obs"] = config_to_dict(ObsConfig(terrain=False))
    (ck / "manifest.json").write_text(json.dumps(m))
    return ck


@pytest.mark.parametrize(
    "make, message",
    [
        (missing, "no such file"),
        (garbage_files, "unreadable manifest"),
        (truncated_model, "sha256"),
        (truncated_model_rehashed, "cannot load model"),
        (garbage_vecnormalize_rehashed, "cannot load vecnormalize.pkl"),
        (observation_size_mismatch, "observation space"),
    ],
)
def test_bad_checkpoint_is_one_line_exit_2_nothing_written(make, message, tmp_path, capsys):
    ck = make(tmp_path)
    out = tmp_path / "out"
    rc = compare.main([*ARGS, "--checkpoint", str(ck), "--out", str(out)])
    captured = capsys.readouterr()
    err = captured.err
    assert rc == 2, err
    assert err.count("\n") == 1 and err.startswith("error: ") and message in err, err
    assert not out.exists()
    assert captured.out == ""


def test_the_unaltered_checkpoint_passes_the_check(tmp_path):
    ck = _copy(tmp_path, "good")
    grid = GridConfig(
        planners=("residual",), terrains=("flat",), difficulties=(0.0,), seeds=1, checkpoint=ck
    ).resolved()
    check_learned_planners(grid)  # does not raise
    check_learned_planners(GridConfig(planners=("residual",)).resolved())  # the default


def test_a_grid_without_a_learned_planner_does_not_load_the_checkpoint(tmp_path):
    ck = garbage_files(tmp_path)
    grid = GridConfig(planners=("raibert",), terrains=("flat",), checkpoint=str(ck)).resolved()
    check_learned_planners(grid)  # the checkpoint is unused: nothing to refuse


def test_rerun_planner_runs_only_that_planners_rows_after_its_checkpoint_changed(tmp_path, capsys):
    ck = _copy(tmp_path, "ck")
    out = tmp_path / "grid"
    args = [*ARGS, "--seeds", "2", "--checkpoint", str(ck), "--out", str(out)]
    assert compare.main(args) == 0
    before = {r.split(",", 1)[0]: r for r in (out / "trials.csv").read_text().splitlines()[1:]}
    m = json.loads((ck / "manifest.json").read_text())
    m["note"] = "another checkpoint at the same path"
    (ck / "manifest.json").write_text(json.dumps(m))
    capsys.readouterr()
    assert compare.main([*args, "--resume"]) == 2
    assert "checkpoint sha256" in capsys.readouterr().err
    assert compare.main([*args, "--rerun-planner", "residual"]) == 2  # needs --resume
    assert compare.main([*args, "--resume", "--rerun-planner", "residual"]) == 0
    assert "2 of 4 trials run" in capsys.readouterr().out
    after = {r.split(",", 1)[0]: r for r in (out / "trials.csv").read_text().splitlines()[1:]}
    assert set(after) == set(before)
    assert all(after[k] == before[k] for k in after if k.startswith("raibert-"))
    runs = json.loads((out / "manifest.json").read_text())["runs"]
    assert runs[-1]["rerun_planners"] == ["residual"] and runs[-1]["trials"] == 2
    assert compare.main([*args, "--resume", "--rerun-planner", "quadsdk"]) == 2
    assert "valid: raibert, residual" in capsys.readouterr().err
