"""Per-trial stability and planner observers: support margins, COP, ZMP, COP-IP, slip.

Definitions (seed 002, FT-Net; REFERENCE.md §5), in the horizontal (xy) plane unless said:

- Support region: convex hull of all four feet, the swing feet projected vertically onto the
  ground, as seed 002 does for its feasible region. It is a quadrilateral in a trot (the stance
  polygon alone is a segment there, which every COM lies "outside" of). The stance polygon
  (feet in measured contact) still gives `support_edge_min` and `support_area_ratio_min`.
- margin_*: signed distance of the COM ground projection to the support region (> 0 inside).
- COP: centre of pressure of the MEASURED contact forces at the real contact points, every
  MuJoCo contact of the robot with the terrain (feet, knees, trunk): the vertical-force
  weighted mean of the contact positions, over a window the mean of every physics step's
  (`World.track_terrain_load`: read where the solver's forces belong to the contact list).
  cop_margin_min: its signed distance to the support
  region (a COP at the region's edge means the robot is about to rotate about that edge).
- ZMP: from the centroidal momentum rate (P, L about the COM from mj_subtreeVel), by a
  central difference over `MetricsConfig.zmp_window` samples (40 ms at 100 Hz: impacts are
  averaged out, which a one-tick difference does not do), and only where the normal load is
  at least `MetricsConfig.load_gate` × m g (both the momentum's m g + Ṗ_z and the measured
  contact force): in low-load instants the ZMP is undefined. zmp_margin_min: its signed
  distance to the support region; zmp_cop_dist_*: its distance to the COP at the same instant
  (seed 002, Fig. S2: they coincide in a normal trot and separate in a faulty gait).
- COP-IP (seed 002, §I): the inverted pendulum from the COP to the COM. cop_ip_tilt_max: its
  largest angle from the vertical [rad]; cop_ip_angacc_max: the largest angular acceleration
  of the COM about the COP, |a_⊥| / ℓ with a the COM acceleration (the same filtered momentum
  rate / m) and a_⊥ its component normal to the pendulum [rad/s²] (what FT-Net penalises).
- foot_slip_m: sliding distance of the feet: the horizontal speed of each foot's contact point
  (the point of the foot sphere touching the ground, as a point of the calf body, from its
  Jacobian), integrated over the samples at which the foot is in contact, summed over the
  feet. A foot that rolls without sliding adds nothing (its contact point is at rest).
- cop_ip_tilt_max_after_fault, zmp_cop_dist_max_after_fault: the same two criteria's largest
  value over the samples in [fault onset, onset + `MetricsConfig.fault_window`] (the onset is
  `FaultInjector.response_onset`: the actuator fault's, else the row's fault_time_s); only
  recorded once that fault took effect, empty in a trial where none
  did, NaN if the window holds no sample.
- stability_violations: JSON {criterion: time [s] of its first violation}, the thresholds in
  `VIOLATION` (the report's "what predicts a fall" table measures their lead time).

Everything is sampled every `MetricsConfig.every` ticks once the robot has landed from its
spawn pose (all four feet in contact, or the end of the stand phase). A sample is one compiled
call (sim.native's StabilitySampler, `MetricsConfig.native`) that records into the observer's
own lists, bit for bit the Python path here, which runs where the module is not built.

Traces: every `MetricsConfig.trace_every` ticks the observer also keeps the time, the three
margins and the COM / COP / ZMP ground points (NaN where undefined); with `trace_dir` set,
`TraceSaver` writes them, with the feasible-region checks (bench.feasible) and the fault
onsets, to TRACE_DIR/<trial_id>.npz (float32, ~10 kB for 12 s) for the report's fault traces.
"""

from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from sim import native
from sim.geometry import (
    GRAVITY,
    _area,
    _hull,
    _points,
    _shortest_edge,
    _signed_distance,
    _zmp,
    convex_hull,
    cop,
    polygon_area,
    shortest_edge,
    signed_distance,
    zmp,
)

if TYPE_CHECKING:
    from bench.trial import TrialContext
    from planners.base import FootholdPlan
    from sim.state import Command, RobotState

