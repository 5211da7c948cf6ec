"""Warm-up of the trial workers' parent, the local executor's forkserver (bench.warm_server).

Every worker of the local executor is a process forked from one forkserver
(bench.executors), which runs trials one after another. A process pays, on its first trial
only, for numba loading the compiled kernels from its cache, the solvers' and the terrain
map's first calls, and for what building a residual policy imports lazily (torch._dynamo and
~800 modules with it: 1.3-2.3 s per process; the policy's PPO.load is 0.06 s once they are
imported). :func:`warm`, run by the forkserver when it starts, pays that once: it imports
those modules and runs :data:`WARM_TRIALS`, a short trial of each built-in planner, so the
committed default checkpoint is loaded (and kept, by policies.residual's cache, which
re-checks its manifest and hashes on every later load) and every kernel a trial calls is
compiled. A forked worker starts from that state.

It changes no result: a trial reads no state a warm-up trial leaves behind but those caches
(compiled code, loaded models keyed by their files), the same in every forked process; the
test holds a trial run after a warm-up to one run in a cold process, column for column. A
warm-up that fails (a broken checkpoint, a planner error) is skipped: the trials themselves
then report it, as rows.
"""

from __future__ import annotations

import contextlib
import io

from bench.spec import TrialSpec
from planners.registry import PLANNERS

WARM_TRIALS: tuple[TrialSpec, ...] = tuple(
    TrialSpec(planner=p, terrain="flat", difficulty=0.0, seed=0, duration=0.6) for p in PLANNERS
)
"""One trial per built-in planner, long enough to pass the 0.3 s stand and take steps (the
MPC, the swing and the planners' searches run); flat, so the terrain map is small."""

WARM_ENV = "STEPBENCH_NO_WARM"
"""Set (to anything) to skip the warm-up (the trials then each pay their first-call costs)."""


def warm() -> int:
    """Run the warm-up trials quietly; the number that ran to completion."""
    import torch._dynamo  # noqa: F401 - what building a policy imports lazily

    from bench.executors import TrialTask, execute
    from bench.stability import MetricsConfig

    done = 0
    sink = io.StringIO()
    for i, spec in enumerate(WARM_TRIALS):
        try:
            with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
                execute(TrialTask(i, spec, MetricsConfig()))
            done += 1
        except Exception:  # noqa: BLE001 - never fails the executor: the trials report it
            pass
    return done
