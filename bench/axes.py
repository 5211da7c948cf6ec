"""What each terrain family's difficulty axis grades, easy (0) to hard (1), in words.

Built from the configs the trials use (sim.terrain_families.DEFAULT_CONFIG, the flat family's
push train in sim.disturbances), so the tables that print it cannot drift from the terrain.
"""

from __future__ import annotations

from sim.disturbances import FLAT_PUSHES, PushTrain
from sim.terrain_families import DEFAULT_CONFIG, MIXED_FROM, TerrainConfig


def _cm(pair: tuple[float, float]) -> str:
    return f"{100 * pair[0]:g}–{100 * pair[1]:g} cm"


def axes(cfg: TerrainConfig = DEFAULT_CONFIG, push: PushTrain = FLAT_PUSHES) -> dict[str, str]:
    """Family -> what its difficulty grades (0 → 1)."""
    return {
        "flat": (
            f"lateral pushes every {push.period:g} s from {push.first:g} s, "
            f"0–{push.max_impulse:g} N s each ({push.duration:g} s)"
        ),
        "rough": (
            f"noise 0–±{100 * cfg.rough_amplitude[1]:g} cm on "
            f"{100 * cfg.rough_block_size:g} cm blocks with steps of "
            f"{_cm(cfg.rough_block_height)}, "
            f"{100 * cfg.rough_hole_fraction[0]:g}–{100 * cfg.rough_hole_fraction[1]:g} % holes"
        ),
        "slopes": f"ramps of {cfg.slope_deg[0]:g}–{cfg.slope_deg[1]:g}°",
        "stairs": f"risers {_cm(cfg.stair_height)}, treads {_cm(cfg.stair_tread)}",
        "stones": f"stones {_cm(cfg.stone_size)} with gaps of {_cm(cfg.stone_gap)}",
        "gaps": f"trenches {_cm(cfg.trench_width)} wide",
        "mixed": (
            f"{cfg.mixed_segment:g} m segments of {', '.join(MIXED_FROM)} at the same difficulty"
        ),
    }


__all__ = ["axes"]
