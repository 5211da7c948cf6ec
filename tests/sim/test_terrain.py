"""Tests of sim.terrain (Heightfield, MuJoCo agreement) and sim.terrain_families."""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from sim.exceptions import ConfigError
from sim.terrain import Heightfield, from_array
from sim.terrain_families import DEFAULT_CONFIG, TERRAINS, TerrainConfig, make_terrain

CFG = DEFAULT_CONFIG
RES = CFG.resolution

GAPS_HASH = "377e253c9deef2fc35b50bb06972edd6e3c3984e0408a9c82bacdbcef1000ae6"
"""sha256 of make_terrain("gaps", 0.5, 0): a change of generator must be deliberate."""


def _runs(mask: np.ndarray) -> np.ndarray:
    """Lengths of the runs of True in a 1-D mask."""
    edges = np.diff(np.r_[0, mask.astype(int), 0])
    return np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)


def _course(hf: Heightfield) -> np.ndarray:
    """Heights of the columns past the pad."""
    return hf.heights[:, hf.xs() > CFG.pad_end + 1e-9]


def _ray_heights(hf: Heightfield, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """z where a vertical ray hits the hfield geom of a model holding only ``hf``."""
    spec = mujoco.MjSpec()
    hf.add_to_spec(spec)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    top = float(hf.heights.max()) + 1.0
    geomid = np.zeros(1, dtype=np.int32)
    down = np.array([0.0, 0.0, -1.0])
    out = np.empty(x.size)
    for k in range(x.size):
        dist = mujoco.mj_ray(model, data, np.array([x[k], y[k], top]), down, None, 1, -1, geomid)
        assert geomid[0] == 0, "ray missed the terrain"
        out[k] = top - dist
    return out


def _other_diagonal(hf: Heightfield, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Interpolation on the (x max, y min)-(x min, y max) diagonal: the wrong convention."""
    u = (x - hf.origin[0]) / hf.resolution
    v = (y - hf.origin[1]) / hf.resolution
    i, j = u.astype(int), v.astype(int)
    fu, fv = u - i, v - j
    H = hf.heights
    h00, h01, h10, h11 = H[j, i], H[j, i + 1], H[j + 1, i], H[j + 1, i + 1]
    low = h00 + (h01 - h00) * fu + (h10 - h00) * fv
    high = h11 + (h10 - h11) * (1 - fu) + (h01 - h11) * (1 - fv)
    return np.where(fu + fv <= 1.0, low, high)


@pytest.mark.parametrize(("name", "difficulty"), [("rough", 0.8), ("stairs", 1.0)])
def test_height_matches_mujoco_ray(name: str, difficulty: float) -> None:
    hf = make_terrain(name, difficulty, 7)
    rng = np.random.default_rng(123)
    xmin, xmax, ymin, ymax = hf.extent
    x = rng.uniform(xmin + 1e-3, xmax - 1e-3, 200)
    y = rng.uniform(ymin + 1e-3, ymax - 1e-3, 200)
    if name == "stairs":  # half the points on the risers, where an x offset shows most
        x[:100] = rng.uniform(CFG.pad_end - 0.05, CFG.pad_end + 2.0, 100)
    z = _ray_heights(hf, x, y)
    np.testing.assert_allclose(z, hf.height(x, y), rtol=0.0, atol=1e-6)
    if name == "rough":  # the points discriminate between the two diagonals
        assert np.max(np.abs(z - _other_diagonal(hf, x, y))) > 1e-3


def test_hand_made_field_matches_mujoco_and_orientation() -> None:
    # non-square, off-centre, one raised vertex at row 1 (y), column 3 (x)
    H = np.zeros((4, 6))
    H[1, 3] = 0.5
    hf = Heightfield(H, 0.1, (0.3, -0.2))
    assert hf.height(0.6, -0.1) == pytest.approx(0.5)
    assert hf.height(0.6, -0.1) == pytest.approx(
        float(_ray_heights(hf, *np.array([[0.6], [-0.1]]))[0])
    )
    x = np.linspace(0.31, 0.79, 41)
    y = np.full_like(x, -0.07)
    np.testing.assert_allclose(_ray_heights(hf, x, y), hf.height(x, y), atol=1e-6)


def test_flat_field_compiles_and_sits_at_its_height() -> None:
    hf = Heightfield(np.full((3, 3), 0.25), 0.5, (-0.5, -0.5))
    np.testing.assert_allclose(_ray_heights(hf, np.array([0.1]), np.array([0.2])), 0.25, atol=1e-6)


def test_add_to_spec_sets_friction_and_condim() -> None:
    spec = mujoco.MjSpec()
    make_terrain("flat", 0.0, 0).add_to_spec(spec, name="ground", friction=(1.1, 0.01, 0.002))
    model = spec.compile()
    np.testing.assert_allclose(model.geom_friction[0], [1.1, 0.01, 0.002])
    assert model.geom_condim[0] == 3
    assert model.hfield_size[0, 2] > 0.0
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, "ground") == 0


def test_height_clamps_outside_and_accepts_scalars_and_arrays() -> None:
    hf = make_terrain("rough", 1.0, 3)
    xmin, xmax, ymin, ymax = hf.extent
    assert hf.height(xmax + 5.0, ymin - 5.0) == pytest.approx(hf.heights[0, -1])
    assert isinstance(hf.height(1.7, 0.3), float)
    xs = np.array([[1.7, 2.3], [5.1, 9.9]])
    ys = np.array([0.3, -1.2])
    out = hf.height(xs, ys)
    assert out.shape == (2, 2)
    assert out[1, 0] == pytest.approx(hf.height(5.1, 0.3), abs=1e-15)


def test_patch_shape_and_centre() -> None:
    hf = make_terrain("rough", 1.0, 5)
    p = hf.patch(2.31, 0.17, 0.3, 9, yaw=0.7)
    assert p.shape == (9, 9)
    assert p[4, 4] == pytest.approx(hf.height(2.31, 0.17), abs=1e-12)
    # local x (columns) follows yaw
    c, s = math.cos(0.7), math.sin(0.7)
    assert p[4, 8] == pytest.approx(hf.height(2.31 + 0.3 * c, 0.17 + 0.3 * s), abs=1e-12)


def test_patches_are_the_patches_of_each_point_bit_for_bit() -> None:
    """Heightfield.patches (the policy's four legs in one query) is `patch` point by point,
    for rotated grids, points off the field and a single-vertex grid."""
    hf = make_terrain("rough", 1.0, 5)
    rng = np.random.default_rng(3)
    xy = np.column_stack([rng.uniform(-1.0, 12.0, 6), rng.uniform(-3.0, 3.0, 6)])
    for half, n, yaw in ((0.24, 13, 0.7), (0.3, 9, -2.9), (0.1, 1, 0.2)):
        many = hf.patches(xy, half, n, yaw)
        assert many.shape == (6, n, n)
        for k, (x, y) in enumerate(xy):
            one = hf.patch(float(x), float(y), half, n, yaw)
            assert one.tobytes() == many[k].tobytes()
    with pytest.raises(ConfigError, match="n >= 1"):
        hf.patches(xy, 0.2, 0)


def test_normal_on_slope_and_unit_length() -> None:
    hf = make_terrain("slopes", 1.0, 0)
    theta = math.radians(36.0)
    n = hf.normal(CFG.pad_end + 1.0, 0.1)
    np.testing.assert_allclose(n, [-math.sin(theta), 0.0, math.cos(theta)], atol=1e-9)
    rough = make_terrain("rough", 1.0, 0)
    normals = rough.normal(np.linspace(0.0, 10.0, 50), np.linspace(-1.5, 1.5, 50))
    np.testing.assert_allclose(np.linalg.norm(normals, axis=-1), 1.0)


@pytest.mark.parametrize("name", sorted(TERRAINS))
def test_same_seed_same_hash_and_pad_flat(name: str) -> None:
    a = make_terrain(name, 0.6, 11)
    b = make_terrain(name, 0.6, np.random.default_rng(11))
    assert a.sha256() == b.sha256()
    pad = a.heights[:, a.xs() <= CFG.pad_end + 1e-9]
    assert pad.shape[1] == round((CFG.pad_end - CFG.pad_start) / RES) + 1
    assert np.all(pad == 0.0)
    assert a.extent == pytest.approx((CFG.pad_start, CFG.x_end, -0.5 * CFG.width, 0.5 * CFG.width))
    assert a.height(0.0, 0.0) == 0.0


def test_hard_coded_hash() -> None:
    assert make_terrain("gaps", 0.5, 0).sha256() == GAPS_HASH


@pytest.mark.parametrize("name", ["rough", "stones", "gaps"])
def test_different_seeds_differ(name: str) -> None:
    assert not np.array_equal(
        make_terrain(name, 0.5, 1).heights, make_terrain(name, 0.5, 2).heights
    )


def test_rough_amplitude() -> None:
    assert np.max(np.abs(make_terrain("rough", 0.0, 4).heights)) == 0.0
    noise = TerrainConfig(rough_block_height=(0.0, 0.0), rough_hole_fraction=(0.0, 0.0))
    assert np.max(np.abs(make_terrain("rough", 1.0, 4, noise).heights)) == pytest.approx(0.10)
    assert np.max(np.abs(make_terrain("rough", 0.5, 4, noise).heights)) == pytest.approx(0.05)


def test_rough_blocks_are_squares_with_vertical_steps() -> None:
    """Without the noise the field is the block lattice: constant on 0.3 m squares (7 or 8
    vertices a side), tops within +-h/2, vertical steps of up to h between two vertices."""
    cfg = TerrainConfig(rough_amplitude=(0.0, 0.0), rough_hole_fraction=(0.0, 0.0))
    H = _course(make_terrain("rough", 1.0, 6, cfg))
    h = cfg.rough_block_height[1]
    assert np.max(np.abs(H)) <= 0.5 * h
    steps = np.abs(np.diff(H, axis=1))
    assert 0.5 * h < np.max(steps) <= h
    runs = _runs(steps[H.shape[0] // 2] < 1e-12)  # flat stretches between two steps
    assert np.all(runs[1:-1] + 1 >= round(cfg.rough_block_size / RES) - 1)
    assert np.all(runs[1:-1] + 1 <= round(cfg.rough_block_size / RES) + 1)
    # the noise on top keeps its amplitude: the whole field differs from the blocks by it
    full = _course(make_terrain("rough", 1.0, 6, replace(cfg, rough_amplitude=(0.0, 0.1))))
    assert 0.0 < np.max(np.abs(full - H)) <= 0.10 + 1e-12


def test_rough_holes_are_missing_blocks() -> None:
    """A hole is a whole block dropped to rough_hole_depth below the lowest vertex of the rest;
    the same seed without holes gives the same ground elsewhere, the pad has none, and their
    share of the blocks follows rough_hole_fraction (none at difficulty 0)."""
    cfg = TerrainConfig(rough_hole_fraction=(0.0, 0.3))
    solid = replace(cfg, rough_hole_fraction=(0.0, 0.0))
    for seed in range(3):
        assert np.array_equal(
            make_terrain("rough", 0.0, seed, cfg).heights,
            make_terrain("rough", 0.0, seed, solid).heights,
        )
        hf = make_terrain("rough", 1.0, seed, cfg)
        H, ref = hf.heights, make_terrain("rough", 1.0, seed, solid).heights
        holes = H != ref
        assert np.all(H[~holes] == ref[~holes])
        floor = float(np.min(ref[~holes])) - cfg.rough_hole_depth
        assert np.allclose(H[holes], floor)
        xs = hf.xs()
        assert not holes[:, xs <= cfg.pad_end].any()
        # the lattice (0.3 m, 7-8 vertices a side): a hole is at least a block wide (but
        # the first and the last, which the pad or the field's end may cut)
        inner = _runs(holes[H.shape[0] // 2, xs > cfg.pad_end])[1:-1]
        assert inner.size and np.all(inner >= 7)
        share = holes[:, xs > cfg.pad_end].mean()
        assert 0.15 < share < 0.45, share


@pytest.mark.parametrize(("difficulty", "rise"), [(0.0, 0.02), (1.0, 0.18)])
def test_stairs_step_height(difficulty: float, rise: float) -> None:
    H = make_terrain("stairs", difficulty, 0).heights
    steps = np.diff(H, axis=1)
    assert np.max(np.abs(steps)) == pytest.approx(rise)
    assert np.min(steps) == pytest.approx(-rise)  # there is a flight down
    assert np.all(np.isclose(steps, 0.0) | np.isclose(np.abs(steps), rise))  # vertical risers


@pytest.mark.parametrize(("difficulty", "width"), [(0.0, 0.05), (1.0, 0.45)])
def test_gap_width(difficulty: float, width: float) -> None:
    hf = make_terrain("gaps", difficulty, 9)
    row = _course(hf)[0]
    runs = _runs(row <= -CFG.gap_depth + 1e-9)
    assert runs.size >= 6
    assert np.all(np.abs(runs * RES - width) <= RES)
    land = _runs(row > -1e-9)
    assert np.all(land[:-1] * RES >= 1.0 - RES) and np.all(land[:-1] * RES <= 1.5 + RES)


def test_slopes_max_gradient() -> None:
    H = make_terrain("slopes", 1.0, 0).heights
    assert np.max(np.abs(np.diff(H, axis=1))) / RES == pytest.approx(math.tan(math.radians(36)))
    assert np.min(np.diff(H, axis=1)) / RES == pytest.approx(-math.tan(math.radians(36)))
    assert np.max(np.abs(make_terrain("slopes", 0.0, 0).heights)) == 0.0


def test_stones_without_a_gap_have_no_pit() -> None:
    """Difficulty 0: gap 0, below the grid's resolution: jittered stone tops, ground at 0
    between them, nothing deeper than the jitter."""
    H = _course(make_terrain("stones", 0.0, 2))
    assert np.min(H) >= -CFG.stone_jitter and np.max(H) <= CFG.stone_jitter
    assert np.unique(H).size > 20  # the tops differ stone by stone


@pytest.mark.parametrize(("difficulty", "size", "gap"), [(0.25, 0.425, 0.0625), (1.0, 0.2, 0.25)])
def test_stones_size_and_gap(difficulty: float, size: float, gap: float) -> None:
    hf = make_terrain("stones", difficulty, 2)
    row = _course(hf)[hf.shape[0] // 2]
    stone = _runs(row > -0.1)[:-1]  # the last stone may be cut by the field's edge
    hole = _runs(row < -0.1)
    assert np.median(stone) * RES == pytest.approx(size, abs=RES + 0.02)
    assert np.median(hole) * RES == pytest.approx(gap, abs=RES + 0.02)
    assert hole.min() >= 1
    H = _course(hf)
    assert set(np.unique(H[H < -0.1])) == {-CFG.gap_depth}
    assert np.max(np.abs(H[H > -0.1])) <= CFG.stone_jitter


def test_unknown_name_lists_valid_names() -> None:
    with pytest.raises(ConfigError) as err:
        make_terrain("lava", 0.5, 0)
    message = str(err.value)
    assert "\n" not in message
    assert all(name in message for name in TERRAINS)


@pytest.mark.parametrize(
    ("difficulty", "seed"), [(1.5, 0), (-0.1, 0), (math.nan, 0), (0.5, -1), (0.5, 1.5)]
)
def test_bad_difficulty_or_seed(difficulty: float, seed: int) -> None:
    with pytest.raises(ConfigError):
        make_terrain("rough", difficulty, seed)


def test_bad_config_and_arrays() -> None:
    with pytest.raises(ConfigError):
        TerrainConfig(resolution=0.0)
    with pytest.raises(ConfigError):
        Heightfield(np.zeros(5), 0.1, (0.0, 0.0))
    with pytest.raises(ValueError):  # ConfigError is a ValueError
        from_array(np.full((5, 5), np.nan), 0.1)
    with pytest.raises(ConfigError):
        from_array(np.zeros((5, 5)), -0.1)


def test_smaller_config_changes_the_grid() -> None:
    cfg = TerrainConfig(width=1.0, length=3.0, resolution=0.05)
    hf = make_terrain("stairs", 0.5, 0, cfg)
    assert hf.shape == (21, round((cfg.x_end - cfg.pad_start) / 0.05) + 1)


def test_from_array_places_start_and_pad() -> None:
    rng = np.random.default_rng(0)
    user = 0.3 + np.cumsum(rng.normal(0.0, 0.01, (60, 150)), axis=1)
    hf = from_array(user, 0.02)
    assert hf.origin == pytest.approx((-0.5, -0.59))
    assert hf.height(0.0, 0.0) == 0.0
    pad = hf.heights[np.abs(hf.ys()) <= 0.5][:, np.abs(hf.xs()) <= 0.5]
    assert np.all(pad == 0.0)
    # far from the pad the user's relief is kept, shifted
    far = hf.xs() > 0.75
    shift = user[:, far] - hf.heights[:, far]
    np.testing.assert_allclose(shift, shift[0, 0])


@pytest.mark.parametrize("name", ["slopes", "stairs"])
def test_periodic_courses_vary_with_the_seed(name: str) -> None:
    a, b = make_terrain(name, 0.6, 0).heights, make_terrain(name, 0.6, 1).heights
    assert np.array_equal(a, make_terrain(name, 0.6, 0).heights)
    assert not np.array_equal(a, b)
    # the start offset is bounded: the pad is flat up to pad_end, a feature starts within
    # feature_offset of it
    row = _course(make_terrain(name, 0.6, 3))[0]
    first = int(np.argmax(np.abs(row) > 1e-9)) * RES
    assert 0.0 <= first <= CFG.feature_offset + RES


def test_ground_lookup_equals_the_heightfield():
    t = make_terrain("rough", 0.7, 4, TerrainConfig())
    (x0, x1, y0, y1) = t.extent
    rng = np.random.default_rng(2)
    xs, ys = rng.uniform(x0 - 0.3, x1 + 0.3, 200), rng.uniform(y0 - 0.3, y1 + 0.3, 200)
    got = np.array([t.ground_at(x, y) for x, y in zip(xs.tolist(), ys.tolist(), strict=True)])
    assert np.array_equal(got[:, 0:3], t.normal(xs, ys))
    assert np.array_equal(got[:, 3], t.height(xs, ys))


@pytest.mark.parametrize("name", ["rough", "stones", "stairs"])
def test_compiled_points_path_is_the_numpy_one_bit_for_bit(name: str) -> None:
    """1-D float64 queries (the planners' footholds) take a compiled kernel; 2-D ones and
    Python floats the numpy and pure-Python paths: the same numbers exactly, outside the
    grid (clamped) too."""
    t = make_terrain(name, 0.6, 3)
    x0, x1, y0, y1 = t.extent
    rng = np.random.default_rng(0)
    x, y = rng.uniform(x0 - 0.5, x1 + 0.5, 5000), rng.uniform(y0 - 0.5, y1 + 0.5, 5000)
    fast = t.height(x, y)
    numpy_path = t.height(x[:, None], y[:, None])[:, 0]
    assert np.array_equal(fast, numpy_path)
    assert [t.height(float(a), float(b)) for a, b in zip(x[:200], y[:200], strict=True)] == list(
        numpy_path[:200]
    )
    with pytest.raises(ValueError, match="NaN"):
        t.height(np.array([np.nan]), np.array([0.0]))


def test_height_of_grids_is_the_numpy_path_bit_for_bit() -> None:
    """A 2-D query (the policy's patches) goes through the compiled per-point path: the same
    numbers as numpy's broadcast expression, on and off the grid's vertices."""
    rng = np.random.default_rng(2)
    field = make_terrain("rough", 0.75, rng)
    xmin, xmax, ymin, ymax = field.extent
    for n in range(50):
        x = rng.uniform(xmin - 0.5, xmax + 0.5, (13, 13))
        y = rng.uniform(ymin - 0.5, ymax + 0.5, (13, 13))
        if n % 2:
            x = np.round(x / field.resolution) * field.resolution
        fast = field.height(x, y)
        slow = field.height(x.tolist(), y.tolist())  # lists: numpy's expression
        assert fast.shape == (13, 13) and fast.tobytes() == np.asarray(slow).tobytes()
