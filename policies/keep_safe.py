"""residual_100hz with its last safe foothold kept (planners.residual.ResidualConfig.keep_safe).

bench.why finds late switches behind 19 of residual_100hz's 111 failures on the reference grid
(quadsdk: 9 of 111): a swinging leg's chosen cell flips late in the swing, and on stones the
workspace guard then clamps the new cell into the gap beside it (quadsdk's search skips the
cells the guards would move). With ``keep_safe`` a swinging leg whose new foothold the
checkpoint's hazard test finds unsafe, while the one sent for the same touchdown on the last
call was safe, keeps that one. The policy, its observation and its choice are unchanged.

Run with ``bench.compare --planners policies.keep_safe:ResidualKeepSafe100Hz``; a checkpoint
turns it on with ``"keep_safe": true`` in its manifest's ``deploy``.
"""

from __future__ import annotations

import dataclasses

from planners.residual import ResidualPlanner
from policies.residual import planner_every_plan


class ResidualKeepSafe100Hz(ResidualPlanner):
    """The default checkpoint asked at every planner call (residual_100hz), keep_safe on."""

    name = "residual_keep_safe_100hz"

    def __init__(self) -> None:
        base = planner_every_plan()
        cfg = dataclasses.replace(base.cfg, keep_safe=True)
        super().__init__(base.prior, base.policy, cfg, base.hazard)


__all__ = ["ResidualKeepSafe100Hz"]
