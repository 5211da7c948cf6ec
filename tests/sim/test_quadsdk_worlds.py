"""Tests of sim.quadsdk_worlds: Quad-SDK's test worlds as fixed terrains, checked against
their stated geometry (REFERENCE §10: features at x = 3 m, slope_20 a 20 % grade, rough_25cm
spanning 2-23 cm with faces up to 37 deg)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim.exceptions import ConfigError
from sim.quadsdk_worlds import FEATURE_X, ROUGH_BLEND, SLOPE_PLATEAU, SLOPE_RAMP, WORLDS
from sim.terrain import Heightfield
from sim.terrain_families import DEFAULT_CONFIG, TERRAINS, TerrainConfig, make_terrain

CFG = DEFAULT_CONFIG
RES = CFG.resolution
TOL = 1e-9


def _profile(hf: Heightfield) -> np.ndarray:
    """Heights along x, checking that the field is constant along y."""
    assert np.all(hf.heights == hf.heights[0]), "not constant along y"
    return hf.heights[0]


def _face_slopes_deg(hf: Heightfield) -> np.ndarray:
    """Slope [deg] of every MuJoCo triangle (each cell split on its (x min, y min) to
    (x max, y max) diagonal)."""
    h, r = hf.heights, hf.resolution
    # lower triangle: (i, j), (i+1, j), (i+1, j+1); upper: (i, j), (i, j+1), (i+1, j+1)
    lower = np.hypot((h[:-1, 1:] - h[:-1, :-1]) / r, (h[1:, 1:] - h[:-1, 1:]) / r)
    upper = np.hypot((h[1:, 1:] - h[1:, :-1]) / r, (h[1:, :-1] - h[:-1, :-1]) / r)
    return np.degrees(np.arctan(np.maximum(lower, upper)))


def test_registry_names_and_no_clash_with_the_families() -> None:
    assert list(WORLDS) == [
        "qs_flat",
        "qs_step_10",
        "qs_step_20",
        "qs_step_25",
        "qs_step_30",
        "qs_gap_20",
        "qs_gap_40",
        "qs_gap_80",
        "qs_slope_20",
        "qs_rough_25",
    ]
    assert not set(WORLDS) & set(TERRAINS)
    assert all(w.summary for w in WORLDS.values())


@pytest.mark.parametrize("name", list(WORLDS))
def test_fixed_whatever_the_seed_and_difficulty_on_the_shared_grid(name: str) -> None:
    a = make_terrain(name, 0.0, 0)
    b = make_terrain(name, 1.0, 12345)
    c = WORLDS[name](0.5, np.random.default_rng(7), CFG)
    assert a.sha256() == b.sha256() == c.sha256()
    flat = TERRAINS["flat"](0.0, np.random.default_rng(0), CFG)
    assert a.shape == flat.shape and a.origin == flat.origin and a.resolution == RES
    # the pad and the ground up to the feature are flat at 0
    before = a.xs() < FEATURE_X - RES + TOL
    assert np.all(a.heights[:, before] == 0.0)
    assert np.all(a.height(np.linspace(CFG.pad_start, CFG.pad_end, 50), 0.0) == 0.0)


@pytest.mark.parametrize("cm", [10, 20, 25, 30])
def test_step_rises_at_3_m_and_stays_up(cm: int) -> None:
    hf = make_terrain(f"qs_step_{cm}", 0.0, 3)
    p, xs = _profile(hf), hf.xs()
    rise = cm / 100.0
    assert np.all(p[xs < FEATURE_X] == 0.0)
    assert np.all(p[xs > FEATURE_X] == rise)  # exactly, up to the end of the field
    # the riser is the one cell straddling x = 3 m: 2.98 to 3.02, mid-height at 3.00
    assert hf.height(2.98, 0.0) == pytest.approx(0.0, abs=1e-12)
    assert hf.height(3.02, 0.0) == pytest.approx(rise, abs=1e-12)
    assert hf.height(FEATURE_X, 0.3) == pytest.approx(rise / 2, abs=1e-9)


@pytest.mark.parametrize("cm", [20, 40, 80])
def test_gap_opens_at_3_m_width_and_depth(cm: int) -> None:
    hf = make_terrain(f"qs_gap_{cm}", 0.0, 3)
    p, xs = _profile(hf), hf.xs()
    width = cm / 100.0
    bottom = (xs > FEATURE_X) & (xs < FEATURE_X + width)
    assert np.all(p[bottom] == -CFG.gap_depth)
    assert np.all(p[~bottom] == 0.0)  # ground at 0 before and after, nothing else
    # mid-depth the trench runs from x = 3 to 3 + width (one-cell walls)
    half = -0.5 * CFG.gap_depth
    assert hf.height(FEATURE_X, 0.0) == pytest.approx(half, abs=1e-9)
    assert hf.height(FEATURE_X + width, 0.0) == pytest.approx(half, abs=1e-9)
    assert hf.height(FEATURE_X + width + RES, 0.0) == pytest.approx(0.0, abs=1e-12)


def test_gap_40_is_0_4_m_wide_and_0_3_m_deep() -> None:
    hf = make_terrain("qs_gap_40", 0.0, 0)
    p, xs = _profile(hf), hf.xs()
    low = xs[p < -0.1]
    assert low.min() == pytest.approx(3.02) and low.max() == pytest.approx(3.38)
    assert p.min() == -0.3 and CFG.gap_depth == 0.3
    # the rims (last vertex at 0 before, first after) are 2.98 and 3.42 m: width + one cell
    rims = xs[np.flatnonzero(p < 0)[0] - 1], xs[np.flatnonzero(p < 0)[-1] + 1]
    assert rims == (pytest.approx(2.98), pytest.approx(3.42))


def test_slope_is_a_20_percent_grade_up_plateau_down() -> None:
    hf = make_terrain("qs_slope_20", 0.0, 0)
    p, xs = _profile(hf), hf.xs()
    top = 0.2 * SLOPE_RAMP
    x1, x2 = FEATURE_X + SLOPE_RAMP, FEATURE_X + SLOPE_RAMP + SLOPE_PLATEAU
    x3 = x2 + SLOPE_RAMP
    grade = np.diff(p) / RES
    mid = 0.5 * (xs[1:] + xs[:-1])
    up = (mid > FEATURE_X + RES) & (mid < x1 - RES)
    down = (mid > x2 + RES) & (mid < x3 - RES)
    assert np.allclose(grade[up], 0.20, atol=0.005)
    assert np.allclose(grade[down], -0.20, atol=0.005)
    assert math.degrees(math.atan(0.2)) == pytest.approx(11.31, abs=0.01)
    assert np.allclose(p[(xs > x1 + RES) & (xs < x2 - RES)], top)
    assert np.allclose(p[xs > x3 + RES], 0.0) and np.allclose(p[xs < FEATURE_X - RES], 0.0)
    assert p.max() == pytest.approx(0.30) and x3 == pytest.approx(7.0)


def test_rough_25_span_and_steepest_face() -> None:
    hf = make_terrain("qs_rough_25", 0.0, 0)
    h, xs = hf.heights, hf.xs()
    assert h.min() >= 0.0 and h.max() <= 0.25
    patch = h[:, xs >= FEATURE_X + ROUGH_BLEND]
    assert patch.min() == pytest.approx(0.02, abs=0.005)
    assert patch.max() == pytest.approx(0.23, abs=0.005)
    assert abs(float(_face_slopes_deg(hf).max()) - 37.0) < 5.0
    # not a step in disguise: rough across y as well as x
    assert np.std(patch, axis=0).mean() > 0.02


def test_worlds_match_mujocos_surface() -> None:
    """The worlds are ordinary heightfields: MuJoCo collides with what height() says."""
    for name in ("qs_step_25", "qs_rough_25"):
        hf = make_terrain(name, 0.0, 0)
        spec = mujoco.MjSpec()
        hf.add_to_spec(spec)
        model = spec.compile()
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        rng = np.random.default_rng(1)
        geom = np.zeros(1, dtype=np.int32)
        for x, y in zip(rng.uniform(2.5, 4.0, 40), rng.uniform(-1.0, 1.0, 40), strict=True):
            top = 1.0
            dist = mujoco.mj_ray(
                model, data, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geom
            )
            assert top - dist == pytest.approx(hf.height(x, y), abs=2e-6)


def test_other_grids_keep_the_feature_at_3_m() -> None:
    cfg = TerrainConfig(width=2.0, pad_start=-2.0, length=9.0)
    hf = make_terrain("qs_step_20", 0.0, 0, cfg)
    p, xs = _profile(hf), hf.xs()
    assert np.all(p[xs < FEATURE_X - TOL] == 0.0) and np.all(p[xs >= FEATURE_X - TOL] == 0.2)
    assert hf.extent[0] == -2.0


def test_unknown_name_lists_families_and_worlds() -> None:
    with pytest.raises(ConfigError) as err:
        make_terrain("qs_step_99", 0.0, 0)
    message = str(err.value)
    assert "\n" not in message and "qs_step_20" in message and "stairs" in message
