"""The compiled stability sample (sim.native's StabilitySampler) gives bench.stability's Python
path's numbers bit for bit: the support geometry on random, degenerate and ill-conditioned
inputs, the observer on random states, and whole trials' rows and traces."""

import dataclasses
import math
import struct

import mujoco
import numpy as np
import pytest

import sim.native as native
from bench.spec import TrialSpec
from bench.stability import MetricsConfig, StabilityObserver, cop_ip, suite_observers
from bench.trial import TrialContext, run_trial
from controllers.stack import LocomotionStack, StackConfig
from sim import geometry
from sim.faults import FaultInjector, JointFault, Push
from sim.terrain_families import make_terrain
from sim.world import World, WorldConfig

pytestmark = pytest.mark.skipif(not native.available(), reason="sim.native not built")

TIMING = {"wall_s", "rtf", "mpc_ms_p50", "mpc_ms_p99", "wbc_us_p50", "wbc_us_p99"}


def _bits(x):
    """A value's exact bits (floats), recursively through lists and tuples."""
    if isinstance(x, float):
        return struct.pack("<d", x)
    if isinstance(x, (list, tuple)):
        return type(x)(_bits(v) for v in x)
    if isinstance(x, dict):
        return {k: _bits(v) for k, v in x.items()}
    return x


def _point_sets(rng: np.random.Generator, n_sets: int):
    """Sets of 1-8 points: full-mantissa, on a grid (duplicates, ties in x, collinear), on a
    line, within the hull's 1e-12 collinearity threshold, repeated with signed zeros, and
    feet-like quadrilaterals; at scales from 1e-6 to 1e3 around offsets that cancel."""
    for k in range(n_sets):
        n = int(rng.integers(1, 9))
        scale = 10.0 ** rng.uniform(-6, 3)
        base = rng.normal(size=2) * 10.0 ** rng.uniform(-1, 2)
        kind = k % 6
        if kind == 0:
            pts = base + scale * rng.normal(size=(n, 2))
        elif kind == 1:
            pts = base + scale * rng.integers(-2, 3, size=(n, 2))
        elif kind == 2:
            pts = base + np.outer(rng.normal(size=n), rng.normal(size=2)) * scale
        elif kind == 3:
            pts = rng.choice([0.0, -0.0, 1.0, -1.0, 0.5], size=(n, 2))
        elif kind == 4:
            d = rng.normal(size=2)
            d /= np.linalg.norm(d)
            off = rng.choice([-2e-12, -1e-12, 0.0, 1e-12, 2e-12], size=n)
            pts = base + np.outer(rng.uniform(-1, 1, n), d) + np.outer(off, [-d[1], d[0]])
        else:
            corners = np.array([[0.2, 0.15], [0.2, -0.15], [-0.2, 0.15], [-0.2, -0.15]])
            pts = (
                base
                + corners[rng.permutation(4)[: min(n, 4)]]
                + rng.normal(0, 0.03, (min(n, 4), 2))
            )
        pts = [(float(x), float(y)) for x, y in pts]
        if kind != 3 and n > 1 and k % 4 == 0:  # an exact duplicate
            pts[int(rng.integers(n))] = pts[0]
        yield pts


def _queries(rng: np.random.Generator, hull: list) -> list[tuple[float, float]]:
    """Points about the hull: near it, on its vertices and edges, far out and inside."""
    a = np.array(hull)
    c, r = a.mean(axis=0), max(float(np.ptp(a)), 1e-9)
    out = [tuple(c + r * rng.normal(size=2)) for _ in range(3)]
    out.append(hull[int(rng.integers(len(hull)))])
    i = int(rng.integers(len(hull)))
    j = (i + 1) % len(hull)
    out.append(((hull[i][0] + hull[j][0]) / 2, (hull[i][1] + hull[j][1]) / 2))
    out.append(tuple(c + 100 * r * rng.normal(size=2)))
    out.append(tuple(c))
    return [(float(x), float(y)) for x, y in out]


