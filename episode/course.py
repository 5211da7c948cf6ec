"""The commanded course of a velocity-mode trial, and the robot's progress along it.

A velocity command (vx, vy body frame, yaw rate) defines a reference motion in the world: from
the start pose, once the stand phase is over, the reference point moves at the commanded
planar speed in the direction the commanded velocity has in the reference heading, and the
reference heading turns at the commanded yaw rate. For vy = yaw_rate = 0 that is the straight
line ahead of the robot's start heading; with a yaw rate it is an arc.

`CommandCourse` keeps that reference as a polyline (a vertex every `vertex_spacing` metres)
and measures the robot against it:

- along_m: arc length of the robot's nearest point on the reference line [m]. The line is
  extended backwards from the start, so a robot that walks backwards gets a negative value.
- cross_m: signed distance from the line (> 0 on the left of the commanded motion) [m].
- expected_m: the commanded distance so far (arc length of the reference) [m].
- heading error: measured yaw minus the reference heading, wrapped to (-pi, pi] [rad].

Path trials use controllers.path.PathFollower instead (its arc length and cross-track error
along the reference path); `episode.Episode` ends both on the same rules and `bench.trial`
scores both alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim import native as sim_native

_CAPACITY = 256
"""Vertices the polyline's arrays hold before they grow (doubling)."""


def wrap_angle(a: float) -> float:
    """`a` wrapped to (-pi, pi] [rad]."""
    return math.atan2(math.sin(a), math.cos(a))


@dataclass(frozen=True)
class CourseConfig:
    vertex_spacing: float = 0.05
    """Arc length between two vertices of the reference polyline [m]."""
    search_back: int = 20
    """Vertices behind the last nearest one that the nearest-point search looks at."""
    search_ahead: int = 60
    """Vertices ahead of the last nearest one that the search looks at (3 m at 5 cm)."""


class CommandCourse:
    """Reference motion of a constant velocity command, and the robot's place along it."""

    def __init__(
        self,
        start_xy: np.ndarray,
        start_yaw: float,
        vx: float,
        vy: float,
        yaw_rate: float,
        start_time: float,
        cfg: CourseConfig = CourseConfig(),
    ) -> None:
        self.cfg = cfg
        self.speed = math.hypot(vx, vy)
        self._dir = math.atan2(vy, vx) if self.speed > 0 else 0.0
        self.yaw_rate = float(yaw_rate)
        self.start_yaw = float(start_yaw)
        self.start_time = float(start_time)
        self._x, self._y = float(start_xy[0]), float(start_xy[1])
        self._yaw = float(start_yaw)
        # The polyline's vertices, their arc lengths and the lengths of the segments between
        # them (math.hypot's, measured once), the first `_n` entries of each array.
        self._px, self._py = np.empty(_CAPACITY), np.empty(_CAPACITY)
        self._cum, self._seg = np.empty(_CAPACITY), np.empty(_CAPACITY)
        self._px[0], self._py[0], self._cum[0] = self._x, self._y, 0.0
        self._n = 1
        module = sim_native.module()
        self._native = None if module is None else module.Course()
        self._arc = 0.0
        self._since_vertex = 0.0
        self._nearest = 0
        self.expected_m = 0.0
        self.along_m = 0.0
        self.cross_m = 0.0

    @property
    def reference_yaw(self) -> float:
        return self._yaw

    def advance(self, t: float, dt: float) -> None:
        """Move the reference by one step of `dt` [s] at time `t` [s] (still during the stand)."""
        if t < self.start_time:
            return
        heading = self._yaw + self._dir
        step = self.speed * dt
        self._x += step * math.cos(heading)
        self._y += step * math.sin(heading)
        self._yaw += self.yaw_rate * dt
        self._arc += step
        self._since_vertex += step
        self.expected_m = self._arc
        if self._since_vertex >= self.cfg.vertex_spacing:
            self._add_vertex()
            self._since_vertex = 0.0

    def _add_vertex(self) -> None:
        """Append the reference point as a vertex (and the segment to it)."""
        n = self._n
        if n == self._px.size:
            self._px, self._py, self._cum, self._seg = (
                np.concatenate([a, np.empty(a.size)])
                for a in (self._px, self._py, self._cum, self._seg)
            )
        self._px[n], self._py[n], self._cum[n] = self._x, self._y, self._arc
        ax, ay = float(self._px[n - 1]), float(self._py[n - 1])
        self._seg[n - 1] = math.hypot(self._x - ax, self._y - ay)
        self._n = n + 1

    def measure(self, x: float, y: float) -> tuple[float, float]:
        """Update and return (along_m, cross_m) of the robot at (x, y) (in one compiled call,
        sim.native's `Course.measure`, bit for bit the loop below, when it is built)."""
        cfg = self.cfg
        if self._native is not None:
            self.along_m, self.cross_m, self._nearest = self._native.measure(
                x, y, self._px, self._py, self._cum, self._seg, self._n, self._x, self._y,
                self._arc, self._nearest, cfg.search_back, cfg.search_ahead, self.start_yaw,
                self._dir,
            )  # fmt: skip
            return self.along_m, self.cross_m
        n = self._n
        pts = list(zip(self._px[:n].tolist(), self._py[:n].tolist(), strict=True))
        cum = self._cum[:n].tolist()
        if len(pts) == 1 or (pts[-1] != (self._x, self._y)):
            pts = [*pts, (self._x, self._y)]
            cum = [*cum, self._arc]
        if len(pts) < 2 or cum[-1] <= 1e-12:
            # No motion commanded yet: the line ahead of the start heading.
            h = self.start_yaw + self._dir
            dx, dy = x - pts[0][0], y - pts[0][1]
            self.along_m = dx * math.cos(h) + dy * math.sin(h)
            self.cross_m = -dx * math.sin(h) + dy * math.cos(h)
            return self.along_m, self.cross_m
        lo = max(0, self._nearest - self.cfg.search_back)
        best = (math.inf, 0.0, 0.0, lo)
        last = len(pts) - 2
        for i in range(lo, min(last, self._nearest + self.cfg.search_ahead) + 1):
            ax, ay = pts[i]
            bx, by = pts[i + 1]
            ex, ey = bx - ax, by - ay
            seg = math.hypot(ex, ey)
            if seg < 1e-12:
                continue
            s = ((x - ax) * ex + (y - ay) * ey) / seg
            # The first segment extends backwards, the last one forwards.
            if i > 0:
                s = max(s, 0.0)
            if i < last:
                s = min(s, seg)
            px, py = ax + s * ex / seg, ay + s * ey / seg
            d = math.hypot(x - px, y - py)
            if d < best[0]:
                side = ex * (y - ay) - ey * (x - ax)
                best = (d, cum[i] + s, math.copysign(d, side) if d > 0 else 0.0, i)
        _, self.along_m, self.cross_m, self._nearest = best
        return self.along_m, self.cross_m

    def heading_error(self, yaw: float) -> float:
        """Measured yaw minus the reference heading, wrapped [rad]."""
        return wrap_angle(yaw - self._yaw)


__all__ = ["CommandCourse", "CourseConfig", "wrap_angle"]
