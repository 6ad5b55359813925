"""Stable pockets of a stability map: where a depth of cut can be run, and where best.

A *pocket at depth b* is a maximal run of grid speeds at which b is stable from
zero depth up with the required margin, i.e. ``b <= safe_fraction x`` the lowest
unstable depth there, and which lies inside the allowed speed range (the
spindle's limits, below the threshold warning).

Where in a pocket to cut: a speed with *room to spare* on both axes, scored by
min(speed room, depth room), each saturating at 1:

- speed room: the distance to the pocket's nearer end over the smaller of half
  the pocket's width and ``SPEED_ROOM`` (10 %) of that end's speed -- 0 at an
  end, 1 in the middle of a narrow pocket or 10 % inside a wide one;
- depth room: the depth margin ``1 - b / limit`` over ``depth_room_margin``
  (twice the warning margin plus hysteresis, by default) -- 1 once the margin
  is twice what the warning asks for.

The recommended speed (:attr:`Pocket.centre_speed_rad_s`) is the best-scoring
grid speed, and among equally good ones the one nearest to where the spindle
is: the middle of a narrow pocket between two lobes, a speed safely inside a
wide one -- never on an edge (a lobe's flank or the end of the allowed speed
range), and never a long way off when a nearer speed is as good.

Units: speeds rad/s, depths m.  No ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


#: the speed room is full this far (fraction of the speed) inside a wide pocket's end
SPEED_ROOM = 0.10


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
                 allowed: np.ndarray, safe_fraction: float, depth_room_margin: float | None = None):
        self.speeds = np.asarray(speeds_rad_s, dtype=float)
        self.capped = np.minimum(np.asarray(first_unstable_m, dtype=float), float(depth_max_m))
        self.allowed = np.asarray(allowed, dtype=bool)
        self.safe_fraction = float(safe_fraction)
        self._safe = np.where(self.allowed, self.safe_fraction * self.capped, -1.0)
        #: depth margin at which the depth room is full (default twice 1 - safe_fraction)
        self.depth_room_margin = (depth_room_margin if depth_room_margin is not None
                                  else max(2.0 * (1.0 - self.safe_fraction), 0.2))

    def _runs(self, depth_m: float):
        """(starts, ends) of the runs of grid speeds taking ``depth_m`` (inclusive ends)."""
        mask = self._safe >= depth_m
        if not mask.any():
            return None
        edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.view(np.int8), [0]])))
        return edges[0::2], edges[1::2] - 1

    def _pocket(self, a: int, b: int, depth_m: float, near_rad_s: float | None = None) -> Pocket:
        run = self.capped[a:b + 1]
        sp = self.speeds[a:b + 1]
        half = 0.5 * (sp[-1] - sp[0])
        if half > 0:
            lo_room = (sp - sp[0]) / min(half, SPEED_ROOM * sp[0])
            hi_room = (sp[-1] - sp) / min(half, SPEED_ROOM * sp[-1])
            room = np.minimum(np.minimum(lo_room, hi_room), 1.0)
        else:
            room = np.ones(sp.size)
        margin = 1.0 - depth_m / run if depth_m > 0 else run / run.max()
        depth_room = np.minimum(margin / self.depth_room_margin, 1.0)
        score = np.minimum(room, depth_room)
        if score.max() <= 0:      # one or two grid speeds: no inside; the largest depth margin
            k = int(np.argmax(margin))
        else:
            best = np.flatnonzero(score >= score.max() - 1e-9)
            if near_rad_s is None:
                k = int(best[int(np.argmax(run[best]))])          # the deepest of the best
            else:
                k = int(best[int(np.argmin(np.abs(sp[best] - near_rad_s)))])
        peak = int(np.argmax(run))
        return Pocket(speed_low_rad_s=float(sp[0]), speed_high_rad_s=float(sp[-1]),
                      centre_speed_rad_s=float(sp[k]), max_stable_depth_m=float(run[k]),
                      safe_depth_m=self.safe_fraction * float(run[k]),
                      peak_speed_rad_s=float(sp[peak]), peak_stable_depth_m=float(run[peak]))

    def pockets(self, depth_m: float, near_rad_s: float | None = None) -> list[Pocket]:
        """Every pocket at ``depth_m`` in speed order (empty if none)."""
        runs = self._runs(depth_m)
        if runs is None:
            return []
        return [self._pocket(a, b, depth_m, near_rad_s) for a, b in zip(runs[0].tolist(), runs[1].tolist())]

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
        return self._pocket(int(starts[j]), int(ends[j]), depth_m, speed_rad_s)

    def best(self, depth_m: float, count: int = 3, near_rad_s: float | None = None) -> list[Pocket]:
        """The ``count`` pockets at ``depth_m`` with the deepest stable cut at their centre,
        deepest first."""
        return sorted(self.pockets(depth_m, near_rad_s), key=lambda p: -p.max_stable_depth_m)[:count]


__all__ = ["Pocket", "PocketFinder"]
