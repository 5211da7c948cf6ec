"""Tests of bench.runner / executors / compare CLI on tiny real trials (0.5 s simulated).

Isolation (a worker that exits, segfaults, raises or hangs), reproducibility with 1 and 2
workers, Ctrl-C then --resume, a kill mid-write then --resume, and bad input (exit 2,
nothing written).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench import compare
from bench.executors import HOOK_ENV
from bench.grid import GridConfig, build_grid
from bench.manifest import build_manifest, write_manifest
from bench.runner import RunConfig, run_grid
from bench.schema import NAMES, TIMING_COLUMNS, read_csv

REPO = Path(__file__).resolve().parents[2]
PLANNERS = "raibert,quadsdk"  # no trained checkpoint needed
TINY = [
    "--planners",
    PLANNERS,
    "--terrain",
    "flat",
    "--difficulties",
    "0.5",
    "--duration",
    "0.5",
    "--no-progress",
    "--no-report",
]


def rows_without_timing(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def baseline(tmp_path_factory) -> Path:
    """Every planner × flat × 2 seeds, one worker, through the CLI."""
    out = tmp_path_factory.mktemp("runs") / "one"
    assert compare.main([*TINY, "--seeds", "2", "--workers", "1", "--out", str(out)]) == 0
    return out


def test_results_and_manifest(baseline):
    df = read_csv(baseline / "trials.csv")
    specs = build_grid(
        GridConfig(
            planners=tuple(PLANNERS.split(",")),
            terrains=("flat",),
            difficulties=(0.5,),
            seeds=2,
            duration=0.5,
        )
    )
    assert df.trial_id.tolist() == [s.trial_id for s in specs]
    assert not df.outcome.isin(("crashed", "timeout")).any()
    m = json.loads((baseline / "manifest.json").read_text())
    assert m["complete"] and m["n_trials"] == len(specs) and m["seeds"] == [0, 1]
    assert m["packages"]["mujoco"] and m["git"]["commit"] and m["cpu"]["count"]
    assert m["config"]["grid"]["duration"] == 0.5 and m["config"]["metrics"]["every"] == 5


def test_two_workers_give_the_same_csv_apart_from_timing(baseline, tmp_path):
    out = tmp_path / "two"
    assert compare.main([*TINY, "--seeds", "2", "--workers", "2", "--out", str(out)]) == 0
    a, b = baseline / "trials.csv", out / "trials.csv"
    assert a.read_text().splitlines()[0] == b.read_text().splitlines()[0]
    assert rows_without_timing(a) == rows_without_timing(b)


def test_crashing_and_hanging_workers_are_rows(tmp_path):
    hook = "exit@seed=1;segv@seed=2;raise@seed=3;hang@seed=4"
    grid = GridConfig(
        planners=("raibert",), terrains=("flat",), difficulties=(0.5,), seeds=5, duration=0.5
    )
    t0 = time.monotonic()
    res = run_grid(
        grid,
        RunConfig(out=tmp_path / "r", workers=2, trial_timeout=8.0, progress=False, test_hook=hook),
    )
    assert time.monotonic() - t0 < 60
    df = read_csv(res.csv).set_index("seed")
    assert df.loc[0, "outcome"] not in ("crashed", "timeout")
    assert df.loc[1, "outcome"] == "crashed" and "code 3" in df.loc[1, "error"]
    assert df.loc[2, "outcome"] == "crashed" and "SIGSEGV" in df.loc[2, "error"]
    assert df.loc[3, "outcome"] == "crashed" and "test hook raised" in df.loc[3, "error"]
    assert df.loc[4, "outcome"] == "timeout"
    assert res.n_run == 5 and sum(res.outcomes.values()) == 5


def test_workers_run_trials_in_turn_and_a_failure_gets_a_fresh_one(monkeypatch):
    """One worker runs the trials one after another (one process for all of them); the trial
    that raises is a row and ends its worker, the next trial runs in a fresh one, as after
    TRIALS_PER_WORKER trials; every row is the row of its trial run alone."""
    from bench.executors import LocalExecutor, TrialTask, execute
    from bench.spec import TrialSpec

    starts = []
    start = LocalExecutor._start

    def counted(self):
        starts.append(1)
        return start(self)

    monkeypatch.setattr(LocalExecutor, "_start", counted)
    specs = [TrialSpec(planner="raibert", terrain="flat", seed=s, duration=0.1) for s in range(4)]
    tasks = [TrialTask(i, spec, test_hook="raise@seed=2") for i, spec in enumerate(specs)]
    ex = LocalExecutor(workers=1)
    rows = {task.index: row for task, row in ex.run(tasks, timeout_s=60.0)}
    assert len(starts) == 2  # the first worker ran seeds 0-2, a fresh one seed 3
    monkeypatch.setattr("bench.executors.TRIALS_PER_WORKER", 2)
    again = {task.index: row for task, row in ex.run(tasks, timeout_s=60.0)}
    assert len(starts) == 2 + 3  # seeds 0-1, then 2 (raises), then 3
    assert [again[i]["outcome"] for i in range(4)] == [rows[i]["outcome"] for i in range(4)]
    assert rows[2]["outcome"] == "crashed" and "test hook raised" in rows[2]["error"]
    for i in (0, 1, 3):
        alone = execute(TrialTask(i, specs[i]))
        assert rows[i].keys() == alone.keys()
        for key in (k for k in alone if k not in TIMING_COLUMNS):
            a, b = rows[i][key], alone[key]
            assert a == b or (a != a and b != b), key  # NaN is NaN


@pytest.mark.slow  # in the full suite on a fresh clone its run outlived the 60 s wait after
# Ctrl-C twice (commit 6e60281; passes alone and with the bench tests around it): not yet traced
def test_ctrl_c_then_resume_equals_an_uninterrupted_run(baseline, tmp_path):
    """Ctrl-C once the seed-0 rows are on disk, while a seed-1 trial is still running (the
    test hook holds it, so a fast machine cannot finish first), then --resume."""
    out = tmp_path / "interrupted"
    args = [*TINY, "--seeds", "2", "--workers", "1", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(REPO), HOOK_ENV: "hang@seed=1"}
    err_path = tmp_path / "stderr.txt"
    with open(err_path, "w") as err_file:
        # stderr to a file, not a pipe: a trial child or the forkserver that outlives the
        # main process would hold a pipe open, and communicate() would wait for it
        proc = subprocess.Popen(
            [sys.executable, "-m", "bench.compare", *args],
            cwd=REPO,
            env=env,
            stderr=err_file,
            text=True,
            start_new_session=True,
        )
    csv_path = out / "trials.csv"
    deadline = time.monotonic() + 120
    try:
        while not (csv_path.exists() and len(csv_path.read_text().splitlines()) >= 3):
            assert proc.poll() is None, err_path.read_text()  # the hang keeps it running
            assert time.monotonic() < deadline, "no seed-0 rows within 120 s"
            time.sleep(0.05)
        time.sleep(3.0)  # the seed-1 trial is now held by the hook (it hangs at tick 10)
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole process group
        proc.wait(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # anything left of the group
        proc.wait()
    err = err_path.read_text()
    assert proc.returncode == 130, err
    assert "--resume" in err
    kept = read_csv(csv_path)
    assert kept.seed.tolist() == [0, 0]  # the finished rows, not the interrupted trial
    assert not kept.outcome.isin(("crashed", "timeout")).any()
    assert compare.main([*args, "--resume"]) == 0  # no hook: seed 1 now runs
    ids = read_csv(csv_path).trial_id.tolist()
    assert ids == read_csv(baseline / "trials.csv").trial_id.tolist()  # each trial once
    assert len(set(ids)) == len(ids) == 4
    assert rows_without_timing(csv_path) == rows_without_timing(baseline / "trials.csv")
    runs = json.loads((out / "manifest.json").read_text())["runs"]
    assert runs[0]["interrupted"] and not runs[1]["interrupted"]


def test_kill_mid_write_then_resume(baseline, tmp_path):
    out = tmp_path / "killed"
    shutil.copytree(baseline, out)
    lines = (out / "trials.csv").read_text().splitlines(keepends=True)
    (out / "trials.csv").write_text("".join(lines[:2]) + lines[2][:30])  # one row + a torn one
    assert len(read_csv(out / "trials.csv")) == 1  # the torn row is ignored
    assert compare.main([*TINY, "--seeds", "2", "--out", str(out), "--resume"]) == 0
    assert rows_without_timing(out / "trials.csv") == rows_without_timing(baseline / "trials.csv")
    assert (out / "trials.csv").read_text().splitlines()[1] == lines[1].rstrip("\n")


def test_resume_of_a_folder_written_before_the_newest_columns(baseline, tmp_path):
    """A results folder from before the fault columns and the metrics setting that came with
    them (fault_window): --resume rewrites its rows in today's schema, the fields as written
    and the new columns empty, accepts its configuration, and runs only the missing trial."""
    from bench.schema import FAULT_COLUMNS, header

    out = tmp_path / "old"
    shutil.copytree(baseline, out)
    old_cols = [c for c in NAMES if c not in FAULT_COLUMNS]
    df = pd.read_csv(out / "trials.csv", dtype=str, keep_default_na=False)
    df.iloc[:1][old_cols].to_csv(out / "trials.csv", index=False, lineterminator="\n")
    manifest = json.loads((out / "manifest.json").read_text())
    del manifest["config"]["metrics"]["fault_window"]
    manifest["config_key"] = "made before fault_window"
    (out / "manifest.json").write_text(json.dumps(manifest))
    assert compare.main([*TINY, "--seeds", "2", "--out", str(out), "--resume"]) == 0
    text = (out / "trials.csv").read_text()
    assert text.startswith(header())
    assert rows_without_timing(out / "trials.csv") == rows_without_timing(baseline / "trials.csv")
    assert text.splitlines()[1] == (baseline / "trials.csv").read_text().splitlines()[1]


def _run_cli(argv, capsys) -> tuple[int, str]:
    rc = compare.main(argv)
    err = capsys.readouterr().err.strip()
    return rc, err


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--terrain", "moon"], "valid terrains: all, flat, rough"),
        (["--planners", "raibert,nope"], "valid planners: raibert"),
        (["--difficulties", "0.5,1.5"], r"[0, 1]"),
        (["--seeds", "0"], "--seeds"),
        (["--workers", "0"], "--workers"),
        (["--duration", "-1"], "--duration"),
        (["--executor", "spark"], "valid executors: local, ray"),
        (["--trial-timeout", "0"], "--trial-timeout"),
        (["--seeds", "many"], "--seeds"),
    ],
)
def test_bad_input_is_one_line_exit_2_nothing_written(extra, message, tmp_path, capsys):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) if extra[1] == "many" else _nothing():
        rc, err = _run_cli([*TINY, "--out", str(out), *extra], capsys)
        assert rc == 2 and message in err and "\n" not in err, err
    if extra[1] == "many":
        assert "--seeds" in capsys.readouterr().err
    assert not out.exists()


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_unwritable_out(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc, err = _run_cli([*TINY, "--out", str(blocker / "out")], capsys)
    assert rc == 2 and "not a directory" in err
    assert blocker.read_text() == "x"


def test_existing_results_need_resume_or_overwrite(baseline, capsys):
    before = (baseline / "trials.csv").read_bytes()
    rc, err = _run_cli([*TINY, "--seeds", "2", "--out", str(baseline)], capsys)
    assert rc == 2 and "--resume" in err and "--overwrite" in err
    assert (baseline / "trials.csv").read_bytes() == before


def test_resume_with_another_configuration_is_refused(tmp_path, capsys):
    out = tmp_path / "other"
    out.mkdir()
    grid = GridConfig(
        planners=tuple(PLANNERS.split(",")),
        terrains=("flat",),
        difficulties=(0.5,),
        seeds=2,
        duration=9.0,
    ).resolved()
    write_manifest(
        out, build_manifest(grid.to_dict(), {"every": 5, "min_force": 1.0}, {}, [0, 1], 4)
    )
    before = (out / "manifest.json").read_bytes()
    rc, err = _run_cli([*TINY, "--seeds", "2", "--out", str(out), "--resume"], capsys)
    assert rc == 2 and "another configuration" in err and "duration" in err
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json"]
    assert (out / "manifest.json").read_bytes() == before


def test_resume_of_a_complete_run_runs_nothing(baseline, tmp_path, capsys):
    out = tmp_path / "again"
    shutil.copytree(baseline, out)
    before = (out / "trials.csv").read_bytes()
    manifest = (out / "manifest.json").read_bytes()
    rc = compare.main([*TINY, "--seeds", "2", "--out", str(out), "--resume", "--workers", "2"])
    assert rc == 0 and "0 of 4 trials run" in capsys.readouterr().out
    assert (out / "trials.csv").read_bytes() == before
    # the manifest still names the command (and commit) that made the rows
    assert (out / "manifest.json").read_bytes() == manifest


def test_user_terrain_file_faults_and_checkpoint_are_carried(tmp_path):
    hf = tmp_path / "hf.npy"
    np.save(hf, np.zeros((80, 200)))
    ckpt = tmp_path / "policy.zip"
    ckpt.write_bytes(b"weights")
    a = compare.parser().parse_args(
        [
            "--terrain-file",
            str(hf),
            "--terrain-resolution",
            "0.05",
            "--faults",
            "calf_loss,hip_lock",
            "--checkpoint",
            str(ckpt),
            "--planners",
            "raibert",
            "--seeds",
            "1",
            "--difficulties",
            "0",
        ]
    )
    grid = compare.grid_from_args(a).resolved()
    (spec,) = build_grid(grid)
    assert spec.terrain == "file" and spec.terrain_file == str(hf.resolve())
    assert spec.faults == ("calf_loss", "hip_lock") and spec.checkpoint == str(ckpt.resolve())
    assert compare.default_out(a) == Path("results/hf")
    m = build_manifest(grid.to_dict(), {}, {}, [0], 1)
    assert m["hashes"]["checkpoint"]["sha256"] == hashlib.sha256(b"weights").hexdigest()
    assert len(m["hashes"]["terrain_file"]["sha256"]) == 64


def test_user_terrain_file_runs(tmp_path):
    hf = tmp_path / "hf.npy"
    np.save(hf, np.zeros((80, 200)))
    out = tmp_path / "file"
    argv = [
        "--terrain-file",
        str(hf),
        "--terrain-resolution",
        "0.05",
        "--planners",
        "raibert",
        "--seeds",
        "1",
        "--difficulties",
        "0",
        "--duration",
        "0.5",
        "--out",
        str(out),
        "--no-progress",
        "--no-report",
    ]
    assert compare.main(argv) == 0
    df = read_csv(out / "trials.csv")
    assert df.terrain.tolist() == ["file"] and df.terrain_file[0] == str(hf.resolve())
    assert df.outcome[0] not in ("crashed", "timeout")


def test_ray_missing_is_a_clear_config_error(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    rc, err = _run_cli([*TINY, "--executor", "ray", "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and "needs the ray package" in err
    assert not (tmp_path / "o").exists()


def test_a_fault_grid_resumes_after_its_folder_moved(tmp_path):
    """A fault grid keeps its traces inside the results folder; the manifest records that
    folder relative to it, so the grid resumes from another path (another checkout)."""
    args = [*TINY, "--planners", "raibert", "--faults", "push", "--workers", "1", "--seeds", "2"]
    first = tmp_path / "a" / "faults"
    assert compare.main([*args, "--out", str(first)]) == 0
    manifest = json.loads((first / "manifest.json").read_text())
    assert manifest["config"]["metrics"]["trace_dir"] == "traces"
    moved = tmp_path / "b" / "faults"
    shutil.copytree(first, moved)
    shutil.rmtree(first)
    lines = (moved / "trials.csv").read_text().splitlines(keepends=True)
    (moved / "trials.csv").write_text("".join(lines[:2]))  # the second trial to run again
    assert len(read_csv(moved / "trials.csv")) == 1
    (moved / "traces" / f"{lines[2].split(',')[0]}.npz").unlink()
    assert compare.main([*args, "--out", str(moved), "--resume"]) == 0
    assert len(read_csv(moved / "trials.csv")) == 2
    assert len(list((moved / "traces").glob("*.npz"))) == 2
    assert not first.exists()


@pytest.mark.parametrize("planner", ["raibert", "quadsdk", "residual"])
def test_a_trial_leaves_nothing_alive_behind(planner, monkeypatch):
    """A worker runs trial after trial: once a trial is done, its episode, world and stack
    are freed (a reference cycle through a compiled object, which Python's collector cannot
    see, kept every trial's stack alive: 5 MB a trial)."""
    import gc
    import weakref

    import controllers.stack
    import episode.loop
    import sim.world
    from bench.executors import TrialTask, execute
    from bench.spec import TrialSpec

    made: list[weakref.ref] = []
    for cls in (controllers.stack.LocomotionStack, sim.world.World, episode.loop.Episode):
        init = cls.__init__

        def tracked(self, *args, _init=init, **kwargs):
            _init(self, *args, **kwargs)
            made.append(weakref.ref(self))

        monkeypatch.setattr(cls, "__init__", tracked)
    spec = TrialSpec(planner=planner, terrain="stones", difficulty=0.5, seed=0, duration=0.4)
    row = execute(TrialTask(0, spec))
    assert row["outcome"] != "crashed" and len(made) == 3
    gc.collect()
    assert [r() for r in made] == [None, None, None]


def test_workers_take_one_terrains_trials_in_a_row():
    """bench.executors._Pending: a worker goes on with the terrain it ran last, else takes the
    first terrain no other worker is on, else helps with the first one left; a task handed
    back is first of its terrain again; every task is handed out once."""
    from bench.executors import TrialTask, _Pending, terrain_key

    specs = build_grid(
        GridConfig(terrains=("rough", "stairs"), difficulties=(0.5,), seeds=2, duration=1.0)
    )
    tasks = [TrialTask(i, s) for i, s in enumerate(specs)]
    per_terrain = len({s.planner for s in specs})
    assert per_terrain == 3 and len(tasks) == 4 * per_terrain
    pending = _Pending(tasks)
    first = pending.take(None, set())
    assert first is tasks[0]
    k0 = terrain_key(first.spec)
    other = pending.take(None, {k0})  # a second worker: the next terrain
    k1 = terrain_key(other.spec)
    assert k1 != k0 and other is tasks[per_terrain]
    got = [pending.take(k0, {k1}) for _ in range(per_terrain - 1)]
    assert [terrain_key(t.spec) for t in got] == [k0] * (per_terrain - 1)
    pending.put_back(got[-1])
    assert pending.take(k0, {k1}) is got[-1]
    # the first worker's terrain is done: it takes the first terrain nobody is on
    nxt = pending.take(k0, {k1})
    assert terrain_key(nxt.spec) not in (k0, k1)
    rest = []
    while pending:
        rest.append(pending.take(None, {terrain_key(nxt.spec)}))
    handed = [first, other, *got, nxt, *rest]
    assert sorted(t.index for t in handed) == list(range(len(tasks)))
