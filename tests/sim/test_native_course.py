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
