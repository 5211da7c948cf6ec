"""Re-simulate one recorded trial from its CSV row, optionally rendering a video.

    python -m bench.replay DIR TRIAL_ID [--video out.mp4] [--fps 30] [--width 640 --height 480]

The spec is rebuilt from the row (its trial_id must match), the metrics configuration from
DIR/manifest.json, and the trial runs in this process exactly as a worker ran it. Prints the
recorded and the replayed outcome (and any non-timing column that differs); exit code 0 when
the outcomes agree, 1 when they differ, 2 on bad input. The video is rendered headless
(MUJOCO_GL=egl unless set) with a camera tracking the base.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported

import math  # noqa: E402
import sys  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from bench.executors import TrialTask, execute  # noqa: E402
from bench.manifest import read_manifest, warn_version_mismatches  # noqa: E402
from bench.schema import NAMES, TIMING_COLUMNS, read_csv, spec_from_row  # noqa: E402
from bench.stability import MetricsConfig  # noqa: E402
from sim.exceptions import ConfigError, StepbenchError  # noqa: E402


@dataclass(frozen=True)
class VideoConfig:
    """Headless rendering of a replay."""

    path: Path
    fps: float = 30.0
    """Frames per simulated second."""
    width: int = 640
    height: int = 480
    distance: float = 1.6
    """Camera distance from the base [m]."""
    elevation: float = -20.0
    """[deg]."""
    azimuth: float = 135.0
    """[deg]."""


class VideoRecorder:
    """Observer that renders the trial through a camera tracking the base into an mp4."""

    def __init__(self, cfg: VideoConfig) -> None:
        self.cfg = cfg
        self.frames = 0

    def start(self, ctx, state) -> None:
        import imageio
        import mujoco

        world = ctx.world
        vis = world.model.vis.global_
        vis.offwidth = max(int(vis.offwidth), self.cfg.width)
        vis.offheight = max(int(vis.offheight), self.cfg.height)
        light = world.model.vis.headlight
        light.ambient[:] = (0.35, 0.35, 0.35)
        light.diffuse[:] = (0.7, 0.7, 0.7)
        self._renderer = mujoco.Renderer(world.model, self.cfg.height, self.cfg.width)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        cam.trackbodyid = world.index.base_body
        cam.distance = self.cfg.distance
        cam.elevation = self.cfg.elevation
        cam.azimuth = self.cfg.azimuth
        self._cam = cam
        self._data = world.data
        self._every = max(1, round(1.0 / (self.cfg.fps * world.dt)))
        self._k = 0
        self.cfg.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = imageio.get_writer(
            str(self.cfg.path), fps=1.0 / (self._every * world.dt), macro_block_size=1
        )

    def on_step(self, ctx, state, cmd, plan, tau) -> None:
        if self._k % self._every == 0:
            self._renderer.update_scene(self._data, camera=self._cam)
            self._writer.append_data(self._renderer.render())
            self.frames += 1
        self._k += 1

    def summary(self, ctx, state) -> dict[str, Any]:
        self._writer.close()
        self._renderer.close()
        return {}


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


def replay(directory: str | Path, trial_id: str, video: VideoConfig | None = None):
    """(recorded row, replayed row) of one trial of a results directory."""
    directory = Path(directory)
    df = read_csv(directory / "trials.csv")
    match = df[df.trial_id == trial_id]
    if match.empty:
        raise ConfigError(f"no trial {trial_id!r} in {directory}/trials.csv ({len(df)} trials)")
    recorded = match.iloc[0].to_dict()
    spec = spec_from_row(recorded)
    manifest = read_manifest(directory) or {}
    metrics = MetricsConfig(**manifest.get("config", {}).get("metrics", {}))
    extra = [VideoRecorder(video)] if video is not None else []
    replayed = execute(TrialTask(0, spec, metrics), extra_observers=extra)
    return recorded, replayed


def differences(recorded: dict, replayed: dict) -> list[str]:
    """Non-timing columns whose values differ (typed comparison, NaN equals NaN)."""
    from bench.schema import validate_row

    clean = validate_row(replayed)
    out = []
    for name in NAMES:
        if name in TIMING_COLUMNS:
            continue
        a, b = recorded[name], clean[name]
        a = None if a is None or a == "" or (isinstance(a, float) and math.isnan(a)) else a
        if a is not None and hasattr(a, "item"):
            a = a.item()
        if a is not None and type(a) is not type(b) and b is not None:
            a = type(b)(a)
        if not _same(a, b):
            out.append(f"{name}: recorded {a!r}, replayed {b!r}")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    from bench.compare import OneLineParser

    p = OneLineParser(prog="python -m bench.replay", description=__doc__.split("\n")[0])
    p.add_argument("directory")
    p.add_argument("trial_id")
    p.add_argument("--video", default=None, help="write an mp4 of the replay here")
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    a = p.parse_args(argv)
    video = None
    if a.video:
        if a.fps <= 0 or a.width <= 0 or a.height <= 0:
            print("error: --fps, --width and --height must be > 0", file=sys.stderr)
            return 2
        video = VideoConfig(Path(a.video), a.fps, a.width, a.height)
    try:
        warn_version_mismatches(Path(a.directory))
        recorded, replayed = replay(a.directory, a.trial_id, video)
    except StepbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"recorded outcome: {recorded['outcome']}")
    print(f"replayed outcome: {replayed['outcome']}")
    for line in differences(recorded, replayed):
        print(f"differs: {line}")
    if video is not None:
        print(f"video: {video.path}")
    return 0 if recorded["outcome"] == replayed["outcome"] else 1


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["VideoConfig", "VideoRecorder", "differences", "main", "replay"]