def test_support_geometry_is_sim_geometrys_bit_for_bit():
    """_hull, _signed_distance, _area and _shortest_edge on 12,000 point sets and 84,000
    query points; and the inputs are ones where libm's hypot and another summation order
    would show."""
    g = native.module().StabilityGeometry()
    rng = np.random.default_rng(0)
    n_queries = 0
    libm_differs = order_differs = False
    for pts in _point_sets(rng, 12000):
        hull = geometry._hull(pts)
        assert _bits(g.hull(pts)) == _bits(hull)
        for h in (hull, pts):
            assert _bits(g.area(h)) == _bits(geometry._area(h))
            assert _bits(g.shortest_edge(h)) == _bits(geometry._shortest_edge(h))
        for px, py in _queries(rng, hull):
            assert _bits(g.signed_distance(px, py, hull)) == _bits(
                geometry._signed_distance(px, py, hull)
            )
            n_queries += 1
        m = len(hull)
        for i in range(m):
            ex, ey = hull[(i + 1) % m][0] - hull[i][0], hull[(i + 1) % m][1] - hull[i][1]
            libm_differs |= float(np.hypot(ex, ey)) != math.hypot(ex, ey)
        if m >= 3:
            terms = [
                hull[i][0] * hull[(i + 1) % m][1] - hull[(i + 1) % m][0] * hull[i][1]
                for i in range(m)
            ]
            order_differs |= 0.5 * sum(reversed(terms)) != geometry._area(hull)
    assert n_queries == 84000
    assert libm_differs and order_differs
    # no points, one point, a segment
    for h in ([], [(0.5, -0.25)], [(0.0, 0.0), (3.0, 4.0)]):
        for px, py in ((1.0, 1.0), (0.0, 0.0), (-0.0, 2.0)):
            assert _bits(g.signed_distance(px, py, h)) == _bits(
                geometry._signed_distance(px, py, h)
            )
        assert _bits(g.shortest_edge(h)) == _bits(geometry._shortest_edge(h))
        assert g.area(h) == geometry._area(h) == 0.0
    assert g.hull([]) == []
    assert g.hull([(-0.0, 1.0), (0.0, 1.0)]) == [(-0.0, 1.0)]  # the set keeps the first
    assert math.copysign(1.0, g.hull([(-0.0, 1.0), (0.0, 1.0)])[0][0]) == -1.0


def test_segment_distance_zmp_and_cop_ip_are_pythons_bit_for_bit():
    """_segment_distance (degenerate and near-degenerate segments, clamped ends), _zmp (free
    fall, overflow) and cop_ip (pendulums below 1 um, zero acceleration) on random inputs."""
    g = native.module().StabilityGeometry()
    rng = np.random.default_rng(1)
    for k in range(20000):
        s = 10.0 ** rng.uniform(-10, 2)
        a = tuple(float(v) for v in rng.normal(size=2))
        b = (a[0] + s * float(rng.normal()), a[1] + s * float(rng.normal()))
        if k % 7 == 0:
            b = a
        p = tuple(float(v) for v in np.array(a) + rng.normal(size=2) * 10.0 ** rng.uniform(-3, 1))
        assert _bits(g.segment_distance(*p, a, b)) == _bits(geometry._segment_distance(*p, a, b))
        com = [float(v) for v in rng.normal(size=3)]
        mass = float(rng.uniform(5, 20))
        p_dot = [float(v) for v in rng.normal(size=3) * 10.0 ** rng.uniform(-2, 3)]
        if k % 5 == 0:
            p_dot[2] = -mass * 9.81 + float(rng.choice([0.0, 1e-9, 1e-10, 1e-3]))
        if k % 97 == 0:
            p_dot[0] = 1e308
        l_dot = [float(v) for v in rng.normal(size=3) * 10.0 ** rng.uniform(-2, 2)]
        gz = float(rng.normal())
        ours = g.zmp(*com, p_dot, l_dot, mass, gz, 9.81)
        theirs = geometry._zmp(*com, p_dot, l_dot, mass, gz, 9.81)
        assert _bits(ours) == _bits(theirs)
        c = np.array(com)
        cop3 = c + rng.normal(size=3) * 10.0 ** rng.uniform(-7.5, 0.5)
        acc = rng.normal(size=3) * 10.0 ** rng.uniform(-1, 2) * (k % 11 != 0)
        assert _bits(tuple(g.cop_ip(c, cop3, acc))) == _bits(cop_ip(c, cop3, acc))


