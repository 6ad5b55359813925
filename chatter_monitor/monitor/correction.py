"""The map corrected by measured chatter onsets (no ROS).

Off by default (``observed_correction_width`` = 0).  Every measured chatter
onset is an observed boundary point (:mod:`.observed`): at spindle speed
Omega_o the cut chattered at depth b_o.  When the map's stable band from zero
depth reaches higher there -- its first unstable depth L_o > b_o, so the map
said stable: a model mismatch -- the model overestimates the limit near
Omega_o by the factor s = b_o / L_o.  :func:`corrected_map` lowers the first
unstable depth of every grid speed near Omega_o by that factor:

    L_i -> (1 - w_i) L_i + w_i s L_i,   (= s L_i at full weight)
    w_i = 1                                 for |Omega_i - Omega_o| <= h Omega_o,
          2 - |Omega_i - Omega_o| / (h Omega_o)   up to 2 h Omega_o, then 0,

with ``h`` the width (a fraction of the speed: a lobe's width grows with the
speed), and the two grid speeds around Omega_o always at w = 1 -- so at the
observed point itself the corrected map says chatter (the evaluator takes the
union of both neighbours between grid speeds; at full weight the new depth is
computed as b_o (L_i / L_o), exactly b_o where L_i = L_o).  Several
observations: the lowest depth at each grid speed.

Only ever more conservative: an unstable interval [new L_i, L_i] is added to
the grid speed's intervals, nothing is removed (a clean signal inside a
predicted lobe does not widen the stable region: the model_mismatch flag
reports it, a person decides).  Observations where the map already said
unstable (b_o >= L_o), without a depth, or outside the map's speed range
change nothing.

Units: SI (rad/s, m); the width is a fraction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.core.units import DisplayUnits
from chatter_monitor.monitor.observed import read_points
from chatter_monitor.stability.stability_map import StabilityMap, merge_intervals


@dataclass(frozen=True)
class Observation:
    """A measured chatter onset: spindle speed (rad/s) and depth of cut (m)."""

    speed_rad_s: float
    depth_m: float


@dataclass(frozen=True)
class Applied:
    """What one observation did: the scale s = b_o / L_o (1: nothing), the map's first
    unstable depth L_o there (m, None off the map or without a depth) and why not."""

    observation: Observation
    scale: float
    note: str
    limit_m: float | None = None

    def describe(self, units: DisplayUnits | None = None) -> str:
        """One clause for a person, speeds and depths in ``units`` (default rad/s, mm)."""
        units = units or DisplayUnits("rad_s", "mm")
        o = self.observation
        where = units.speed_text(o.speed_rad_s)
        if self.scale < 1.0:
            return (f"{where}: first unstable depth {units.depth_text(self.limit_m)} -> "
                    f"{units.depth_text(o.depth_m)} (x{self.scale:.2f})")
        if self.limit_m is not None:
            return (f"{where}: {self.note} (first unstable depth "
                    f"{units.depth_text(self.limit_m)})")
        return f"{where}: {self.note}"


def first_unstable_at(smap: StabilityMap, speed_rad_s: float) -> float:
    """The map's first unstable depth at ``speed_rad_s`` (m; ``depth_max`` when it has
    none up to it), between grid speeds the lower of both neighbours'."""
    iv = smap.intervals_at(speed_rad_s)
    return float(iv[:, 0].min()) if iv.size else float(smap.depth_max)


def check_width(width: float) -> float:
    if isinstance(width, bool) or not isinstance(width, (int, float)) or not math.isfinite(width) \
            or not 0.0 <= width <= 0.5:
        raise ConfigError(f"observed_correction_width: must be a fraction in [0, 0.5], "
                          f"got {width!r}")
    return float(width)


def lowered_depths(smap: StabilityMap, observations, width: float) -> tuple[np.ndarray, list[Applied]]:
    """(the corrected first unstable depth per grid speed, m -- the map's own where no
    observation reaches --, one :class:`Applied` per observation); see the module
    docstring.  At full weight the depth is b_o (L_i / L_o), exactly b_o where L_i = L_o."""
    width = check_width(width)
    speeds = np.asarray(smap.speeds, dtype=float)
    first = np.minimum(np.asarray(smap.first_unstable_depth, dtype=float), float(smap.depth_max))
    out = first.copy()
    applied = []
    lo, hi = smap.speed_range
    for obs in observations:
        w_o, b_o = float(obs.speed_rad_s), float(obs.depth_m)
        if not (math.isfinite(w_o) and math.isfinite(b_o)) or b_o <= 0:
            applied.append(Applied(obs, 1.0, "no depth of cut: not applied"))
            continue
        if not lo <= w_o <= hi:
            applied.append(Applied(obs, 1.0, "outside the map's speed range: not applied"))
            continue
        limit = first_unstable_at(smap, w_o)
        if b_o >= limit:
            applied.append(Applied(obs, 1.0, "the map says unstable there: nothing to correct",
                                   limit))
            continue
        d = np.abs(speeds - w_o) / (width * w_o) if width > 0 else np.full(speeds.size, np.inf)
        weight = np.clip(2.0 - d, 0.0, 1.0)
        i, j = smap.neighbours(w_o)
        weight[[i, j]] = 1.0
        lowered = (1.0 - weight) * first + weight * (b_o * (first / limit))
        out = np.minimum(out, lowered)
        s = b_o / limit
        applied.append(Applied(obs, s, "applied", limit))
    return out, applied


def corrected_map(smap: StabilityMap, observations, width: float) -> tuple[StabilityMap, list[Applied]]:
    """The map with the first unstable depth lowered near every observation (a new map;
    ``smap`` is not changed), and what each observation did."""
    first = np.minimum(np.asarray(smap.first_unstable_depth, dtype=float), float(smap.depth_max))
    lowered, applied = lowered_depths(smap, observations, width)
    changed = lowered < first
    if not changed.any():
        return smap, applied
    intervals = []
    for k, iv in enumerate(smap.intervals):
        if changed[k]:
            iv = merge_intervals(np.vstack([iv, [[lowered[k], first[k]]]]))
        intervals.append(iv)
    n = sum(a.scale < 1.0 for a in applied)
    note = (f"corrected by {n} observed chatter onset(s) (observed_correction_width {width:g}): "
            f"first unstable depth lowered at {int(changed.sum())} grid speeds, "
            f"down to x{float(np.min(lowered[changed] / first[changed])):.2f}")
    return replace(smap, intervals=intervals, notes=list(smap.notes) + [note]), applied


def observations_from_file(path: str | Path) -> list[Observation]:
    """The observations of an observed-points CSV (:mod:`.observed`); rows without a
    finite speed and depth are skipped.  A missing file: none.  A file that is not one:
    ConfigError naming it."""
    p = Path(path)
    if not p.exists():
        return []
    try:
        rows = read_points(p)
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"observed_points_file: cannot read {p}: {exc}") from None
    out = []
    for n, row in enumerate(rows, start=2):
        try:
            speed = float(row["spindle_speed_rad_s"])
            depth = float(row["depth_of_cut_m"]) if row.get("depth_of_cut_m") else math.nan
        except (KeyError, TypeError, ValueError):
            raise ConfigError(f"observed_points_file: {p} line {n}: not an observed point "
                              f"(columns spindle_speed_rad_s, depth_of_cut_m): {row!r}") from None
        if math.isfinite(speed) and math.isfinite(depth):
            out.append(Observation(speed, depth))
    return out


__all__ = ["Observation", "Applied", "first_unstable_at", "check_width", "lowered_depths",
           "corrected_map", "observations_from_file"]
