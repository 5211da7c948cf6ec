"""Planar support geometry, re-exported from :mod:`sim.geometry` (its one implementation,
shared with the safety guards and the training environment)."""

from __future__ import annotations

from sim.geometry import (
    GRAVITY,
    Point,
    SupportGeometry,
    _area,
    _hull,
    _points,
    _shortest_edge,
    _signed_distance,
    _zmp,
    convex_hull,
    cop,
    polygon_area,
    shortest_edge,
    signed_distance,
    support_geometry,
    support_margin,
    zmp,
)

__all__ = [
    "GRAVITY",
    "Point",
    "SupportGeometry",
    "_area",
    "_hull",
    "_points",
    "_shortest_edge",
    "_signed_distance",
    "_zmp",
    "convex_hull",
    "cop",
    "polygon_area",
    "shortest_edge",
    "signed_distance",
    "support_geometry",
    "support_margin",
    "zmp",
]
