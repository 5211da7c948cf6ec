"""Headless rendering of a trial that a planner's author can read (bench.replay's video).

The terrain is textured by height (a muted colour ramp, low = dark slate, high = sand) with a
0.5 m checker, so steps, gaps and stones show. Per frame the scene gets, as extra geoms:

- each leg's planned foothold (``plan.footholds``) as a sphere in the leg's colour
  (FL red, FR cyan, RL magenta, RR yellow);
- where the plan carries a residual (the residual planner), the prior's foothold
  (footholds − residual) in a lighter shade of the leg's colour, joined to it by a line;
- each stance foot (``state.foot_contact``) as a small green sphere with its contact force
  (``state.foot_force``, world frame) as a green arrow of ``force_scale`` [m/N].

Text in the top-left corner gives time, planner, trial and terrain; the outcome, known only
once the trial is scored, is drawn on frames held after the last one
(:meth:`VideoRecorder.finish`). Markers are unlit (emission 1) so their colours survive the
lighting and can be found in the pixels.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported

from collections import deque  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

LEG_COLOURS: dict[str, tuple[float, float, float]] = {
    "FL": (1.0, 0.1, 0.1),
    "FR": (0.0, 0.9, 1.0),
    "RL": (1.0, 0.0, 1.0),
    "RR": (1.0, 0.9, 0.0),
}
"""Foothold colour per leg (RGB in [0, 1]), in the plan's leg order FL FR RL RR."""
CONTACT_COLOUR = (0.2, 1.0, 0.2)
PRIOR_LIGHTEN = 0.55
"""Fraction of white mixed into a leg's colour for the prior's foothold."""
_RAMP = np.array(
    [  # height 0 → 1 of the field's range: muted so that the saturated markers stand out
        (0.16, 0.18, 0.26),
        (0.27, 0.36, 0.45),
        (0.42, 0.52, 0.46),
        (0.68, 0.66, 0.52),
        (0.86, 0.80, 0.66),
    ]
)


@dataclass(frozen=True)
class VideoConfig:
    """Headless rendering of a replay: an mp4, a PNG strip of frames, or both."""

    path: Path | None
    """mp4 to write (None: no video)."""
    fps: float = 30.0
    """Frames per simulated second."""
    width: int = 640
    height: int = 480
    distance: float = 2.2
    """Camera distance from the base [m]."""
    elevation: float = -40.0
    """[deg]."""
    azimuth: float = 90.0
    """[deg]: 0 looks along +x (the walking direction), 90 along +y; 90 is from the
    right side, the terrain ahead on the right of the frame."""
    frames_png: Path | None = None
    """PNG strip of `strip_frames` frames to write (None: no strip)."""
    strip_frames: int = 6
    strip_span: float = 2.5
    """The strip's frames are spread evenly over the last `strip_span` s of the trial [s]."""
    strip_width: int = 320
    """Width of one frame in the strip [px]."""
    force_scale: float = 0.003
    """Length of a contact force arrow per newton [m/N]."""
    hold: float = 1.5
    """How long the final frame with the outcome is held in the mp4 [s]."""


