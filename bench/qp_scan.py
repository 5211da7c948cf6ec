"""ProxSuite's settings against DAQP on the WBC's own QPs (a benchmark, not a test).

    python -m bench.qp_scan [--duration 3] [--repeats 3] [--json]

Records every whole-body QP (H, g, A, b, C, l, u: 30 variables, 18 equality and 32
inequality rows) of bench.perf's trial (rough terrain d = 0.3, Raibert, 0.4 m/s), then
solves the same sequence with DAQP (the default, cold started as in the WBC) and with
ProxSuite's dense solver under each setting variant of ``VARIANTS``, warm started from the
previous tick as the WBC does. Per variant: median solve time (``qp.update`` + ``qp.solve`` +
reading x) [µs], mean iterations, and the largest deviation of its solution from DAQP's.
The best of ``--repeats`` passes per variant, alternated (machines are noisy); compare
figures only within one run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from bench.spec import TrialSpec
from bench.trial import run_trial
from controllers.stack import StackConfig
from controllers.wbc import WBCConfig

Problem = tuple[np.ndarray, ...]


@dataclass(frozen=True)
class Variant:
    """One ProxSuite configuration (the WBC's ProxHot is ``default``)."""

    name: str
    backend: str = "Automatic"
    """proxsuite.proxqp.dense.DenseBackend member."""
    eps_abs: float = 1e-6
    warm: bool = True
    """Warm start from the previous result (else the equality-constrained initial guess)."""
    preconditioner: bool = True
    refinement: int | None = None
    """nb_iterative_refinement (None: ProxSuite's default)."""


VARIANTS = (
    Variant("default (the WBC's: dense, warm start, eps 1e-6)"),
    Variant("PrimalLDLT backend", backend="PrimalLDLT"),
    Variant("PrimalDualLDLT backend", backend="PrimalDualLDLT"),
    Variant("no preconditioner", preconditioner=False),
    Variant("iterative refinement 0", refinement=0),
    Variant("eps_abs 1e-5", eps_abs=1e-5),
    Variant("eps_abs 1e-4", eps_abs=1e-4),
    Variant("cold (equality-constrained guess)", warm=False),
)


def record(duration: float) -> list[Problem]:
    """Every WBC QP of the trial, in order, as solved by the default (DAQP) workspace."""
    problems: list[Problem] = []

    def setup(ctx) -> None:
        hot = ctx.stack.wbc._hot
        solve = hot._solve

        def rec(*args):
            problems.append(tuple(np.array(a, copy=True) for a in args))
            return solve(*args)

        hot._solve = rec

    spec = TrialSpec(terrain="rough", difficulty=0.3, seed=0, duration=duration, vx=0.4)
    # the Python set-up and solve (bit for bit the compiled ones): its solve call is hooked
    run_trial(spec, stack_cfg=StackConfig(wbc=WBCConfig(native=False)), setup=setup)
    return problems


def _daqp(problems: list[Problem]) -> tuple[list[float], list[np.ndarray]]:
    from controllers.hotqp import DaqpHot

    n, ne, ni = problems[0][0].shape[0], problems[0][2].shape[0], problems[0][4].shape[0]
    hot = DaqpHot(n, ne, ni)
    times, xs = [], []
    for p in problems:
        t0 = time.perf_counter()
        x, _ = hot._solve(*p)
        times.append(time.perf_counter() - t0)
        xs.append(x)
    return times, xs


def _prox(problems: list[Problem], v: Variant) -> tuple[list[float], list[int], list[np.ndarray]]:
    import proxsuite

    px = proxsuite.proxqp
    n, ne, ni = problems[0][0].shape[0], problems[0][2].shape[0], problems[0][4].shape[0]
    qp: Any = None
    times, iters, xs = [], [], []
    for p in problems:
        t0 = time.perf_counter()
        if qp is None:
            qp = px.dense.QP(
                n,
                ne,
                ni,
                False,
                px.dense.HessianType.Dense,
                getattr(px.dense.DenseBackend, v.backend),
            )
            s = qp.settings
            s.eps_abs, s.eps_rel = v.eps_abs, 0.0
            s.eps_primal_inf = s.eps_dual_inf = 1e-12
            s.max_iter = 200
            s.compute_preconditioner = v.preconditioner
            if v.refinement is not None:
                s.nb_iterative_refinement = v.refinement
            s.initial_guess = px.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            qp.init(*p)
            qp.solve()
            if v.warm:
                s.initial_guess = px.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        else:
            qp.update(*p)
            qp.solve()
        x = np.array(qp.results.x)
        times.append(time.perf_counter() - t0)
        ok = qp.results.info.status == px.QPSolverOutput.PROXQP_SOLVED
        iters.append(int(qp.results.info.iter))
        xs.append(x if ok else np.full(n, np.nan))
    return times, iters, xs


def scan(duration: float = 3.0, repeats: int = 3) -> dict[str, Any]:
    problems = record(duration)
    best: dict[str, float] = {}
    rows: dict[str, dict[str, Any]] = {}
    ref: list[np.ndarray] = []
    for _ in range(repeats):
        t, ref = _daqp(problems)
        best["daqp"] = min(best.get("daqp", np.inf), float(np.median(t)) * 1e6)
        for v in VARIANTS:
            t, it, xs = _prox(problems, v)
            med = float(np.median(t[1:])) * 1e6  # the first is the init
            if med < best.get(v.name, np.inf):
                best[v.name] = med
                dev = [float(np.max(np.abs(x - r))) for x, r in zip(xs, ref, strict=True)]
                rows[v.name] = {
                    "iterations_mean": float(np.mean(it)),
                    "max_dev_from_daqp": float(np.nanmax(dev)),
                    "failures": int(np.sum(~np.isfinite(dev))),
                }
    prox = {v.name: {"solve_us": best[v.name], **rows[v.name]} for v in VARIANTS}
    return {"problems": len(problems), "daqp_solve_us": best["daqp"], "proxsuite": prox}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.qp_scan", description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=3.0, help="trial length [s]")
    p.add_argument("--repeats", type=int, default=3, help="passes per variant (best kept)")
    p.add_argument("--json", action="store_true", help="one JSON object")
    a = p.parse_args(argv)
    if a.duration <= 0 or a.repeats < 1:
        print("qp_scan: --duration must be > 0 and --repeats >= 1", file=sys.stderr)
        return 2
    res = scan(a.duration, a.repeats)
    if a.json:
        print(json.dumps(res, indent=2))
        return 0
    print(
        f"{res['problems']} WBC QPs of the trial; solve [µs] (update + solve + x), best of "
        f"{a.repeats} medians"
    )
    print(f"  {'daqp (the default, cold)':60s} {res['daqp_solve_us']:7.1f}")
    for name, r in res["proxsuite"].items():
        print(
            f"  proxsuite {name:50s} {r['solve_us']:7.1f}   iterations {r['iterations_mean']:.2f}"
            f"   max |x - x_daqp| {r['max_dev_from_daqp']:.1e}   failures {r['failures']}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