VIOLATION: dict[str, tuple[str, float]] = {
    "margin": ("<", 0.0),
    "cop_margin": ("<", 0.02),
    "zmp_margin": ("<", 0.0),
    "zmp_cop_dist": (">", 0.2),
    "cop_ip_tilt": (">", 0.6),
    "cop_ip_angacc": (">", 20.0),
}
"""Criterion -> (direction, threshold) of a violation: COM outside the support region, COP
within 2 cm of its edge, ZMP outside it, ZMP more than 0.2 m from the COP, COP-IP tilted more
than 0.6 rad (34°), COM angular acceleration about the COP above 20 rad/s²."""


@dataclass(frozen=True)
class MetricsConfig:
    """How the suite's observers sample a trial."""

    every: int = 5
    """Ticks between stability evaluations (5 × 2 ms = 100 Hz)."""
    min_force: float = 1.0
    """Total vertical contact force below which the COP is undefined [N]."""
    zmp_window: int = 4
    """Samples spanned by the central difference of the momentum (4 × 10 ms = 40 ms)."""
    load_gate: float = 0.5
    """Normal load, as a fraction of m g, below which the ZMP is undefined."""
    feasible_every: int = 10
    """Ticks between feasibility checks (bench.feasible; 10 × 2 ms = 50 Hz); 0: none."""
    feasible_margin_every: int = 5
    """Feasibility checks between two feasible-margin evaluations (5 × 20 ms = 10 Hz)."""
    trace_every: int = 25
    """Ticks between the points of a margin trace (25 × 2 ms = 50 ms)."""
    trace_dir: str | None = None
    """Directory to write each trial's traces to (<trial_id>.npz); None: keep none."""
    fault_window: float = 1.0
    """Window after the fault onset of the *_after_fault columns [s]."""
    native: bool = True
    """Take each sample in one compiled call (sim.native's StabilitySampler, bit for bit the
    Python path's numbers, into the same lists); the Python path where it is not built."""


def _stat(values: list[float], how: str) -> float:
    if not values:
        return float("nan")
    a = np.asarray(values)
    if how == "min":
        return float(a.min())
    if how == "max":
        return float(a.max())
    if how == "mean":
        return float(a.mean())
    return float(np.percentile(a, 5))


def cop_ip(com: np.ndarray, cop3: np.ndarray, com_acc: np.ndarray) -> tuple[float, float]:
    """(tilt [rad], angular acceleration [rad/s²]) of the pendulum from `cop3` to `com`.

    tilt: angle of COM − COP from the vertical; angular acceleration: the part of the COM
    acceleration `com_acc` normal to the pendulum over its length (pivot held at the COP).
    """
    u = np.asarray(com, dtype=float) - np.asarray(cop3, dtype=float)
    length = float(np.linalg.norm(u))
    if length < 1e-6:
        return float("nan"), float("nan")
    tilt = math.atan2(math.hypot(u[0], u[1]), u[2])
    a = np.asarray(com_acc, dtype=float)
    n = u / length
    perp = a - (a @ n) * n
    return tilt, float(np.linalg.norm(perp)) / length


def _violated(name: str, value: float) -> bool:
    how, limit = VIOLATION[name]
    return value < limit if how == "<" else value > limit


