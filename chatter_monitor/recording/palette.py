"""Colours shared by the pictures (:mod:`chatter_monitor.recording.plots`) and the
Rerun view (:mod:`chatter_monitor.recording.rerun_log`), so a verdict or a region
looks the same in both.  RGBA, 0-255."""

from __future__ import annotations

from chatter_monitor.monitor.evaluation import (ABOVE_THRESHOLD, CHATTER, INVALID_INPUT, NEAR_LIMIT,
                                                NEAR_THRESHOLD, STABLE, STALE_INPUT)

VERDICT_COLORS: dict[str, tuple[int, int, int, int]] = {
    STABLE: (40, 170, 60, 255), NEAR_LIMIT: (230, 190, 0, 255), CHATTER: (220, 30, 30, 255),
    NEAR_THRESHOLD: (245, 130, 0, 255), ABOVE_THRESHOLD: (190, 0, 190, 255),
    STALE_INPUT: (140, 140, 140, 255), INVALID_INPUT: (60, 60, 60, 255),
}
UNSTABLE_FILL = (250, 170, 170, 255)     # unstable depth intervals (chatter)
LOBE_LINE = (160, 0, 0, 255)             # classical lobe boundaries
HIGH_SPEED_LINE = (120, 0, 160, 255)     # boundaries of the high-speed region
HIGH_SPEED_FILL = (225, 200, 240, 255)   # speeds at/above the system instability threshold
THRESHOLD_LINE = (200, 90, 0, 255)       # the system instability threshold
SPINDLE_SHADE = (215, 215, 215, 255)     # speeds the spindle cannot run
POCKET_MARK = (0, 110, 200, 255)         # recommended pockets
OBSERVED_MARK = (230, 0, 120, 255)       # measured chatter onsets (observed boundary points)
CORRECTED_FILL = (255, 140, 0, 150)      # unstable only in the map corrected by them (RGBA)
AXIS = (90, 90, 90, 255)
FRAME = (0, 0, 255, 255)                 # the map view's frame in Rerun (found by the browser test)
GRID = (200, 200, 200, 255)              # value gridlines across a Rerun plot frame (lines are not blended)


def rgb01(color) -> tuple[float, ...]:
    """An RGBA 0-255 tuple as matplotlib's 0-1 floats."""
    return tuple(c / 255.0 for c in color)


__all__ = ["VERDICT_COLORS", "UNSTABLE_FILL", "LOBE_LINE", "HIGH_SPEED_LINE", "HIGH_SPEED_FILL",
           "THRESHOLD_LINE", "SPINDLE_SHADE", "POCKET_MARK", "OBSERVED_MARK", "CORRECTED_FILL",
           "AXIS", "FRAME", "GRID", "rgb01"]
