"""bench.render without a GL context: the height texture and the scene markers."""

from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from bench.render import LEG_COLOURS, SceneMarkers, terrain_texture


def test_terrain_texture_rows_run_from_y_max_and_colour_follows_height():
    h = np.zeros((20, 30))
    h[0:5, :] = -0.3  # a gap at y min
    tex = terrain_texture(h, 0.04, cell=0.5)
    assert tex.shape == (20, 30, 3) and tex.dtype == np.uint8
    rgb = tex.astype(int)
    low, high = rgb[-1, 0], rgb[0, 0]  # texture row -1 is heightfield row 0 (y min)
    assert low.sum() < high.sum() - 150  # the gap is much darker than the top
    flat = terrain_texture(np.zeros((30, 30)), 0.04, cell=0.5).astype(int)
    assert flat[0, 0].sum() != flat[0, 15].sum()  # checker cells 0.5 m apart differ


def _scene(maxgeom: int = 100) -> mujoco.MjvScene:
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    return mujoco.MjvScene(model, maxgeom=maxgeom)


def _state(contact) -> SimpleNamespace:
    return SimpleNamespace(
        foot_pos=np.array([[0.2, 0.1, 0.0], [0.2, -0.1, 0], [-0.2, 0.1, 0], [-0.2, -0.1, 0]]),
        foot_contact=np.asarray(contact, dtype=bool),
        foot_force=np.tile([0.0, 0.0, 40.0], (4, 1)),
    )


def test_markers_footholds_priors_contacts_and_forces():
    feet = np.array([[0.5, 0.1, 0.0], [0.5, -0.1, 0], [0.1, 0.1, 0], [0.1, -0.1, 0]])
    residual = np.zeros((4, 3))
    residual[0] = (0.05, 0.0, 0.0)
    plan = SimpleNamespace(footholds=feet, residual=residual)
    scene = _scene()
    SceneMarkers(force_scale=0.003).add(scene, _state([1, 0, 0, 1]), plan)
    geoms = [scene.geoms[i] for i in range(scene.ngeom)]
    types = [int(g.type) for g in geoms]
    sphere, line, arrow = (
        int(mujoco.mjtGeom.mjGEOM_SPHERE),
        int(mujoco.mjtGeom.mjGEOM_LINE),
        int(mujoco.mjtGeom.mjGEOM_ARROW),
    )
    # 4 footholds + 1 prior + 2 contacts; 1 prior line; 2 force arrows
    assert types.count(sphere) == 7 and types.count(line) == 1 and types.count(arrow) == 2
    fl = next(g for g in geoms if np.allclose(g.pos, feet[0]))
    assert np.allclose(fl.rgba[:3], LEG_COLOURS["FL"])
    prior = next(g for g in geoms if np.allclose(g.pos, feet[0] - residual[0]))
    assert np.all(prior.rgba[:3] >= np.asarray(LEG_COLOURS["FL"]))  # lighter shade
    assert not np.allclose(prior.rgba[:3], LEG_COLOURS["FL"])
    arrows = [g for g in geoms if int(g.type) == arrow]
    assert arrows[0].size[2] == pytest.approx(0.003 * 40.0, rel=1e-3)  # 3 mm/N


def test_markers_respect_maxgeom_and_skip_nonfinite_footholds():
    feet = np.full((4, 3), np.nan)
    feet[1] = (0.5, -0.1, 0.0)
    plan = SimpleNamespace(footholds=feet, residual=np.zeros((4, 3)))
    scene = _scene()
    SceneMarkers(0.003).add(scene, _state([0, 0, 0, 0]), plan)
    assert scene.ngeom == 1
    small = _scene(maxgeom=3)
    SceneMarkers(0.003).add(
        small,
        _state([1, 1, 1, 1]),
        SimpleNamespace(footholds=np.zeros((4, 3)), residual=np.zeros((4, 3))),
    )
    assert small.ngeom == 3
