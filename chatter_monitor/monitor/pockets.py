"""Stable pockets of a stability map: where a depth of cut can be run, and where best.

A *pocket at depth b* is a maximal run of grid speeds at which b is stable from
zero depth up with the required margin, i.e. ``b <= safe_fraction x`` the lowest
unstable depth there, and which lies inside the allowed speed range (the
spindle's limits, below the threshold warning).  Its *centre* is the speed of
largest margin in it -- the peak of the stability boundary between two lobes
(the middle of the peak's plateau where the bar is stable up to the map's
``depth_max``) -- so a recommendation sits in the middle of the pocket, never on
one of its edges.

Units: speeds rad/s, depths m.  No ROS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Pocket:
    """One stable pocket (rad/s, m).

    speed_low_rad_s, speed_high_rad_s: first and last grid speed of the run;
    centre_speed_rad_s: the speed of largest margin (see the module docstring);
    max_stable_depth_m: the lowest unstable depth at the centre (capped at the
        map's depth_max: the map says nothing deeper);
    safe_depth_m: ``safe_fraction x max_stable_depth_m``, the deepest cut there
        with the required margin.
    """

    speed_low_rad_s: float
    speed_high_rad_s: float
    centre_speed_rad_s: float
    max_stable_depth_m: float
    safe_depth_m: float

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

    def pockets(self, depth_m: float) -> list[Pocket]:
        """Every pocket at ``depth_m`` in speed order (empty if none)."""
        mask = self._safe >= depth_m
        if not mask.any():
            return []
        edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.view(np.int8), [0]])))
        starts, ends = edges[0::2], edges[1::2] - 1          # inclusive runs
        out = []
        for a, b in zip(starts.tolist(), ends.tolist()):
            run = self.capped[a:b + 1]
            peak = float(run.max())
            top = np.flatnonzero(run >= peak * (1.0 - 1e-9))
            # the plateau around the first maximum (contiguous), centred
            k0 = int(top[0])
            k1 = k0
            while k1 + 1 < run.size and run[k1 + 1] >= peak * (1.0 - 1e-9):
                k1 += 1
            centre = 0.5 * (self.speeds[a + k0] + self.speeds[a + k1])
            out.append(Pocket(speed_low_rad_s=float(self.speeds[a]), speed_high_rad_s=float(self.speeds[b]),
                              centre_speed_rad_s=float(centre), max_stable_depth_m=peak,
                              safe_depth_m=self.safe_fraction * peak))
        return out

    def nearest(self, speed_rad_s: float, depth_m: float) -> Pocket | None:
        """The pocket at ``depth_m`` nearest to ``speed_rad_s`` (the one it is in, if any)."""
        found = self.pockets(depth_m)
        if not found:
            return None
        return min(found, key=lambda p: (p.distance_rad_s(speed_rad_s),
                                         abs(p.centre_speed_rad_s - speed_rad_s)))

    def best(self, depth_m: float, count: int = 3) -> list[Pocket]:
        """The ``count`` pockets at ``depth_m`` with the deepest stable cut, deepest first."""
        return sorted(self.pockets(depth_m), key=lambda p: -p.max_stable_depth_m)[:count]


__all__ = ["Pocket", "PocketFinder"]
