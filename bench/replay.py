"""Re-simulate one recorded trial from its CSV row, optionally rendering a video.

    python -m bench.replay DIR TRIAL_ID [--video out.mp4] [--frames-png strip.png]
                           [--fps 30] [--width 640 --height 480]

The spec is rebuilt from the row (its trial_id must match), the metrics configuration from
DIR/manifest.json, and the trial runs in this process exactly as a worker ran it. Prints the
recorded and the replayed outcome (and any non-timing column that differs); exit code 0 when
the outcomes agree, 1 when they differ, 2 on bad input. The video is rendered headless
(MUJOCO_GL=egl unless set) with a camera tracking the base, the terrain shaded by height,
the planned footholds, contacts and forces drawn and the trial's time, planner and outcome
written on the frames (bench.render); ``--frames-png`` writes a strip of frames of the trial's
last seconds as one small PNG.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported

import math  # noqa: E402
import sys  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from bench.executors import TrialTask, execute  # noqa: E402
from bench.manifest import read_manifest, warn_version_mismatches  # noqa: E402
from bench.render import VideoConfig, VideoRecorder  # noqa: E402
from bench.schema import NAMES, TIMING_COLUMNS, read_csv, spec_from_row  # noqa: E402
from bench.stability import MetricsConfig  # noqa: E402
from sim.exceptions import ConfigError, StepbenchError  # noqa: E402


def _same(a: Any, b: Any, tol: float = 0.0) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return a == b or abs(a - b) <= tol * max(1.0, abs(a), abs(b))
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
    # the row's metrics, without re-writing the folder's saved traces
    settings = {**manifest.get("config", {}).get("metrics", {}), "trace_dir": None}
    metrics = MetricsConfig(**settings)
    recorder = VideoRecorder(video) if video is not None else None
    extra = [recorder] if recorder is not None else []
    replayed = execute(TrialTask(0, spec, metrics), extra_observers=extra)
    if recorder is not None:
        recorder.finish(str(replayed["outcome"]))
    return recorded, replayed


def differences(recorded: dict, replayed: dict, tol: float = 0.0) -> list[str]:
    """Non-timing columns whose values differ (typed comparison, NaN equals NaN; two floats
    count as equal within ``tol`` x max(1, |a|, |b|): 0 asks for the same bits)."""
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
        if not _same(a, b, tol):
            out.append(f"{name}: recorded {a!r}, replayed {b!r}")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    from bench.compare import OneLineParser

    p = OneLineParser(prog="python -m bench.replay", description=__doc__.split("\n")[0])
    p.add_argument("directory")
    p.add_argument("trial_id")
    p.add_argument("--video", default=None, help="write an mp4 of the replay here")
    p.add_argument(
        "--frames-png", default=None, help="write a PNG strip of frames of the last seconds here"
    )
    p.add_argument("--frames", type=int, default=6, help="frames in the PNG strip (1-9)")
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    a = p.parse_args(argv)
    video = None
    if a.video or a.frames_png:
        if a.fps <= 0 or a.width <= 0 or a.height <= 0 or not 1 <= a.frames <= 9:
            print("error: --fps, --width and --height must be > 0, --frames 1-9", file=sys.stderr)
            return 2
        video = VideoConfig(
            Path(a.video) if a.video else None,
            a.fps,
            a.width,
            a.height,
            frames_png=Path(a.frames_png) if a.frames_png else None,
            strip_frames=a.frames,
        )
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
    if video is not None and video.path is not None:
        print(f"video: {video.path}")
    if video is not None and video.frames_png is not None:
        print(f"frames: {video.frames_png}")
    return 0 if recorded["outcome"] == replayed["outcome"] else 1


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["VideoConfig", "VideoRecorder", "differences", "main", "replay"]
