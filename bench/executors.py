"""Where trials run: isolated worker processes, locally or on Ray.

A worker that crashes (segfault, os._exit, an exception) or runs past the per-trial timeout
yields a row with outcome `crashed` / `timeout`; every other trial still runs. The local
executor's workers (multiprocessing forkserver, with the simulator preloaded so a start
costs a fork, not an import) run one trial after another and talk through a Pipe, so no pool
can break (ProcessPoolExecutor's BrokenProcessPool fails every pending trial); a worker that
crashed, timed out or saw its trial raise is replaced by a fresh one.

Test-only hook: `TrialTask.test_hook` "ACTION@FIELD=VALUE[;...]" (ACTION one of exit, segv,
raise, hang) makes the trials whose spec FIELD equals VALUE misbehave at tick 10. The runner fills
it from the STEPBENCH_TEST_HOOK environment variable.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import multiprocessing as mp
import os
import signal
import socket
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from multiprocessing import forkserver
from multiprocessing.connection import Connection, wait
from typing import Any, Protocol

from bench.schema import complete_row, failure_row
from bench.spec import TrialSpec
from bench.stability import MetricsConfig, suite_observers
from sim.blas import PINNED
from sim.exceptions import ConfigError

HOOK_ENV = "STEPBENCH_TEST_HOOK"
HOOK_ACTIONS = ("exit", "segv", "raise", "hang")
HOOK_TICK = 10
_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class TrialTask:
    """One trial to run: its place in the grid, its spec and how to measure it."""

    index: int
    spec: TrialSpec
    metrics: MetricsConfig = MetricsConfig()
    test_hook: str | None = None


# -- in the worker ---------------------------------------------------------------------------
class _Misbehave:
    """Observer that crashes or hangs its trial at tick HOOK_TICK (tests only)."""

    def __init__(self, action: str) -> None:
        self.action = action

    def start(self, ctx, state) -> None:
        self._k = 0

    def on_step(self, ctx, state, cmd, plan, tau) -> None:
        self._k += 1
        if self._k != HOOK_TICK:
            return
        if self.action == "exit":
            os._exit(3)
        if self.action == "segv":
            ctypes.string_at(0)
        if self.action == "raise":
            raise RuntimeError("test hook raised")
        time.sleep(3600)

    def summary(self, ctx, state) -> dict[str, Any]:
        return {}


def parse_hook(hook: str | None) -> list[tuple[str, str, str]]:
    """[(action, field, value), ...] of a test hook string ("A@F=V;A@F=V"), [] for none."""
    out = []
    for part in (hook or "").split(";"):
        if not part:
            continue
        action, _, cond = part.partition("@")
        key, _, value = cond.partition("=")
        if action not in HOOK_ACTIONS or key not in TrialSpec.__dataclass_fields__:
            raise ConfigError(
                f"{HOOK_ENV}={hook!r}: want ACTION@FIELD=VALUE[;...], ACTION one of "
                f"{', '.join(HOOK_ACTIONS)}"
            )
        out.append((action, key, value))
    return out


def execute(task: TrialTask, extra_observers: Sequence[Any] = ()) -> dict[str, Any]:
    """Run one trial in this process; return its complete row.

    `extra_observers` run after the suite's (bench.replay's video recorder); they add no
    columns.
    """
    from bench.trial import run_trial

    observers: list[Any] = [*suite_observers(task.metrics), *extra_observers]
    fields = task.spec.to_dict()
    for action, key, value in parse_hook(task.test_hook):
        if str(fields[key]) == value:
            observers.append(_Misbehave(action))
    return complete_row(run_trial(task.spec, observers=observers))


def _worker(conn: Connection) -> None:
    """A trial worker: runs the tasks it is sent, one after the other, and sends each one's
    ("ok", row) or ("error", message); returns on None or a closed pipe. A trial that raises
    ends the worker after its message: the next trial starts in a fresh one."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        try:
            msg: tuple[str, Any] = ("ok", execute(task))
        except BaseException as exc:  # noqa: BLE001 - every failure is a row
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
            return
        conn.send(msg)