class _Onset:
    """A fault injector's response_onset: None before 0.6 s, then 0.6, moving to 0.9 at 1.2 s
    (the observer keeps the first value it read); counts its reads."""

    faults = ("calf_loss",)

    def __init__(self) -> None:
        self.t = 0.0
        self.reads = 0

    @property
    def response_onset(self) -> float | None:
        self.reads += 1
        if self.t < 0.6:
            return None
        return 0.6 if self.t < 1.2 else 0.9


def _observers(**cfg):
    world = World(make_terrain("flat", 0.0, 0), WorldConfig())
    stack = LocomotionStack(world.robot, world.dt, StackConfig())
    state = world.reset()
    pair, onsets = [], []
    for nat in (True, False):
        onsets.append(_Onset())
        ctx = TrialContext(TrialSpec(), world, stack, None, None, extras={"faults": onsets[-1]})
        obs = StabilityObserver(MetricsConfig(native=nat, every=1, **cfg))
        obs.start(ctx, state)
        pair.append((obs, ctx))
    assert pair[0][0].engine == "native" and pair[1][0].engine == "python"
    return world, state, pair, onsets


@pytest.mark.parametrize("cfg", [{}, {"zmp_window": 1, "trace_every": 1, "load_gate": 0.0}])
def test_the_sample_on_random_states_is_the_python_paths(cfg):
    """1,500 samples of random motion, stance flags, feet (coinciding ones too), COM (outside
    the support, NaN), load (none, negative, NaN) and repeated times: every value list, first
    violation, after-fault value (and each read of the onset), trace point and column."""
    world, state, pair, onsets = _observers(**cfg)
    m, d = world.model, world.data
    rng = np.random.default_rng(2)
    q0 = d.qpos.copy()
    impulse, vel = np.zeros(4), np.zeros(m.nv)
    t = 0.0
    for k in range(1500):
        d.qpos[:] = q0
        d.qpos[7:] += rng.normal(0.0, 0.2, m.nq - 7)
        vel = 0.9 * vel + rng.normal(0.0, 0.05, m.nv) * (30.0 if k % 37 == 0 else 1.0)
        d.qvel[:] = vel
        mujoco.mj_forward(m, d)
        st = world.state()
        feet = st.foot_pos.copy()
        if k % 13 == 0:
            feet[1] = feet[0]
        com = st.com + rng.normal(0.0, 0.1, 3) * (3.0 if k % 17 == 0 else 1.0)
        if k % 101 == 0:
            com[0] = math.nan
        fz = float(rng.choice([0.0, -50.0, 0.5, 150.0, 150.0, 150.0, 150.0, 150.0]))
        x, y = com[0:2] + rng.normal(0.0, 0.05, 2)
        if math.isfinite(x):
            impulse = impulse + 0.01 * np.array([fz, fz * x, fz * y, fz * 0.02])
        world.terrain_impulse = tuple(float(v) for v in impulse)
        if k % 89 == 0:
            world.terrain_impulse = (math.nan, 0.0, 0.0, 0.0)
        if k % 29 != 0:
            t += 0.01
        contact = rng.random(4) < 0.7 if k else np.ones(4, dtype=bool)
        s = dataclasses.replace(st, t=t, foot_contact=contact, foot_pos=feet, com=com)
        for (obs, ctx), onset in zip(pair, onsets, strict=True):
            onset.t = t
            obs.on_step(ctx, s, None, None, None)
    (a, ca), (b, cb) = pair
    assert onsets[0].reads == onsets[1].reads > 0
    assert _bits(a._values) == _bits(b._values) and len(a._values["zmp_margin"]) > 300
    assert _bits(a._after) == _bits(b._after) and len(a._after["cop_ip_tilt"]) > 10
    assert _bits(a._first) == _bits(b._first) and a._first
    assert _bits(a.trace) == _bits(b.trace) and len(a.trace) >= 59
    ra, rb = a.summary(ca, s), b.summary(cb, s)
    assert _bits(ra) == _bits(rb)
    assert ra["foot_slip_m"] > 0.0
    for key, arr in ca.extras["trace"].items():
        assert np.array_equal(arr, cb.extras["trace"][key], equal_nan=True)


def test_a_float_division_by_zero_raises_as_in_python():
    """A COP of no load (allowed by a negative min_force) divides by zero in both paths."""
    world, state, pair, _ = _observers(min_force=-1.0)
    legs = np.ones(4, dtype=bool)
    for obs, ctx in pair:
        for k in range(4):
            obs.on_step(ctx, dataclasses.replace(state, t=0.01 * k, foot_contact=legs), *[None] * 3)
        with pytest.raises(ZeroDivisionError):
            obs.on_step(ctx, dataclasses.replace(state, t=0.04, foot_contact=legs), *[None] * 3)


