"""Seeded start pose of a trial or a training episode, drawn from the trial seed.

Every trial draws its start heading and lateral offset from its seed, so that no two seeds of
a (family, difficulty) are the same trial (flat ground included), while every planner of a
seed meets the same one. bench.trial and the training environment share this function.
"""

from __future__ import annotations

import hashlib

import numpy as np

START_YAW = 0.1
"""Half-range of the start heading [rad]."""
START_LATERAL = 0.1
"""Half-range of the lateral start offset [m]."""


def stream_rng(seed: int, stream: str) -> np.random.Generator:
    """Generator of one named random stream of trial `seed` (bench.spec.TrialSpec.rng)."""
    digest = hashlib.sha256(stream.encode()).digest()
    return np.random.default_rng([seed, int.from_bytes(digest[:4], "little")])


def start_pose(seed: int) -> tuple[tuple[float, float], float]:
    """((x, y) [m], yaw [rad]): heading U(±START_YAW), lateral offset U(±START_LATERAL)."""
    rng = stream_rng(seed, "start")
    yaw = float(rng.uniform(-START_YAW, START_YAW))
    dy = float(rng.uniform(-START_LATERAL, START_LATERAL))
    return (0.0, dy), yaw


__all__ = ["START_LATERAL", "START_YAW", "start_pose", "stream_rng"]
