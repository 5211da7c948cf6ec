"""Foothold hazard map: 1 in holes and on edges, 0 on open ground, falling off in between."""

import numpy as np
import pytest

from planners.traversability import traversability_map
from policies.hazard import hazard_map
from sim.exceptions import ConfigError
from sim.terrain_families import make_terrain


def test_flat_and_ramps_have_no_hazard():
    for family in ("flat", "slopes"):
        h = hazard_map(make_terrain(family, 0.8, 0))
        assert float(h.hazard.max()) == 0.0


def test_trench_is_hazardous_and_open_ground_is_not():
    terrain = make_terrain("gaps", 0.5, 0)
    tmap = traversability_map(terrain)
    h = hazard_map(terrain, falloff=0.06)
    xs, ys = terrain.xs(), terrain.ys()
    row = int(np.argmin(np.abs(ys)))  # the centre line y = 0
    holes = np.flatnonzero(tmap.hole[row])
    assert holes.size > 0
    x_hole = xs[holes[holes.size // 2]]
    edge_x = xs[holes[0]]  # the trench's first hole vertex along +x
    centre = h(np.array([x_hole]), np.array([0.0]))[0]
    rim = h(np.array([edge_x]), np.array([0.0]))[0]
    assert 1.0 < rim < centre <= 3.0  # deeper inside the trench is worse
    # walking back from the trench the hazard falls to 0 on solid ground
    back = np.array([edge_x - d for d in (0.0, 0.04, 0.08, 0.12, 0.2)])
    vals = h(back, np.zeros_like(back))
    assert np.all(np.diff(vals) <= 1e-12)  # non-increasing away from the trench
    assert vals[2] <= 1.0 and vals[-1] == 0.0
    # outside the field everything is a hazard
    assert h(np.array([xs[-1] + 1.0]), np.array([0.0]))[0] == 3.0


def test_bad_falloff_is_a_config_error():
    with pytest.raises(ConfigError):
        hazard_map(make_terrain("flat", 0.0, 0), falloff=0.0)
    with pytest.raises(ConfigError):
        hazard_map(make_terrain("flat", 0.0, 0), max_hazard=0.5)