def test_slip_speed_is_the_python_paths():
    """The contact point's horizontal speed (mj_jac, numpy's matmul by its dgemv call) at
    random configurations and velocities."""
    world, _, pair, _ = _observers()
    (a, _), (b, _) = pair
    m, d = world.model, world.data
    rng = np.random.default_rng(3)
    q0 = d.qpos.copy()
    for _ in range(500):
        d.qpos[:] = q0 + np.r_[rng.normal(0.0, 0.1, 3), np.zeros(4), rng.normal(0.0, 0.3, m.nq - 7)]
        d.qvel[:] = rng.normal(0.0, 1.0, m.nv)
        mujoco.mj_forward(m, d)
        feet = world.state().foot_pos
        for i in range(4):
            assert a._sampler.slip_speed(i, feet[i]) == b._slip_speed(i, feet[i].tolist())


def test_the_python_path_runs_where_the_module_is_not_built(monkeypatch):
    monkeypatch.setattr(native, "module", lambda: None)
    world = World(make_terrain("flat", 0.0, 0), WorldConfig())
    stack = LocomotionStack(world.robot, world.dt, StackConfig())
    obs = StabilityObserver(MetricsConfig(native=True))
    obs.start(TrialContext(TrialSpec(), world, stack, None, None), world.reset())
    assert obs.engine == "python"


def _faulty(ctx: TrialContext) -> None:
    """A calf lost at 1.2 s after a push at 0.7 s (the response onset is the calf's)."""
    events = [
        Push("push", (90.0, 30.0, 0.0), 0.7, 0.15),
        JointFault("calf_loss", "RR", "calf", "zero", 1.2),
    ]
    ep = ctx.episode
    assert ep is not None
    ep.faults = FaultInjector(events, ctx.world.dt)
    ctx.extras["faults"] = ep.faults


def _pushed(ctx: TrialContext) -> None:
    """A push at 0.8 s as the trial's fault (the response onset is the fault's)."""
    ep = ctx.episode
    assert ep is not None
    ep.faults = FaultInjector([Push("push", (0.0, 110.0, 0.0), 0.8, 0.2)], ctx.world.dt)
    ctx.extras["faults"] = ep.faults


@pytest.mark.parametrize(
    ("terrain", "difficulty", "planner", "duration", "setup"),
    [
        ("stones", 0.5, "quadsdk", 3.0, None),
        ("rough", 0.5, "raibert", 3.0, None),
        ("flat", 0.0, "raibert", 2.5, _faulty),
        ("stairs", 0.4, "raibert", 2.5, _pushed),
    ],
)
def test_a_trial_is_the_same_row_and_traces(
    terrain, difficulty, planner, duration, setup, tmp_path
):
    """The suite's observers on a whole trial, the sample compiled and not: every column and
    every trace array the same."""
    spec = TrialSpec(
        terrain=terrain, difficulty=difficulty, seed=0, duration=duration, vx=0.4, planner=planner
    )
    rows, traces = [], []
    for nat in (True, False):
        out = tmp_path / str(nat)
        obs = suite_observers(MetricsConfig(native=nat, trace_dir=str(out)))
        rows.append(run_trial(spec, observers=obs, setup=setup))
        assert obs[0].engine == ("native" if nat else "python")
        with np.load(out / f"{spec.trial_id}.npz") as z:
            traces.append({k: z[k] for k in z.files})
    fast, slow = rows
    assert fast.keys() == slow.keys()
    assert [k for k in fast if k not in TIMING and _bits(fast[k]) != _bits(slow[k])] == []
    assert fast["stability_samples"] > 100 and fast["zmp_samples"] > 50
    if setup is not None:
        assert fast["cop_ip_tilt_max_after_fault"] > 0.0
        assert fast["zmp_cop_dist_max_after_fault"] > 0.0
    assert traces[0].keys() == traces[1].keys() and len(traces[0]["t"]) > 20
    for k, v in traces[0].items():
        assert v.dtype == traces[1][k].dtype
        assert np.array_equal(v, traces[1][k], equal_nan=v.dtype.kind == "f"), k
