"""bench.warm: the forkserver's warm-up changes no trial's row, and every warm-up trial runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from bench.executors import LocalExecutor, TrialTask
from bench.schema import TIMING_COLUMNS
from bench.spec import TrialSpec
from bench.stability import MetricsConfig
from bench.warm import WARM_ENV, WARM_TRIALS, warm

REPO = Path(__file__).resolve().parents[2]
SPEC = TrialSpec(planner="residual", terrain="stones", difficulty=0.3, seed=2, duration=1.0)

_COLD = """
import json, sys
from bench.executors import execute, TrialTask
from bench.spec import TrialSpec
from bench.stability import MetricsConfig
spec = TrialSpec(**json.loads(sys.argv[1]))
row = execute(TrialTask(0, spec, MetricsConfig()))
print(json.dumps(row, default=str))
"""


def _cold_row(spec: TrialSpec) -> dict:
    """The row of ``spec`` run in a fresh interpreter that imported nothing before it."""
    env = {**os.environ, WARM_ENV: "1"}
    fields = {k: v for k, v in spec.to_dict().items() if k in TrialSpec.__dataclass_fields__}
    fields["faults"] = list(fields.get("faults") or ())
    out = subprocess.run(
        [sys.executable, "-c", _COLD, json.dumps(fields)],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=300, check=True,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b):
        return True
    return a == b or str(a) == str(b)


def test_warm_trials_cover_every_builtin_planner_past_the_stand():
    assert {s.planner for s in WARM_TRIALS} == {"raibert", "quadsdk", "residual"}
    assert all(s.duration > 0.3 for s in WARM_TRIALS)  # past the stand: steps are taken


def test_a_trial_forked_from_the_warmed_server_equals_a_cold_process():
    ex = LocalExecutor(workers=1)
    try:
        [(_, warm_row)] = list(ex.run([TrialTask(0, SPEC, MetricsConfig())], timeout_s=300))
    finally:
        ex.close()
    cold_row = _cold_row(SPEC)
    assert warm_row["outcome"] == cold_row["outcome"] != "crashed"
    assert warm_row["planner_counters"] == cold_row["planner_counters"]
    differ = [
        k
        for k in cold_row
        if k not in TIMING_COLUMNS
        and k not in ("wall_s", "rtf")
        and not _same(warm_row[k], cold_row[k])
    ]
    assert differ == []


def test_every_warm_up_trial_runs_to_completion():
    # warm() swallows a failing warm-up trial (the grid's trials report it as rows): this is
    # where a warm-up that silently stopped warming would show
    assert warm() == len(WARM_TRIALS)