def terrain_texture(heights: np.ndarray, resolution: float, cell: float = 0.5) -> np.ndarray:
    """(ny, nx, 3) uint8 colours of a heightfield's vertices: the height ramp, with the
    cells of a `cell` [m] checker alternately 15 % darker. Row 0 is the field's y max (the
    texture's first row lands there on a MuJoCo hfield)."""
    h = np.asarray(heights, dtype=float)[::-1, :]
    span = float(np.ptp(h))
    u = (h - h.min()) / span if span > 1e-9 else np.full(h.shape, 0.6)
    x = u * (len(_RAMP) - 1)
    i = np.minimum(x.astype(int), len(_RAMP) - 2)
    f = (x - i)[..., None]
    rgb = (1.0 - f) * _RAMP[i] + f * _RAMP[i + 1]
    ny, nx = h.shape
    cy = (np.arange(ny)[::-1] * resolution // cell).astype(int)
    cx = (np.arange(nx) * resolution // cell).astype(int)
    odd = (cy[:, None] + cx[None, :]) % 2 == 1
    rgb[odd] *= 0.85
    return np.asarray(np.clip(rgb * 255.0, 0, 255), dtype=np.uint8)


def render_model(world: Any):
    """A copy of the world's MjModel with the terrain textured by height.

    Rebuilt from the same robot and terrain as sim.world.World builds it (textures and
    materials are fixed-size arrays of a compiled model); only visual data differ, so the
    world's MjData renders with it.
    """
    import mujoco

    from sim.mjcf import robot_spec

    spec = robot_spec(world.robot.desc, world.cfg.contact)
    spec.compiler.discardvisual = False  # it would drop the material (visuals are gone)
    world.terrain.add_to_spec(spec, name=world.terrain_geom_name)
    rgb = terrain_texture(world.terrain.heights, world.terrain.resolution)
    ny, nx, _ = rgb.shape
    spec.add_texture(
        name="terrain_height",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        width=nx,
        height=ny,
        nchannel=3,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_FLAT,  # allocates; the data is written below
        rgb1=[1.0, 1.0, 1.0],
    )
    mat = spec.add_material(name="terrain_height", texrepeat=[1.0, 1.0], specular=0.1)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "terrain_height"
    mat.texuniform = False  # stretch the texture over the whole field
    geom = spec.geom(world.terrain_geom_name)
    geom.material = "terrain_height"
    geom.rgba = [1.0, 1.0, 1.0, 1.0]
    model = spec.compile()
    for dim in ("nq", "nv", "nbody", "ngeom"):
        if getattr(model, dim) != getattr(world.model, dim):
            raise RuntimeError(f"render model differs from the world's in {dim}")
    tex = model.texture("terrain_height").id
    adr = int(model.tex_adr[tex])
    model.tex_data[adr : adr + rgb.size] = rgb.ravel()
    return model


def _lighten(rgb: tuple[float, float, float], w: float) -> np.ndarray:
    return (1.0 - w) * np.asarray(rgb) + w


class SceneMarkers:
    """Appends the plan and contact markers to an MjvScene (up to its maxgeom)."""

    def __init__(self, force_scale: float) -> None:
        import mujoco

        self._mj = mujoco
        self.force_scale = force_scale
        self._eye = np.eye(3).ravel()
        self._colours = [np.array([*c, 1.0]) for c in LEG_COLOURS.values()]
        self._priors = [np.array([*_lighten(c, PRIOR_LIGHTEN), 1.0]) for c in LEG_COLOURS.values()]
        self._contact = np.array([*CONTACT_COLOUR, 1.0])

    def _geom(self, scene, gtype, size, pos, rgba):
        if scene.ngeom >= scene.maxgeom:
            return None
        g = scene.geoms[scene.ngeom]
        self._mj.mjv_initGeom(g, gtype, np.asarray(size, float), pos, self._eye, rgba)
        g.emission = 1.0
        scene.ngeom += 1
        return g

    def _connector(self, scene, gtype, width, a, b, rgba) -> None:
        g = self._geom(scene, gtype, np.zeros(3), np.zeros(3), rgba)
        if g is not None:
            self._mj.mjv_connector(g, gtype, width, a, b)

    def add(self, scene, state, plan) -> None:
        """Footholds (and priors) of `plan`, stance contacts and forces of `state`."""
        sphere = self._mj.mjtGeom.mjGEOM_SPHERE
        if plan is not None:
            feet = np.asarray(plan.footholds, dtype=float)
            residual = np.asarray(plan.residual, dtype=float)
            for leg in range(4):
                p = feet[leg]
                if not np.all(np.isfinite(p)):
                    continue
                self._geom(scene, sphere, (0.03, 0, 0), p, self._colours[leg])
                if np.abs(residual[leg]).max() > 1e-6:
                    prior = p - residual[leg]
                    self._geom(scene, sphere, (0.022, 0, 0), prior, self._priors[leg])
                    self._connector(
                        scene, self._mj.mjtGeom.mjGEOM_LINE, 3.0, prior, p, self._priors[leg]
                    )
        pos = np.asarray(state.foot_pos, dtype=float)
        force = np.asarray(state.foot_force, dtype=float)
        for foot in np.flatnonzero(np.asarray(state.foot_contact, dtype=bool)).tolist():
            self._geom(scene, sphere, (0.018, 0, 0), pos[foot], self._contact)
            tip = pos[foot] + self.force_scale * force[foot]
            if np.linalg.norm(tip - pos[foot]) > 0.01:
                self._connector(
                    scene, self._mj.mjtGeom.mjGEOM_ARROW, 0.012, pos[foot], tip, self._contact
                )


def overlay_text(frame: np.ndarray, lines: list[str], banner: str | None = None) -> np.ndarray:
    """`frame` (H, W, 3) uint8 with `lines` on a dark box in its top-left corner and, if
    given, `banner` in large letters on a box across its bottom."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img, "RGBA")
    size = max(11, frame.shape[0] // 30)
    font = _font(ImageFont, size)
    pad, step = 4, size + 3
    if lines:
        w = max(draw.textlength(s, font=font) for s in lines)
        draw.rectangle((0, 0, w + 2 * pad, len(lines) * step + 2 * pad), fill=(0, 0, 0, 160))
        for k, s in enumerate(lines):
            draw.text((pad, pad + k * step), s, font=font, fill=(255, 255, 255))
    if banner:
        big = _font(ImageFont, 2 * size)
        h = frame.shape[0]
        draw.rectangle((0, h - 2 * size - 3 * pad, frame.shape[1], h), fill=(0, 0, 0, 180))
        draw.text((2 * pad, h - 2 * size - 2 * pad), banner, font=big, fill=(255, 90, 60))
    return np.asarray(img)


_FONTS: dict[int, Any] = {}


def _font(image_font: Any, size: int) -> Any:
    if size not in _FONTS:
        try:  # Pillow >= 10.1 ships a scalable default font
            _FONTS[size] = image_font.load_default(size=size)
        except TypeError:  # pragma: no cover - older Pillow: fixed bitmap font
            _FONTS[size] = image_font.load_default()
    return _FONTS[size]


def thumbnail(frame: np.ndarray, width: int) -> np.ndarray:
    """`frame` scaled to `width` px wide (aspect kept)."""
    from PIL import Image

    img = Image.fromarray(frame)
    h = round(width * img.height / img.width)
    return np.asarray(img.resize((width, h), Image.Resampling.LANCZOS))


def write_strip(tiles: list[np.ndarray], path: Path) -> None:
    """`tiles` (equal shapes) in rows of at most three (four: 2 × 2), as a 256-colour PNG
    (about 50 kB for six 320 px frames)."""
    from PIL import Image

    h, w = tiles[0].shape[:2]
    rows = -(-len(tiles) // 3)
    cols = -(-len(tiles) // rows)
    sheet = Image.new("RGB", (cols * w + (cols - 1) * 2, rows * h + (rows - 1) * 2), "white")
    for k, t in enumerate(tiles):
        sheet.paste(Image.fromarray(t), ((k % cols) * (w + 2), (k // cols) * (h + 2)))
    path.parent.mkdir(parents=True, exist_ok=True)
    # an octree palette keeps the saturated marker colours (median cut merges them)
    sheet.quantize(colors=256, method=Image.Quantize.FASTOCTREE).save(path, optimize=True)


class VideoRecorder:
    """Observer that renders the trial through a camera tracking the base (bench.replay).

    Call :meth:`finish` with the trial's outcome once it is scored: it writes the held
    outcome frames and the PNG strip and closes the video.
    """

    def __init__(self, cfg: VideoConfig) -> None:
        self.cfg = cfg
        self.frames = 0

    def start(self, ctx, state) -> None:
        import mujoco

        world = ctx.world
        model = render_model(world)
        vis = model.vis.global_
        vis.offwidth = max(int(vis.offwidth), self.cfg.width)
        vis.offheight = max(int(vis.offheight), self.cfg.height)
        light = model.vis.headlight
        light.ambient[:] = (0.4, 0.4, 0.4)
        light.diffuse[:] = (0.65, 0.65, 0.65)
        self._renderer = mujoco.Renderer(model, self.cfg.height, self.cfg.width)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        cam.trackbodyid = world.index.base_body
        cam.distance = self.cfg.distance
        cam.elevation = self.cfg.elevation
        cam.azimuth = self.cfg.azimuth
        self._cam = cam
        self._data = world.data
        self._markers = SceneMarkers(self.cfg.force_scale)
        self._every = max(1, round(1.0 / (self.cfg.fps * world.dt)))
        self._frame_dt = self._every * world.dt
        self._k = 0
        spec = ctx.spec
        self._head = [
            f"{spec.planner} on {spec.terrain} d={spec.difficulty:g} seed {spec.seed}",
            f"trial {spec.trial_id}",
        ]
        keep = max(1, round(self.cfg.strip_span / self._frame_dt)) + 1
        self._recent: deque[tuple[float, np.ndarray]] = deque(maxlen=keep)
        self._writer = None
        if self.cfg.path is not None:
            import imageio

            self.cfg.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = imageio.get_writer(
                str(self.cfg.path), fps=1.0 / self._frame_dt, macro_block_size=1
            )

    def _lines(self, t: float) -> list[str]:
        return [f"t = {t:5.2f} s", *self._head]

    def on_step(self, ctx, state, cmd, plan, tau) -> None:
        if self._k % self._every == 0:
            r = self._renderer
            r.update_scene(self._data, camera=self._cam)
            self._markers.add(r.scene, state, plan)
            frame = r.render()
            t = float(state.t)
            self._recent.append((t, frame))
            if self._writer is not None:
                self._writer.append_data(overlay_text(frame, self._lines(t)))
            self.frames += 1
        self._k += 1

    def summary(self, ctx, state) -> dict[str, Any]:
        return {}

    def finish(self, outcome: str) -> None:
        """Hold the last frame with `outcome` for `hold` s, write the strip, close."""
        try:
            if not self._recent:
                return
            t, frame = self._recent[-1]
            last = overlay_text(frame, self._lines(t), banner=f"outcome: {outcome}")
            if self._writer is not None:
                for _ in range(max(1, round(self.cfg.hold / self._frame_dt))):
                    self._writer.append_data(last)
            if self.cfg.frames_png is not None:
                self._write_strip(outcome)
        finally:
            if self._writer is not None:
                self._writer.close()
            self._renderer.close()

    def _write_strip(self, outcome: str) -> None:
        assert self.cfg.frames_png is not None
        recent = list(self._recent)
        n = min(self.cfg.strip_frames, len(recent))
        picks = np.unique(np.linspace(0, len(recent) - 1, n).round().astype(int))
        tiles = []
        for k in picks:
            t, frame = recent[k]
            banner = f"outcome: {outcome}" if k == len(recent) - 1 else None
            small = thumbnail(frame, self.cfg.strip_width)
            tiles.append(overlay_text(small, self._lines(t), banner=banner))
        write_strip(tiles, self.cfg.frames_png)


__all__ = [
    "LEG_COLOURS",
    "SceneMarkers",
    "VideoConfig",
    "VideoRecorder",
    "overlay_text",
    "render_model",
    "terrain_texture",
    "thumbnail",
    "write_strip",
]
