"""Lost-calf recovery trials: a calf motor fails on a chosen leg, standing or trotting.

    python -m bench.three_leg stand --legs FL,FR,RL,RR --seeds 10
    python -m bench.three_leg trot --legs FL,RL --seeds 10 --terrain rough --difficulty 0.5

A `stand` trial stands (gait "stand"), the calf of `leg` loses its torque at a time drawn from
the trial seed in `fault_window`, and the trial runs `after` seconds past the fault. It
passes when the robot does not fall and its base height is back within `tolerance` of the
three-legged stand height (the base height of the three-legged stance the stack commands:
COM height + the COM's offset below the base) within `recovery_limit` of the fault, and stays
there for 0.5 s (`recovery_time`, in bench.fault_metrics: every benchmark trial with a fault
gets the same recovery_time_s column). A `trot` trial trots at `vx` and the fault comes in
`fault_window`; it counts survival to the end and the distance walked after the fault (the
stack walks on three legs at up to 0.1 m/s once the three-legged stance has settled).

    python -m bench.three_leg false-alarms --planners raibert,quadsdk --seeds 3 --duration 15

`false-alarms` runs fault-free benchmark trials (bench.trial, trot at 0.5 m/s) on
flat / rough 0.6 / stairs 0.6 and reports whether the fault detector fired, and the largest
residual it saw (the margin to its threshold).

One JSON row per trial on stdout, then a summary on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass
from itertools import repeat
from pathlib import Path
from typing import Any

import numpy as np

from bench.fault_metrics import TOLERANCE, base_height, recovery_time, stand_height_three
from bench.schema import read_csv, spec_from_row
from bench.spec import TrialSpec
from bench.trial import run_trial
from controllers.stack import StackConfig
from controllers.three_leg_gait import TripodGaitConfig
from episode import Episode
from planners import make_planner
from sim.faults import WEAK_SCALE, FaultInjector, JointFault
from sim.robot import LEGS
from sim.start import stream_rng
from sim.state import Command
from sim.terrain_families import make_terrain


@dataclass(frozen=True)
class RecoveryCase:
    """One lost-calf trial."""

    leg: str
    seed: int
    mode: str = "stand"
    """"stand" or "trot"."""
    joint: str = "calf"
    """Failing joint (sim.robot.JOINT_KINDS)."""
    fault_mode: str = "zero"
    """sim.faults.MODES: zero, weak (WEAK_SCALE of the command), lock."""
    planner: str = "raibert"
    terrain: str = "flat"
    difficulty: float = 0.0
    vx: float = 0.0
    fault_window: tuple[float, float] = (1.0, 2.0)
    """Fault time range [s], drawn from the seed."""
    after: float = 3.0
    """Trial length past the fault [s] (a trot trial ends at `duration` instead)."""
    duration: float | None = None
    """Trial length [s] (None: fault time + `after`)."""
    tolerance: float = TOLERANCE
    """Height band around the three-legged stand height [m]."""
    recovery_limit: float = 1.5
    """Time after the fault by which the height must be back in the band [s]."""


def run_case(case: RecoveryCase, stack_cfg: StackConfig | None = None) -> dict[str, Any]:
    """Run one trial; its row (`stack_cfg` gives the detector and three-leg settings)."""
    stack_cfg = stack_cfg or StackConfig()
    t_fault = float(stream_rng(case.seed, "three_leg.fault").uniform(*case.fault_window))
    duration = case.duration if case.duration is not None else t_fault + case.after
    gait = "stand" if case.mode == "stand" else "trot"
    cfg = StackConfig(
        gait=gait,
        detector=stack_cfg.detector,
        three_leg=stack_cfg.three_leg,
        three_leg_gait=stack_cfg.three_leg_gait,
    )
    terrain = make_terrain(case.terrain, case.difficulty, case.seed)
    ep = Episode(
        terrain,
        make_planner(case.planner),
        seed=case.seed,
        duration=duration,
        command=Command(case.vx, 0.0, 0.0),
        stack_cfg=cfg,
    )
    scale = WEAK_SCALE if case.fault_mode == "weak" else 0.0
    fault = JointFault(
        f"{case.joint}_{case.fault_mode}", case.leg, case.joint, case.fault_mode, t_fault, scale
    )
    ep.faults = FaultInjector([fault])
    times: list[float] = []
    heights: list[float] = []
    x_at_fault: float | None = None
    while not ep.step():
        st = ep.state
        times.append(st.t)
        heights.append(base_height(terrain, st))
        if x_at_fault is None and st.t >= t_fault:
            x_at_fault = float(st.pos[0])
    st = ep.state
    reason = ep.reason
    fell = reason not in ("time_limit", "field_edge")
    t = np.asarray(times)
    z = np.asarray(heights)
    z3 = stand_height_three(cfg)
    counters = ep.stack.counters
    det = ep.stack.detector.detected
    row: dict[str, Any] = {
        "mode": case.mode,
        "leg": case.leg,
        "fault": f"{case.joint}_{case.fault_mode}",
        "seed": case.seed,
        "planner": case.planner,
        "terrain": case.terrain,
        "difficulty": case.difficulty,
        "vx": case.vx,
        "reason": reason,
        "survived": not fell,
        "fell_before_fault": fell and float(st.t) < t_fault,
        "t_end": float(st.t),
        "fault_time_s": t_fault,
        "detection_time_s": det.time if det is not None else None,
        "detection_latency_s": det.time - t_fault if det is not None else None,
        "detected_joint": f"{LEGS[det.leg]}_{det.kind}" if det is not None else None,
        "detected_capacity": det.capacity if det is not None else None,
        "three_leg_since_s": counters.fault_detected_t,
        "stand_height_three_m": z3,
        "min_height_after_fault_m": float(z[t >= t_fault].min()) if (t >= t_fault).any() else None,
        "final_height_m": float(z[-50:].mean()) if len(z) else None,
        "distance_after_fault_m": float(st.pos[0] - x_at_fault) if x_at_fault is not None else None,
        "wbc_fail": counters.wbc_fail,
    }
    row["recovery_time_s"] = None if fell else recovery_time(t, z, t_fault, z3, case.tolerance)
    rec = row["recovery_time_s"]
    row["recovered"] = rec is not None and rec <= case.recovery_limit
    return row


def false_alarm_row(spec: TrialSpec) -> dict[str, Any]:
    """A fault-free trial's row with the detector's verdict."""
    seen: dict[str, Any] = {}

    def setup(ctx: Any) -> None:
        seen["detector"] = ctx.stack.detector

    row = run_trial(spec, setup=setup)
    det = seen["detector"]
    f = det.detected
    return {
        "trial_id": row["trial_id"],
        "planner": row["planner"],
        "terrain": row["terrain"],
        "outcome": row["outcome"],
        "duration_s": row["duration_s"],
        "false_alarm": f is not None,
        "alarm": f.describe() if f is not None else None,
        "max_abs_residual_nm": float(det.max_abs_residual.max()),
    }


def _summary(rows: list[dict[str, Any]]) -> str:
    """Per leg, then over all legs: survival (and how many fell before their fault came, on
    four legs), recovery, detection latency, recovery time, distance after the fault."""
    lines = []
    groups = {
        leg: [r for r in rows if r["leg"] == leg] for leg in dict.fromkeys(r["leg"] for r in rows)
    }
    if len(groups) > 1:
        groups["all"] = rows
    for name, rs in groups.items():
        n = len(rs)
        surv = sum(r["survived"] for r in rs)
        early = sum(r.get("fell_before_fault", False) for r in rs)
        rec = sum(r["recovered"] for r in rs)
        lat = [r["detection_latency_s"] for r in rs if r["detection_latency_s"] is not None]
        rt = [r["recovery_time_s"] for r in rs if r["recovery_time_s"] is not None]
        dist = [r["distance_after_fault_m"] for r in rs if r["survived"]]
        lines.append(
            f"{name}: survived {surv}/{n} ({early} fell before the fault), recovered {rec}/{n}, "
            f"detection latency median "
            f"{np.median(lat) * 1e3 if lat else float('nan'):.0f} ms, recovery time median "
            f"{np.median(rt) if rt else float('nan'):.2f} s, distance after fault median "
            f"{np.median(dist) if dist else float('nan'):.2f} m"
        )
    return "\n".join(lines)


def _run_with_reach(case: RecoveryCase, plan_reach: float) -> dict[str, Any]:
    """run_case with the three-legged walk's plan_reach (a worker's task: picklable args)."""
    return run_case(case, StackConfig(three_leg_gait=TripodGaitConfig(plan_reach=plan_reach)))


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m bench.three_leg", description=__doc__.split("\n")[0]
    )
    p.add_argument("mode", choices=("stand", "trot", "false-alarms"))
    p.add_argument("--planners", default="raibert,quadsdk")
    p.add_argument("--terrains", default="flat:0,rough:0.6,stairs:0.6")
    p.add_argument("--legs", default=",".join(LEGS))
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--seed0", type=int, default=0)
    p.add_argument("--planner", default="raibert")
    p.add_argument("--terrain", default="flat")
    p.add_argument("--difficulty", type=float, default=0.0)
    p.add_argument("--vx", type=float, default=0.3)
    p.add_argument("--duration", type=float, default=12.0)
    p.add_argument("--joint", default="calf", help="hip, thigh or calf")
    p.add_argument(
        "--grid", default=None, help="false-alarms: run the trials of DIR/trials.csv instead"
    )
    p.add_argument("--shard", default="0/1", help="false-alarms --grid: K/N, every N-th from K")
    p.add_argument("--fault-mode", default="zero", help="zero, weak or lock")
    p.add_argument("--workers", type=int, default=1, help="stand / trot: processes")
    p.add_argument(
        "--plan-reach",
        type=float,
        default=TripodGaitConfig().plan_reach,
        help="trot: how far the planner's footholds move the three-legged steps [m] (0: not)",
    )
    a = p.parse_args(argv)
    if a.workers < 1 or not a.plan_reach >= 0.0:
        p.error(f"--workers must be >= 1 and --plan-reach >= 0, got {a.workers}, {a.plan_reach}")
    if a.mode == "false-alarms":
        return _false_alarms(a)
    cases = []
    for leg in a.legs.split(","):
        for seed in range(a.seed0, a.seed0 + a.seeds):
            if a.mode == "stand":
                case = RecoveryCase(leg=leg, seed=seed, joint=a.joint, fault_mode=a.fault_mode)
            else:
                case = RecoveryCase(
                    leg=leg,
                    seed=seed,
                    mode="trot",
                    planner=a.planner,
                    terrain=a.terrain,
                    difficulty=a.difficulty,
                    vx=a.vx,
                    fault_window=(4.0, 8.0),
                    duration=a.duration,
                    joint=a.joint,
                    fault_mode=a.fault_mode,
                )
            cases.append(case)
    rows = []
    with ProcessPoolExecutor(a.workers) if a.workers > 1 else nullcontext() as pool:
        mapped = (
            map(_run_with_reach, cases, repeat(a.plan_reach))
            if pool is None
            else pool.map(_run_with_reach, cases, repeat(a.plan_reach))
        )
        for row in mapped:  # in case order either way
            rows.append(row)
            print(json.dumps(row), flush=True)
    print(_summary(rows), file=sys.stderr)
    return 0


def _grid_specs(directory: str, shard: str) -> list[TrialSpec]:
    """The fault-free trials of a results directory in a fixed shuffled order (a run cut
    short is still a sample of the whole grid), every N-th from K ("K/N")."""
    k, n = (int(x) for x in shard.split("/"))
    df = read_csv(Path(directory) / "trials.csv")
    specs = [spec_from_row(r) for r in df.to_dict("records")]
    order = np.random.default_rng(0).permutation(len(specs))
    specs = [specs[i] for i in order]
    return [s for i, s in enumerate(specs) if i % n == k and not s.faults]


def _false_alarms(a: argparse.Namespace) -> int:
    rows = []
    if a.grid is not None:
        for spec in _grid_specs(a.grid, a.shard):
            row = false_alarm_row(spec)
            rows.append(row)
            print(json.dumps(row), flush=True)
        return _false_alarm_summary(rows)
    for planner in a.planners.split(","):
        for item in a.terrains.split(","):
            terrain, diff = item.split(":")
            for seed in range(a.seed0, a.seed0 + a.seeds):
                spec = TrialSpec(
                    planner=planner,
                    terrain=terrain,
                    difficulty=float(diff),
                    seed=seed,
                    duration=a.duration,
                    vx=0.5,
                )
                row = false_alarm_row(spec)
                rows.append(row)
                print(json.dumps(row), flush=True)
    return _false_alarm_summary(rows)


def _false_alarm_summary(rows: list[dict[str, Any]]) -> int:
    n_fa = sum(r["false_alarm"] for r in rows)
    worst = max(r["max_abs_residual_nm"] for r in rows)
    print(
        f"false alarms: {n_fa}/{len(rows)} trials; largest residual {worst:.2f} N m",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