def _exit_reason(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"worker killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"worker killed by signal {-code}"
    return f"worker exited with code {code} before reporting"


# -- executors -------------------------------------------------------------------------------
Result = tuple[TrialTask, dict[str, Any]]


class Executor(Protocol):
    """Runs tasks, yielding (task, row) as each finishes, in completion order."""

    def run(self, tasks: Sequence[TrialTask], timeout_s: float) -> Iterator[Result]: ...

    def close(self) -> None: ...


@dataclass
class _Slot:
    """A worker process of the local executor, the pipe to it and the task it runs."""

    proc: Any
    conn: Connection
    task: TrialTask | None = None
    deadline: float = math.inf
    done: int = 0
    """Trials it has run."""
    terrain: tuple[Any, ...] | None = None
    """The terrain of the last trial it was given (terrain_key)."""


def terrain_key(spec: TrialSpec) -> tuple[Any, ...]:
    """What a trial's terrain is made from (bench.trial.terrain_for): the trials that share it
    share its heightfield and the maps made of it (planners.traversability) in one process."""
    return (
        spec.terrain, spec.difficulty, spec.seed, spec.terrain_file, spec.terrain_resolution,
        spec.path, spec.vy, spec.duration,
    )  # fmt: skip


class _Pending:
    """The tasks to hand out, in grid order, grouped by terrain: a worker goes on with the
    trials of the terrain it ran last (its caches hold that terrain and its maps), else takes
    the first terrain no other worker is on, else helps with the first one left."""

    def __init__(self, tasks: Sequence[TrialTask]) -> None:
        self._groups: dict[tuple[Any, ...], deque[TrialTask]] = {}
        for task in tasks:
            self._groups.setdefault(terrain_key(task.spec), deque()).append(task)

    def __bool__(self) -> bool:
        return bool(self._groups)

    def take(self, last: tuple[Any, ...] | None, taken: set[tuple[Any, ...]]) -> TrialTask:
        """The next task for a worker whose last terrain was `last`, while other workers are
        on the terrains `taken`."""
        key = last if last in self._groups else None
        if key is None:
            key = next((k for k in self._groups if k not in taken), next(iter(self._groups)))
        group = self._groups[key]
        task = group.popleft()
        if not group:
            del self._groups[key]
        return task

    def put_back(self, task: TrialTask) -> None:
        """A task that could not be handed out: first of its terrain again."""
        key = terrain_key(task.spec)
        group = self._groups.get(key)
        if group is None:
            self._groups = {key: deque([task]), **self._groups}
        else:
            group.appendleft(task)


TRIALS_PER_WORKER = 64
"""Trials a worker runs before a fresh one takes over: what a process's heap keeps of its
trials' peaks (glibc returns little of it) stays bounded."""


def _forkserver() -> Any:
    """The forkserver context of the local workers, its preload set."""
    for var in _THREAD_VARS:  # one BLAS thread per worker; inherited by the forkserver
        os.environ.setdefault(var, "1")
    ctx = mp.get_context("forkserver")
    # SB3 brings torch (3-13 s to import): paid once in the server, not per trial; and
    # bench.warm_server runs a short trial per planner there: no trial pays first calls.
    ctx.set_forkserver_preload(
        ["bench.executors", "bench.trial", "policies.residual", "stable_baselines3",
         "bench.warm_server"]
    )  # fmt: skip
    return ctx


def start_local_server() -> None:
    """Start the local workers' forkserver now (it imports and warms up on its own core,
    ~6 s, while this process goes on: bench.runner checks the checkpoint meanwhile)."""
    _forkserver()
    forkserver.ensure_running()


class LocalExecutor:
    """`workers` concurrent trials in worker processes that each run one trial after another.

    Workers are forked from one forkserver (with the simulator preloaded and warmed, so a
    start costs a fork, not an import) and talk through a Pipe, so no pool can break
    (ProcessPoolExecutor's BrokenProcessPool fails every pending trial). A worker runs trials
    in turn: a trial reads no state an earlier one leaves behind but the caches a warm-up
    trial leaves (bench.warm: compiled code, loaded models, the MPC's contact patterns) and
    the caches of frozen inputs (a terrain, its traversability map), so it changes no result
    and saves the fork and the first touches of a process (~0.1 s a trial); a worker takes
    one terrain's trials in a row (`_Pending`) to make that terrain once. A worker that
    crashes, exits or runs past the timeout is killed and its trial is a row; a trial that
    raises ends its worker; the next trial starts in a fresh one, as it does after
    TRIALS_PER_WORKER trials.
    """

    def __init__(self, workers: int = 1, address: str | None = None) -> None:
        if workers <= 0:
            raise ConfigError(f"--workers must be >= 1, got {workers}")
        if address is not None:
            raise ConfigError("--address is for --executor ray only")
        self.workers = workers
        self._ctx = _forkserver()

    def _start(self) -> _Slot:
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(target=_worker, args=(child,), daemon=True)
        proc.start()
        child.close()
        return _Slot(proc, parent)

    def run(self, tasks: Sequence[TrialTask], timeout_s: float) -> Iterator[Result]:
        pending = _Pending(tasks)
        slots: list[_Slot] = []
        try:
            while pending or any(s.task is not None for s in slots):
                while pending:  # hand tasks to idle workers, starting new ones up to the limit
                    slot = next((s for s in slots if s.task is None), None)
                    if slot is None:
                        if len(slots) >= self.workers:
                            break
                        slot = self._started(slots)
                    taken = {s.terrain for s in slots if s.task is not None and s.terrain}
                    task = pending.take(slot.terrain, taken)
                    try:
                        slot.conn.send(task)
                    except OSError:  # it died idle: the task goes to another worker
                        pending.put_back(task)
                        self._drop(slots, slot)
                        continue
                    slot.task, slot.deadline = task, time.monotonic() + timeout_s
                    slot.terrain = terrain_key(task.spec)
                busy = [s for s in slots if s.task is not None]
                next_deadline = min(s.deadline for s in busy)
                waitables = [*(s.conn for s in busy), *(s.proc.sentinel for s in busy)]
                ready = set(wait(waitables, timeout=max(0.0, next_deadline - time.monotonic())))
                now = time.monotonic()
                for slot in busy:
                    running = slot.task
                    assert running is not None
                    if slot.conn in ready or slot.proc.sentinel in ready:
                        row, alive = self._collect(running, slot)
                    elif now >= slot.deadline:
                        row, alive = (
                            failure_row(
                                running.spec,
                                "timeout",
                                f"no result within {timeout_s:g} s of wall time",
                            ),
                            False,
                        )
                    else:
                        continue
                    slot.task, slot.done = None, slot.done + 1
                    if not alive or slot.done >= TRIALS_PER_WORKER:
                        self._drop(slots, slot)
                    yield running, row
        finally:
            for slot in slots:
                if slot.task is None:
                    with contextlib.suppress(OSError):
                        slot.conn.send(None)
                else:
                    slot.proc.kill()
            for slot in slots:
                slot.proc.join(timeout=10.0)
                if slot.proc.is_alive():
                    slot.proc.kill()
                    slot.proc.join()
                slot.conn.close()

    def _started(self, slots: list[_Slot]) -> _Slot:
        """A new worker, listed in `slots` (a Ctrl-C between the forkserver handshake and the
        listing would leave a child nobody kills: SIGINT / SIGTERM wait until it is listed)."""
        held = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
        try:
            slot = self._start()
            slots.append(slot)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
        return slot

    @staticmethod
    def _drop(slots: list[_Slot], slot: _Slot) -> None:
        """Kill a worker and forget it."""
        slots.remove(slot)
        slot.proc.kill()
        slot.proc.join()
        slot.conn.close()

    @staticmethod
    def _collect(task: TrialTask, slot: _Slot) -> tuple[dict[str, Any], bool]:
        """The row of the task a worker was running, and whether the worker lives on."""
        msg = None
        if slot.conn.poll():
            try:
                msg = slot.conn.recv()
            except (EOFError, OSError):
                msg = None
        if msg is None:
            slot.proc.join(timeout=10.0)
            return failure_row(task.spec, "crashed", _exit_reason(slot.proc.exitcode)), False
        kind, payload = msg
        if kind == "ok":
            return payload, True
        return failure_row(task.spec, "crashed", payload), False

    def close(self) -> None:
        pass


def _ray_execute(task: TrialTask) -> dict[str, Any]:
    return execute(task)


def _check_reachable(address: str | None, timeout_s: float = 5.0) -> None:
    """Fail fast on a HOST:PORT (or ray://HOST:PORT) that does not answer: ray.init retries
    an unreachable address for minutes."""
    if address is None or address == "auto" or address == "local":
        return
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        raise ConfigError(f"--address {address!r}: want auto, HOST:PORT or ray://HOST:PORT")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise ConfigError(f"--address {address}: no Ray cluster answers ({exc})") from None


class RayExecutor:
    """Trials as Ray tasks (one CPU each, no retries); a dead Ray worker is a crashed row.

    `address` None starts a local Ray instance with `workers` CPUs; otherwise connects to that
    cluster ("auto", "ray://host:10001", ...) and keeps `workers` trials in flight.
    """

    def __init__(self, workers: int = 1, address: str | None = None) -> None:
        if workers <= 0:
            raise ConfigError(f"--workers must be >= 1, got {workers}")
        try:
            import ray
        except ImportError:
            raise ConfigError("--executor ray needs the ray package (pip install ray)") from None
        self._ray = ray
        self.workers = workers
        self._owns = False
        if not ray.is_initialized():
            _check_reachable(address)
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            # Ray's workers may load numpy before our packages: hand them the BLAS kernel and
            # the SIMD levels (sim.blas)
            pinned = {v: os.environ[v] for v in PINNED if v in os.environ}
            if pinned:
                kw["runtime_env"] = {"env_vars": pinned}
            if address is None:
                kw["num_cpus"] = workers
            try:
                ray.init(address=address, **kw)
            except Exception as exc:  # noqa: BLE001 - any connection failure is bad input
                raise ConfigError(
                    f"cannot start or reach Ray at {address or 'local'}: {exc}"
                ) from None
            self._owns = True
        self._remote = ray.remote(num_cpus=1, max_retries=0)(_ray_execute)

    def run(self, tasks: Sequence[TrialTask], timeout_s: float) -> Iterator[Result]:
        ray = self._ray
        pending = deque(tasks)
        running: dict[Any, tuple[TrialTask, float]] = {}
        try:
            while pending or running:
                while pending and len(running) < self.workers:
                    task = pending.popleft()
                    running[self._remote.remote(task)] = (task, time.monotonic() + timeout_s)
                next_deadline = min(d for _, d in running.values())
                ready, _ = ray.wait(
                    list(running),
                    num_returns=1,
                    timeout=max(0.0, next_deadline - time.monotonic()),
                )
                now = time.monotonic()
                for ref, (task, deadline) in list(running.items()):
                    if ref in ready:
                        row = self._collect(task, ref)
                    elif now >= deadline:
                        ray.cancel(ref, force=True)
                        row = failure_row(
                            task.spec, "timeout", f"no result within {timeout_s:g} s of wall time"
                        )
                    else:
                        continue
                    del running[ref]
                    yield task, row
        finally:
            for ref in running:
                ray.cancel(ref, force=True)

    def _collect(self, task: TrialTask, ref: Any) -> dict[str, Any]:
        ray = self._ray
        try:
            return ray.get(ref)
        except ray.exceptions.RayTaskError as exc:
            cause = exc.cause if getattr(exc, "cause", None) is not None else exc
            return failure_row(task.spec, "crashed", f"{type(cause).__name__}: {cause}")
        except ray.exceptions.RayError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            return failure_row(task.spec, "crashed", f"{type(exc).__name__}: {first}")

    def close(self) -> None:
        if self._owns:
            self._ray.shutdown()


EXECUTORS: dict[str, Callable[..., Executor]] = {"local": LocalExecutor, "ray": RayExecutor}


def make_executor(name: str, workers: int = 1, address: str | None = None) -> Executor:
    """Executor by registry name; unknown names list the valid ones."""
    try:
        factory = EXECUTORS[name]
    except KeyError:
        raise ConfigError(
            f"unknown executor {name!r}; valid executors: {', '.join(EXECUTORS)}"
        ) from None
    return factory(workers=workers, address=address)


__all__ = [
    "EXECUTORS",
    "HOOK_ENV",
    "Executor",
    "LocalExecutor",
    "RayExecutor",
    "TRIALS_PER_WORKER",
    "TrialTask",
    "execute",
    "make_executor",
    "parse_hook",
]