# -- observers -------------------------------------------------------------------------------
class StabilityObserver:
    """Support-region, COP, ZMP and COP-IP criteria, support geometry and foot slip."""

    def __init__(self, cfg: MetricsConfig = MetricsConfig()) -> None:
        self.cfg = cfg

    def start(self, ctx: TrialContext, state: RobotState) -> None:
        world = ctx.world
        self._model, self._data = world.model, world.data
        self._body = world.index.base_body
        self._terrain_geom = int(world.terrain_geom)
        self._foot_body = [int(world.model.geom_bodyid[g]) for g in world.index.foot_geoms]
        self._mass = float(world.model.body_subtreemass[self._body])
        self._radius = float(ctx.stack.foot_radius)
        self._dt = world.dt * self.cfg.every
        self._nominal_area = _area(_hull(_points(ctx.stack.hips_body[:, 0:2])))
        self._stand_time = float(ctx.stack.cfg.stand_time)
        self._settled = False
        self._k = 0
        self._world = world
        world.track_terrain_load(True)
        self._jacp = np.zeros((3, world.model.nv))
        self._window: deque[tuple] = deque(maxlen=self.cfg.zmp_window + 1)
        self._values: dict[str, list[float]] = {
            k: [] for k in ("margin", "edge", "area", "cop_margin", "zmp_margin", "zmp_cop_dist")
        }
        self._values.update(cop_ip_tilt=[], cop_ip_angacc=[])
        self._first: dict[str, float] = {}
        faults = ctx.extras.get("faults")
        self._faults = faults if faults is not None and faults.faults else None
        self._onset: float | None = None
        self._after: dict[str, list[float]] = {"cop_ip_tilt": [], "zmp_cop_dist": []}
        self._slip = 0.0
        self._stride = max(1, self.cfg.trace_every // max(1, self.cfg.every))
        self._samples = 0
        self.trace: list[tuple[float, ...]] = []
        """(t, margin, cop margin, zmp margin, com x, y, cop x, y, zmp x, y) per trace point."""
        self._sampler = self._native_sampler() if self.cfg.native else None

    def _native_sampler(self) -> Any:
        """The compiled sample of this trial, recording into this observer's lists and dicts
        (None: not built)."""
        module = native.module()
        if module is None:
            return None
        m, d, cfg = self._model, self._data, self.cfg
        return module.StabilitySampler(
            m._address, d._address, m, d, int(self._body), self._foot_body, self._mass,
            self._radius, self._dt, self._nominal_area, GRAVITY, cfg.min_force, cfg.load_gate,
            cfg.fault_window, cfg.zmp_window, self._stride, self._values, self._after,
            self._first, VIOLATION, self.trace, self._faults,
        )  # fmt: skip

    @property
    def engine(self) -> str:
        """ "native" (the compiled sample) or "python"."""
        return "python" if getattr(self, "_sampler", None) is None else "native"

    # -- measurements ------------------------------------------------------------------------
    def _momentum(self) -> tuple[list[float], list[float]]:
        mujoco.mj_subtreeVel(self._model, self._data)
        d, b, m = self._data, self._body, self._mass
        v = d.subtree_linvel[b].tolist()
        return [m * v[0], m * v[1], m * v[2]], d.subtree_angmom[b].tolist()

    def _slip_speed(self, leg: int, foot: list[float]) -> float:
        """Horizontal speed of the contact point of foot `leg` (a point of its body) [m/s]."""
        point = np.array([foot[0], foot[1], foot[2] - self._radius])
        mujoco.mj_jac(self._model, self._data, self._jacp, None, point, self._foot_body[leg])
        v = self._jacp[0:2] @ self._data.qvel
        return math.hypot(float(v[0]), float(v[1]))

    def _record(self, name: str, value: float, t: float) -> None:
        self._values[name].append(value)
        if name in VIOLATION and name not in self._first and _violated(name, value):
            self._first[name] = t
        if self._faults is not None and name in self._after:
            self._record_after(name, value, t)

    def _record_after(self, name: str, value: float, t: float) -> None:
        """Keep `value` if `t` lies in the window after the fault onset."""
        if self._onset is None:
            self._onset = self._faults.response_onset if self._faults is not None else None
            if self._onset is None:
                return
        if self._onset <= t <= self._onset + self.cfg.fault_window:
            self._after[name].append(value)

    def _after_fault(self, name: str) -> float | None:
        """Largest `name` in the window after the fault; None when no fault took effect."""
        if self._faults is None or self._faults.response_onset is None:
            return None
        return _stat(self._after[name], "max")

    # -- the sample --------------------------------------------------------------------------
    def on_step(
        self,
        ctx: TrialContext,
        state: RobotState,
        cmd: Command,
        plan: FootholdPlan,
        tau: np.ndarray,
    ) -> None:
        k = self._k
        self._k = k + 1
        if k % self.cfg.every:
            return
        if not self._settled:
            if not (all(state.foot_contact.tolist()) or state.t >= self._stand_time):
                return
            self._settled = True
        if self._sampler is not None:
            self._sampler.sample(
                float(state.t), state.foot_contact, state.foot_pos, state.com,
                self._world.terrain_impulse,
            )  # fmt: skip
            return
        contact = state.foot_contact.tolist()
        t = float(state.t)
        feet = state.foot_pos.tolist()
        for i in range(4):
            if contact[i]:
                self._slip += self._slip_speed(i, feet[i]) * self._dt
        cx, cy, cz = state.com.tolist()
        region = _hull([(f[0], f[1]) for f in feet])
        margin = _signed_distance(cx, cy, region)
        self._record("margin", margin, t)
        stance = [i for i in range(4) if contact[i]]
        if len(stance) >= 2:
            hull = _hull([(feet[i][0], feet[i][1]) for i in stance])
            self._values["edge"].append(_shortest_edge(hull))
            if len(stance) >= 3:
                self._values["area"].append(_area(hull) / self._nominal_area)
        p, l_c = self._momentum()
        self._window.append((t, p, l_c, (cx, cy, cz), self._world.terrain_impulse, region, margin))
        if len(self._window) == self._window.maxlen:
            self._mid_window()

    def _mid_window(self) -> None:
        """COP, ZMP and COP-IP of the window's mean contact wrench, at its middle sample."""
        w = self._window
        first, mid, last = w[0], w[len(w) // 2], w[-1]
        span = last[0] - first[0]
        t, _, _, com, _, region, margin = mid
        # the terrain's impulse over the window (World.terrain_impulse, integrated per step):
        # exactly what changed the momentum between the window's ends, with gravity
        sums = [a - b for a, b in zip(last[4], first[4], strict=True)]
        fz = sums[0] / span if span > 0.0 else 0.0
        nan = math.nan
        cop_margin = zx = zy = zmp_margin = px = py = nan
        if fz > self.cfg.min_force and span > 0.0:
            cop3 = (sums[1] / sums[0], sums[2] / sums[0], sums[3] / sums[0])
            px, py = cop3[0], cop3[1]
            cop_margin = _signed_distance(px, py, region)
            self._record("cop_margin", cop_margin, t)
            p_dot = [(a - b) / span for a, b in zip(last[1], first[1], strict=True)]
            l_dot = [(a - b) / span for a, b in zip(last[2], first[2], strict=True)]
            tilt, angacc = cop_ip(np.array(com), np.array(cop3), np.array(p_dot) / self._mass)
            if math.isfinite(tilt):
                self._record("cop_ip_tilt", tilt, t)
                self._record("cop_ip_angacc", angacc, t)
            weight = self._mass * GRAVITY
            gate = self.cfg.load_gate * weight
            z = None
            if weight + p_dot[2] > gate and fz > gate:
                z = _zmp(com[0], com[1], com[2], p_dot, l_dot, self._mass, cop3[2], GRAVITY)
            if z is not None:
                zx, zy = z
                zmp_margin = _signed_distance(zx, zy, region)
                self._record("zmp_margin", zmp_margin, t)
                self._record("zmp_cop_dist", math.hypot(zx - px, zy - py), t)
        if self._samples % self._stride == 0:
            self.trace.append((t, margin, cop_margin, zmp_margin, com[0], com[1], px, py, zx, zy))
        self._samples += 1

    def summary(self, ctx: TrialContext, state: RobotState) -> dict[str, Any]:
        self._world.track_terrain_load(False)
        tr = np.asarray(self.trace, dtype=np.float32).reshape(-1, 10)
        ctx.extras.setdefault("trace", {}).update(
            t=tr[:, 0],
            margin=tr[:, 1],
            cop_margin=tr[:, 2],
            zmp_margin=tr[:, 3],
            com_xy=tr[:, 4:6],
            cop_xy=tr[:, 6:8],
            zmp_xy=tr[:, 8:10],
        )
        v = self._values
        return {
            "margin_min": _stat(v["margin"], "min"),
            "margin_mean": _stat(v["margin"], "mean"),
            "margin_p05": _stat(v["margin"], "p05"),
            "support_edge_min": _stat(v["edge"], "min"),
            "support_area_ratio_min": _stat(v["area"], "min"),
            "cop_margin_min": _stat(v["cop_margin"], "min"),
            "zmp_margin_min": _stat(v["zmp_margin"], "min"),
            "zmp_cop_dist_max": _stat(v["zmp_cop_dist"], "max"),
            "zmp_cop_dist_mean": _stat(v["zmp_cop_dist"], "mean"),
            "cop_ip_tilt_max": _stat(v["cop_ip_tilt"], "max"),
            "cop_ip_angacc_max": _stat(v["cop_ip_angacc"], "max"),
            "cop_ip_tilt_max_after_fault": self._after_fault("cop_ip_tilt"),
            "zmp_cop_dist_max_after_fault": self._after_fault("zmp_cop_dist"),
            "stability_samples": len(v["margin"]),
            "zmp_samples": len(v["zmp_margin"]),
            "foot_slip_m": self._slip if self._sampler is None else self._sampler.slip,
            "stability_violations": json.dumps(
                {k: round(t, 3) for k, t in sorted(self._first.items())}, separators=(",", ":")
            ),
        }


class PlanMetrics:
    """Residual magnitude and guard counters of the planner, once per new plan."""

    def start(self, ctx: TrialContext, state: RobotState) -> None:
        self._last: object = None
        self._norms: list[float] = []
        self._counters: dict[str, int] = {}

    def on_step(self, ctx, state, cmd, plan, tau) -> None:
        if plan is self._last:
            return
        self._last = plan
        r = np.asarray(plan.residual, dtype=float).ravel()
        self._norms.append(float(np.sqrt(r @ r)))
        for key, value in plan.counters.items():
            self._counters[key] = self._counters.get(key, 0) + int(value)

    def summary(self, ctx: TrialContext, state: RobotState) -> dict[str, Any]:
        c = self._counters
        return {
            "residual_norm_mean": float(np.mean(self._norms)) if self._norms else 0.0,
            "residual_norm_max": max(self._norms) if self._norms else 0.0,
            "guard_clamps": c.get("guard_clamps", 0),
            "guard_scalings": c.get("guard_scalings", 0),
            "planner_counters": json.dumps(dict(sorted(c.items())), separators=(",", ":")),
        }


class TraceSaver:
    """Writes the traces the other observers left in ctx.extras["trace"] to
    DIR/<trial_id>.npz, with the fault onsets; run it last. Adds no columns."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)

    def start(self, ctx: TrialContext, state: RobotState) -> None:
        pass

    def on_step(self, ctx, state, cmd, plan, tau) -> None:
        pass

    def summary(self, ctx: TrialContext, state: RobotState) -> dict[str, Any]:
        if not self.directory.parent.is_dir():  # the results directory is gone (moved)
            return {}
        arrays = dict(ctx.extras.get("trace", {}))
        faults = ctx.extras.get("faults")
        onsets = dict(faults.onsets) if faults is not None else {}
        arrays["fault_names"] = np.asarray(list(onsets), dtype=str)
        arrays["fault_onsets"] = np.asarray(list(onsets.values()), dtype=np.float32)
        arrays["t_end"] = np.float32(state.t)
        self.directory.mkdir(exist_ok=True)
        path = self.directory / f"{ctx.spec.trial_id}.npz"
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, **arrays)
        tmp.replace(path)
        return {}


def suite_observers(cfg: MetricsConfig = MetricsConfig()) -> list[Any]:
    """The observers every benchmark trial runs with, beside bench.trial's CoreMetrics."""
    from bench.feasible import FeasibleConfig, FeasibleRegionObserver

    obs: list[Any] = [
        StabilityObserver(cfg),
        FeasibleRegionObserver(
            FeasibleConfig(
                every=cfg.feasible_every, margin_every=cfg.feasible_margin_every, native=cfg.native
            )
        ),
        PlanMetrics(),
    ]
    if cfg.trace_dir is not None:
        obs.append(TraceSaver(cfg.trace_dir))
    return obs


__all__ = [
    "GRAVITY",
    "VIOLATION",
    "MetricsConfig",
    "PlanMetrics",
    "StabilityObserver",
    "TraceSaver",
    "convex_hull",
    "cop",
    "cop_ip",
    "polygon_area",
    "shortest_edge",
    "signed_distance",
    "suite_observers",
    "zmp",
]
