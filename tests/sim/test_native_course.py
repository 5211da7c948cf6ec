"""The compiled course measure and terrain height (sim.native) are the Python paths' numbers
bit for bit."""

import math

import numpy as np
import pytest

import sim.native as native
from episode.course import CommandCourse
from sim.terrain_families import make_terrain

pytestmark = pytest.mark.skipif(not native.available(), reason="sim.native not built")


def _pair(rng: np.random.Generator) -> tuple[CommandCourse, CommandCourse]:
    start = rng.normal(size=2)
    yaw = float(rng.uniform(-3, 3))
    cmd = (float(rng.choice([-1, 1]) * rng.uniform(0.8, 1.2)), float(rng.uniform(-0.5, 0.5)))
    yaw_rate = float(rng.choice([0.0, rng.uniform(-1, 1)]))
    compiled = CommandCourse(start, yaw, *cmd, yaw_rate, 0.5)
    python = CommandCourse(start, yaw, *cmd, yaw_rate, 0.5)
    python._native = None
    assert compiled._native is not None
    return compiled, python


def test_measure_is_the_python_loops_bit_for_bit():
    """Along, cross and the nearest segment over straight lines and arcs (the polyline grows
    past its first arrays), a robot that wanders off and comes back, the stand before the
    course starts, and queries exactly on a vertex (ties between two segments)."""
    rng = np.random.default_rng(0)
    n = 0
    for _ in range(12):
        a, b = _pair(rng)
        pos = np.array([a._x, a._y])
        t = 0.0
        for k in range(12000):
            a.advance(t, 0.002)
            b.advance(t, 0.002)
            t += 0.002
            if k % 11:
                continue
            pos += rng.normal(0.0, 0.02, 2) + 0.05 * (np.array([a._x, a._y]) - pos)
            x, y = float(pos[0]), float(pos[1])
            if k % 49 == 0 and a._n > 3:  # exactly on a vertex
                x, y = float(a._px[a._n - 3]), float(a._py[a._n - 3])
            assert a.measure(x, y) == b.measure(x, y)
            assert a._nearest == b._nearest
            n += 1
        assert a._n > 256  # grew past the first arrays
    assert n > 12000


@pytest.mark.parametrize("family", ["rough", "stairs", "stones", "slopes"])
def test_height_at_is_the_python_paths(family, monkeypatch):
    ter = make_terrain(family, 0.7, np.random.default_rng(3))
    rng = np.random.default_rng(4)
    xmin, xmax, ymin, ymax = ter.extent
    xs, ys = rng.uniform(xmin - 1, xmax + 1, 3000), rng.uniform(ymin - 1, ymax + 1, 3000)
    pts = list(zip(xs, ys, strict=True))
    pts += [(x, y) for x in ter.xs()[::9] for y in ter.ys()[::9]]  # on the vertices
    compiled = [ter.height_at(float(x), float(y)) for x, y in pts]
    monkeypatch.setattr(native, "module", lambda: None)
    python = [ter.height_at(float(x), float(y)) for x, y in pts]
    assert compiled == python
    with pytest.raises(ValueError):
        ter.height_at(math.nan, 0.0)


@pytest.mark.parametrize("family", ["rough", "stairs"])
def test_height_xy_is_the_python_paths(family, monkeypatch):
    """Heightfield.height_xy on (n, 2) points (on and off the grid, on its vertices, a
    strided view) compiled and without the module: height_at's values, bit for bit."""
    ter = make_terrain(family, 0.7, np.random.default_rng(3))
    rng = np.random.default_rng(5)
    xmin, xmax, ymin, ymax = ter.extent
    xy = np.column_stack(
        [rng.uniform(xmin - 1, xmax + 1, 2000), rng.uniform(ymin - 1, ymax + 1, 2000)]
    )
    xy = np.vstack([xy, [(x, y) for x in ter.xs()[::9] for y in ter.ys()[::9]]])
    want = np.array([ter.height_at(float(x), float(y)) for x, y in xy])
    np.testing.assert_array_equal(ter.height_xy(xy), want)
    wide = np.zeros((len(xy), 3))
    wide[:, 0:2] = xy
    np.testing.assert_array_equal(ter.height_xy(wide[:, 0:2]), want)  # not contiguous
    monkeypatch.setattr(native, "module", lambda: None)
    np.testing.assert_array_equal(ter.height_xy(xy), want)


def test_the_fall_and_field_tests_are_the_python_paths():
    """episode.loop's compiled Checks against has_fallen and Episode.inside_field on states
    over a rough field: bases low and high over the terrain, tipped in roll and pitch at the
    limit, trunk contacts, points on and beyond the field's inner bounds; a NaN position
    raises as the Python height query does."""
    import dataclasses

    from episode.loop import Episode
    from planners.raibert import RaibertPlanner
    from sim.world import has_fallen

    terrain = make_terrain("rough", 0.75, np.random.default_rng(0))
    ep = Episode(terrain, RaibertPlanner(), seed=0, duration=1.0)
    checks = ep._checks()
    assert checks is not None
    lim, rng = ep.limits, np.random.default_rng(5)
    x0, x1, y0, y1 = terrain.extent
    edge = lim.course_edge
    seen = set()
    for k in range(3000):
        x = float(rng.uniform(x0 - 0.2, x1 + 0.2))
        y = float(rng.uniform(y0 - 0.2, y1 + 0.2))
        if k % 7 == 0:  # on the inner bound itself
            x = x0 + edge if k % 2 else x1 - edge
        z = float(terrain.height(x, y)) + float(rng.choice([lim.min_base_clearance, 0.05, 0.3]))
        tilt = float(rng.choice([0.0, lim.max_tilt, np.nextafter(lim.max_tilt, 2.0), -1.2]))
        rpy = np.array([tilt, 0.0, 0.1]) if k % 2 else np.array([0.0, tilt, 0.1])
        state = dataclasses.replace(
            ep.state, pos=np.array([x, y, z]), rpy=rpy, trunk_contact=bool(k % 11 == 0)
        )
        want = int(has_fallen(state, terrain, lim.min_base_clearance, lim.max_tilt)) + (
            0 if ep.inside_field(state) else 2
        )
        assert checks.check(state) == want, (x, y, z, rpy)
        seen.add(want)
    assert seen == {0, 1, 2, 3}
    bad = dataclasses.replace(ep.state, pos=np.array([np.nan, 0.0, 0.3]))
    with pytest.raises(ValueError):
        checks.check(bad)
