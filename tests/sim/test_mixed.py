"""The mixed terrain family: segments of the other families at one difficulty."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sim.terrain_families import (
    DEFAULT_CONFIG,
    MIXED_FROM,
    TERRAINS,
    make_terrain,
    mixed_segments,
)

CFG = DEFAULT_CONFIG


def test_each_segment_is_its_family_raised_to_the_level_reached() -> None:
    """Rebuild every segment from its family with the generator's draws replayed: the mixed
    field equals it plus the segment's level, and the level carried out of a slope or stair
    segment is where that segment ended."""
    d, seed = 0.5, 4
    segments, heights = mixed_segments(d, np.random.default_rng(seed), CFG)
    assert np.array_equal(heights, make_terrain("mixed", d, seed).heights)
    assert segments[0].x0 == CFG.pad_end and segments[-1].x1 == CFG.x_end
    assert len({s.family for s in segments}) >= 2
    rng = np.random.default_rng(seed)
    xs = make_terrain("flat", 0.0, 0).xs()
    level = 0.0
    for k, seg in enumerate(segments):
        assert MIXED_FROM[int(rng.integers(len(MIXED_FROM)))] == seg.family
        part = TERRAINS[seg.family](
            d, rng, replace(CFG, pad_end=seg.x0, length=CFG.x_end - seg.x0)
        ).heights
        last = k == len(segments) - 1
        cols = (xs >= seg.x0 - 1e-9) & ((xs < seg.x1 - 1e-9) | last)
        assert seg.level == level
        np.testing.assert_array_equal(heights[:, cols], part[:, cols] + level)
        if seg.family in ("slopes", "stairs"):
            level += float(part[part.shape[0] // 2, np.flatnonzero(cols)[-1]])
    assert np.all(heights[:, xs <= CFG.pad_end + 1e-9] == 0.0)


def test_a_slope_or_stair_segment_hands_on_its_height() -> None:
    """Across a boundary after a slope or stair segment the course has no cliff: the next
    segment starts from the height reached (up to one stair rise or one ramp cell)."""
    seen = 0
    for seed in range(40):
        segments, heights = mixed_segments(0.6, np.random.default_rng(seed), CFG)
        xs = make_terrain("flat", 0.0, 0).xs()
        for a, b in zip(segments, segments[1:], strict=False):
            if a.family in ("slopes", "stairs") and b.family in ("slopes", "stairs"):
                i = int(np.searchsorted(xs, b.x0 - 1e-9))
                jump = abs(heights[50, i] - heights[50, i - 1])
                assert jump <= 0.2, (seed, a, b, jump)
                assert b.level != 0.0 or a.level + heights[50, i - 1] == 0.0
                seen += 1
    assert seen >= 5
