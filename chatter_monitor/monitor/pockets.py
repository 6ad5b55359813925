"""Stable pockets of a stability map: where a depth of cut can be run, and where best.

A *pocket at depth b* is a maximal run of grid speeds at which b is stable from
zero depth up with the required margin, i.e. ``b <= safe_fraction x`` the lowest
unstable depth there, and which lies inside the allowed speed range (the
spindle's limits, below the threshold warning).  Its *centre* is the grid speed
with the most room on both axes: the largest of min(depth margin there, speed
margin to the pocket's nearer end), where the depth margin is ``1 - b / limit``
and the speed margin is the distance to the nearer end over half the pocket's
width (1 in the middle, 0 at an end).  So a recommendation sits inside the
pocket, near the peak of the boundary between two lobes, never on an edge --
neither a lobe's flank nor the end of the allowed speed range.

Units: speeds rad/s, depths m.  No ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Pocket:
    """One stable pocket (rad/s, m).

    speed_low_rad_s, speed_high_rad_s: first and last grid speed of the run;
    centre_speed_rad_s: the recommended speed (see the module docstring);
    max_stable_depth_m: the lowest unstable depth at the centre (capped at the
        map's depth_max: the map says nothing deeper);
    safe_depth_m: ``safe_fraction x max_stable_depth_m``, the deepest cut there
        with the required margin;
    peak_speed_rad_s, peak_stable_depth_m: where in the pocket the stable depth is
        largest, and that depth.
    """

    speed_low_rad_s: float
    speed_high_rad_s: float
    centre_speed_rad_s: float
    max_stable_depth_m: float
    safe_depth_m: float
    peak_speed_rad_s: float = math.nan
    peak_stable_depth_m: float = math.nan

    def distance_rad_s(self, speed_rad_s: float) -> float:
        """0 inside the pocket, else the distance to its nearer end."""
        return max(0.0, self.speed_low_rad_s - speed_rad_s, speed_rad_s - self.speed_high_rad_s)

    def mrr_gain(self, speed_rad_s: float, depth_m: float) -> float | None:
        """Material-removal-rate ratio of cutting ``safe_depth_m`` at the centre over
        cutting ``depth_m`` at ``speed_rad_s``, at the same feed per tooth and radial
        width (MRR is proportional to depth x spindle speed); None at zero depth/speed."""
        if not (depth_m > 0 and speed_rad_s > 0):
            return None
        return (self.safe_depth_m * self.centre_speed_rad_s) / (depth_m * speed_rad_s)


class PocketFinder:
    """Pockets of one map for a given allowed speed range and margin (vectorised).

    ``first_unstable_m``: lowest unstable depth per grid speed (inf where none),
    ``allowed``: boolean mask of grid speeds that may be recommended.
    """

    def __init__(self, speeds_rad_s: np.ndarray, first_unstable_m: np.ndarray, depth_max_m: float,
                 allowed: np.ndarray, safe_fraction: float):
        self.speeds = np.asarray(speeds_rad_s, dtype=float)
        self.capped = np.minimum(np.asarray(first_unstable_m, dtype=float), float(depth_max_m))
        self.allowed = np.asarray(allowed, dtype=bool)
        self.safe_fraction = float(safe_fraction)
        self._safe = np.where(self.allowed, self.safe_fraction * self.capped, -1.0)

    def _runs(self, depth_m: float):
        """(starts, ends) of the runs of grid speeds taking ``depth_m`` (inclusive ends)."""
        mask = self._safe >= depth_m
        if not mask.any():
            return None
        edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.view(np.int8), [0]])))
        return edges[0::2], edges[1::2] - 1

    def _pocket(self, a: int, b: int, depth_m: float) -> Pocket:
        run = self.capped[a:b + 1]
        sp = self.speeds[a:b + 1]
        half = 0.5 * (sp[-1] - sp[0])
        room = np.minimum(sp - sp[0], sp[-1] - sp) / half if half > 0 else np.ones(sp.size)
        depth_room = 1.0 - depth_m / run if depth_m > 0 else run / run.max()
        score = np.minimum(room, depth_room)
        # a pocket of one or two grid speeds has no inside: its largest depth margin
        k = int(np.argmax(score)) if score.max() > 0 else int(np.argmax(depth_room))
        peak = int(np.argmax(run))
        return Pocket(speed_low_rad_s=float(sp[0]), speed_high_rad_s=float(sp[-1]),
                      centre_speed_rad_s=float(sp[k]), max_stable_depth_m=float(run[k]),
                      safe_depth_m=self.safe_fraction * float(run[k]),
                      peak_speed_rad_s=float(sp[peak]), peak_stable_depth_m=float(run[peak]))

    def pockets(self, depth_m: float) -> list[Pocket]:
        """Every pocket at ``depth_m`` in speed order (empty if none)."""
        runs = self._runs(depth_m)
        if runs is None:
            return []
        return [self._pocket(a, b, depth_m) for a, b in zip(runs[0].tolist(), runs[1].tolist())]

    def nearest(self, speed_rad_s: float, depth_m: float) -> Pocket | None:
        """The pocket at ``depth_m`` nearest to ``speed_rad_s`` (the one it is in, if any;
        the lower one of two equally near).  Scores only that pocket: a few microseconds
        on a 2000-speed map, for the evaluator's every update."""
        runs = self._runs(depth_m)
        if runs is None:
            return None
        starts, ends = runs
        dist = np.maximum(0.0, np.maximum(self.speeds[starts] - speed_rad_s, speed_rad_s - self.speeds[ends]))
        j = int(np.argmin(dist))
        return self._pocket(int(starts[j]), int(ends[j]), depth_m)

    def best(self, depth_m: float, count: int = 3) -> list[Pocket]:
        """The ``count`` pockets at ``depth_m`` with the deepest stable cut at their centre,
        deepest first."""
        return sorted(self.pockets(depth_m), key=lambda p: -p.max_stable_depth_m)[:count]


__all__ = ["Pocket", "PocketFinder"]
