"""Reference paths of seed 000 and a pure-pursuit follower that turns them into commands.

Every path starts at the origin heading +x. square: 5 m side, counter-clockwise;
circle: radius 4 m, 48 points; figure8: two circles of radius 3 m whose centres are 6 m
apart, 96 points (first loop counter-clockwise, second clockwise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.exceptions import ConfigError
from sim.state import Command


def square(side: float = 5.0, per_side: int = 25) -> np.ndarray:
    corners = np.array([[0, 0], [side, 0], [side, side], [0, side], [0, 0]], dtype=float)
    pts = [
        corners[i] + (corners[i + 1] - corners[i]) * s
        for i in range(4)
        for s in np.linspace(0, 1, per_side, endpoint=False)
    ]
    return np.vstack([*pts, corners[-1]])


def circle(radius: float = 4.0, n: int = 48) -> np.ndarray:
    th = np.linspace(0, 2 * np.pi, n + 1)
    return np.column_stack([radius * np.sin(th), radius * (1 - np.cos(th))])


def figure8(radius: float = 3.0, separation: float = 6.0, n: int = 96) -> np.ndarray:
    """Loops around (0, +separation/2) then (0, -separation/2); they touch at the origin
    when separation = 2 radius (the seed's 3 m / 6 m)."""
    th = np.linspace(0, 2 * np.pi, n // 2 + 1)
    off = separation / 2 - radius
    up = np.column_stack([radius * np.sin(th), off + radius * (1 - np.cos(th))])
    down = np.column_stack([radius * np.sin(th), -off - radius * (1 - np.cos(th))])
    return np.vstack([up, down[1:]])


PATHS = {"square": square, "circle": circle, "figure8": figure8}


def make_path(name: str) -> np.ndarray:
    """Waypoints (n, 2) of a named path [m]."""
    try:
        return PATHS[name]()
    except KeyError:
        raise ConfigError(f"unknown path {name!r}; valid paths: {', '.join(PATHS)}") from None


@dataclass(frozen=True)
class FollowerConfig:
    """Pure-pursuit parameters."""

    speed: float = 0.25
    """Forward speed along the path [m/s]."""
    lookahead: float = 0.5
    """Pure-pursuit lookahead distance [m]."""
    max_yaw_rate: float = 1.0
    """Yaw-rate command limit [rad/s]."""
    window: int = 8
    """Segments searched ahead of the last closest point (keeps figure-8 crossings apart)."""
    done_radius: float = 0.3
    """Distance to the final waypoint that counts as completion [m]."""


class PathFollower:
    """Turns a polyline into Commands; tracks progress and cross-track error."""

    def __init__(self, points: np.ndarray, cfg: FollowerConfig = FollowerConfig()) -> None:
        self.cfg = cfg
        self.points = np.asarray(points, dtype=float)
        seg = np.diff(self.points, axis=0)
        self._seg = seg
        self._len = np.linalg.norm(seg, axis=1)
        self._cum = np.concatenate([[0.0], np.cumsum(self._len)])
        self.length = float(self._cum[-1])
        self._i = 0
        self.cross_track = 0.0
        self.progress_m = 0.0

    def _project(self, xy: np.ndarray) -> tuple[int, float, float]:
        lo = self._i
        hi = min(len(self._seg), lo + self.cfg.window)
        a = self.points[lo:hi]
        d = self._seg[lo:hi]
        L2 = np.maximum(self._len[lo:hi] ** 2, 1e-12)
        s = np.clip(np.einsum("ij,ij->i", xy - a, d) / L2, 0.0, 1.0)
        proj = a + s[:, None] * d
        dist = np.linalg.norm(xy - proj, axis=1)
        j = int(np.argmin(dist))
        return lo + j, float(s[j]), float(dist[j])

    def _point_at(self, arc: float) -> np.ndarray:
        arc = min(arc, self.length)
        i = int(np.clip(np.searchsorted(self._cum, arc) - 1, 0, len(self._seg) - 1))
        s = (arc - self._cum[i]) / max(self._len[i], 1e-12)
        return self.points[i] + s * self._seg[i]

    @property
    def done(self) -> bool:
        return self.progress_m >= self.length - self.cfg.done_radius

    @property
    def progress(self) -> float:
        """Fraction of the path done."""
        return self.progress_m / self.length

    def command(self, xy: np.ndarray, yaw: float) -> Command:
        """Command for a robot at planar position `xy` [m] with heading `yaw` [rad]."""
        i, s, dist = self._project(xy)
        self._i = i
        self.cross_track = dist
        self.progress_m = max(self.progress_m, float(self._cum[i] + s * self._len[i]))
        if self.done:
            return Command()
        goal = self._point_at(self.progress_m + self.cfg.lookahead)
        d = goal - xy
        alpha = float(np.arctan2(d[1], d[0]) - yaw)
        alpha = (alpha + np.pi) % (2 * np.pi) - np.pi
        curvature = 2.0 * np.sin(alpha) / max(float(np.hypot(*d)), 1e-3)
        v = self.cfg.speed * max(0.0, float(np.cos(alpha)))
        w = float(
            np.clip(self.cfg.speed * curvature, -self.cfg.max_yaw_rate, self.cfg.max_yaw_rate)
        )
        return Command(vx=v, yaw_rate=w)
