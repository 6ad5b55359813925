"""What part of a stability map a person is shown first, and which pockets are marked.

The picture (``chatter-monitor plot``) and the Rerun map view open on the same
range, chosen by :func:`default_view`:

- depth: 0 to a few times the critical depth (the lowest boundary below the
  threshold, where chatter starts), or to a little above the deepest operating
  point when there are any, whichever is larger; never past the map's depth_max.
  A composite bar's critical depth is a hundredth of the map's full depth, so the
  full range would hide everything interesting under one pixel.
- speed: the spindle's range on the map when the map records one, else the whole
  map (up to 1.25 x the system threshold when that lies on it); with operating points, their speed range widened by half on each side
  (still inside the map), so a bag's cut is not a sliver of the picture.

Units: SI (rad/s, m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.monitor.pockets import Pocket, PocketFinder

#: default depth range: this many critical depths
CRITICAL_DEPTHS_SHOWN = 4.0
#: without a spindle range or points, the speed axis ends this far above the threshold
THRESHOLD_HEADROOM = 1.25
#: headroom above the deepest operating point
POINT_HEADROOM = 1.3


@dataclass(frozen=True)
class MapView:
    """A speed range (rad/s) and a depth range 0..depth_max_m (m) to show."""

    speed_low_rad_s: float
    speed_high_rad_s: float
    depth_max_m: float
    log_depth: bool = False

    def __post_init__(self):
        if not (0 <= self.speed_low_rad_s < self.speed_high_rad_s and math.isfinite(self.speed_high_rad_s)):
            raise ConfigError(f"speed range: must be 0 <= low < high, got {self.speed_low_rad_s:g}-"
                              f"{self.speed_high_rad_s:g} rad/s")
        if not (self.depth_max_m > 0 and math.isfinite(self.depth_max_m)):
            raise ConfigError(f"depth-max: must be a positive depth, got {self.depth_max_m:g} m")

    @property
    def depth_min_m(self) -> float:
        """Lower end of the depth axis: 0, or on a log axis 1/1000 of the top."""
        return self.depth_max_m * 1e-3 if self.log_depth else 0.0


def nice_ceiling(value: float) -> float:
    """The smallest of 1, 1.5, 2, 2.5, 3, 4, 5, 6, 8, 10 x 10^k at or above ``value``."""
    if not (value > 0 and math.isfinite(value)):
        return value
    mag = 10.0 ** math.floor(math.log10(value))
    for m in (1, 1.5, 2, 2.5, 3, 4, 5, 6, 8, 10):
        if m * mag >= value * (1 - 1e-12):
            return m * mag
    return 10 * mag


def default_view(smap, *, speeds_rad_s=None, depths_m=None, depth_max_m: float | None = None,
                 speed_range_rad_s: tuple[float, float] | None = None,
                 log_depth: bool = False) -> MapView:
    """The range a person sees first (see the module docstring); explicit
    ``depth_max_m`` / ``speed_range_rad_s`` win."""
    lo, hi = smap.speed_range
    pts_s = _finite(speeds_rad_s)
    pts_d = _finite(depths_m)
    if speed_range_rad_s is not None:
        s0, s1 = (float(v) for v in speed_range_rad_s)
    elif pts_s.size:
        a, b = float(pts_s.min()), float(pts_s.max())
        pad = 0.5 * max(b - a, 0.2 * b)
        s0, s1 = max(lo, a - pad), min(hi, b + pad)
        if s1 <= s0:
            s0, s1 = lo, hi
    elif smap.spindle_range is not None:
        s0, s1 = max(lo, smap.spindle_range[0]), min(hi, smap.spindle_range[1])
        if s1 <= s0:
            s0, s1 = lo, hi
    else:
        s0, s1 = lo, hi
        th = smap.system_threshold
        if th is not None and math.isfinite(th) and lo < th < hi:
            s1 = min(hi, THRESHOLD_HEADROOM * th)   # a little of the high-speed region
    if depth_max_m is None:
        top = smap.depth_max
        crit = smap.critical_depth
        if log_depth:
            top = smap.depth_max
        else:
            candidates = []
            if crit is not None and crit > 0:
                candidates.append(CRITICAL_DEPTHS_SHOWN * crit)
            if pts_d.size and pts_d.max() > 0:
                candidates.append(POINT_HEADROOM * float(pts_d.max()))
            if candidates:
                top = min(smap.depth_max, nice_ceiling(max(candidates)))
        depth_max_m = top
    return MapView(speed_low_rad_s=s0, speed_high_rad_s=s1, depth_max_m=float(depth_max_m),
                   log_depth=log_depth)


def map_pockets(smap, *, count: int = 3, within: tuple[float, float] | None = None,
                below_threshold_fraction: float = 0.9) -> list[Pocket]:
    """The ``count`` deepest stable pockets of the map (deepest first): runs of grid
    speeds stable above the critical depth, inside ``within`` (rad/s; default the
    spindle's range when the map records one) and below ``below_threshold_fraction``
    of the system threshold.  ``max_stable_depth_m`` is each pocket's peak."""
    speeds = np.asarray(smap.speeds, dtype=float)
    allowed = np.ones(speeds.size, dtype=bool)
    within = within or smap.spindle_range
    if within is not None:
        allowed &= (speeds >= within[0]) & (speeds <= within[1])
    th = smap.system_threshold
    if th is not None and math.isfinite(th):
        allowed &= speeds <= below_threshold_fraction * th
    first = np.asarray(smap.first_unstable_depth, dtype=float)
    finder = PocketFinder(speeds, first, smap.depth_max, allowed, 1.0)
    level = smap.critical_depth if smap.critical_depth else float(np.min(np.minimum(first, smap.depth_max)))
    return finder.best(level * 1.02, count)


def _finite(values) -> np.ndarray:
    if values is None:
        return np.zeros(0)
    arr = np.asarray([np.nan if v is None else v for v in values], dtype=float)
    return arr[np.isfinite(arr)]


__all__ = ["MapView", "boundary_segments", "default_view", "map_pockets", "nice_ceiling", "CRITICAL_DEPTHS_SHOWN"]


def boundary_segments(smap, view: MapView | None = None, jump: float = 0.15) -> np.ndarray:
    """The boundaries of the map's unstable intervals as line segments between neighbouring
    grid speeds, shape (n, 2, 2) of (speed rad/s, depth m) -- what the picture and the Rerun
    view draw as lobe lines, so a line is always the edge of the fill beside it.

    The solver's stored lobe curves are point sets (several branches interleaved, some
    bounding no unstable region), not polylines; drawn in storage order they cross the
    stable band.  Here each interval edge at speed k is joined to the nearest edge at
    speed k + 1 when the two differ by less than ``jump`` of the shown depth range
    (``view``; else of the map's depth_max); an edge at depth_max (the map's top) is no
    boundary.  Only speeds inside the view (plus one each side) are used."""
    speeds = np.asarray(smap.speeds, dtype=float)
    top = float(smap.depth_max)
    span = (view.depth_max_m if view is not None else top)
    lo_k, hi_k = 0, speeds.size - 1
    if view is not None:
        lo_k = max(int(np.searchsorted(speeds, view.speed_low_rad_s)) - 1, 0)
        hi_k = min(int(np.searchsorted(speeds, view.speed_high_rad_s)) + 1, speeds.size - 1)

    def edges(k: int) -> np.ndarray:
        iv = np.asarray(smap.intervals[k], dtype=float).reshape(-1)
        return iv[iv < top * (1 - 1e-9)]

    segments = []
    prev = edges(lo_k)
    for k in range(lo_k, hi_k):
        nxt = edges(k + 1)
        if prev.size and nxt.size:
            j = np.abs(prev[:, None] - nxt[None, :]).argmin(axis=1)
            close = np.abs(prev - nxt[j]) < jump * span
            for e0, e1 in zip(prev[close], nxt[j][close]):
                segments.append(((speeds[k], e0), (speeds[k + 1], e1)))
        prev = nxt
    return np.asarray(segments, dtype=float).reshape(-1, 2, 2)
