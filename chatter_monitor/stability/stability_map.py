"""The stability map: unstable depth-of-cut intervals over spindle speed.

This is the contract between the solver (``lobes``) and everything that uses
its answer (``evaluator``, the ROS node, the bag tools, the loggers).  It is
stored as versioned JSON (optionally gzip-compressed when the file name ends
in ``.gz``): loading never executes code.

Units: speeds rad/s, depths m, chatter frequencies rad/s.
"""

from __future__ import annotations

import gzip
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from chatter_monitor.core.errors import MapFileError
from chatter_monitor.stability import map_integrity

FORMAT = "chatter_monitor.stability_map"
VERSION = 1


@dataclass
class LobeCurve:
    """One boundary curve for plotting: points ordered along the curve.

    ``kind`` is 'lobe' (classical: unstable above) or 'high_speed' (unstable
    below, above the system threshold); ``index`` is the lobe number j of eq. (49).
    """

    kind: str
    index: int
    speeds_rad_s: np.ndarray
    depths_m: np.ndarray
    chatter_frequencies_rad_s: np.ndarray


@dataclass
class StabilityMap:
    """Unstable depth intervals per grid speed, plus the rotor's thresholds.

    ``intervals[i]`` is an array of shape (k, 2) of [lower, upper] depths (m)
    that are unstable at ``speeds[i]``, clipped to [0, depth_max].
    """

    speeds: np.ndarray
    depth_max: float
    intervals: list[np.ndarray]
    critical_speed: float | None = None
    mode_thresholds: list[float | None] = field(default_factory=list)
    system_threshold: float | None = None
    high_speed_region_onset: float | None = None
    critical_depth: float | None = None
    lobes: list[LobeCurve] = field(default_factory=list)
    config: dict[str, Any] = field(default_factory=dict)
    config_hash: str = ""
    solver_version: str = ""
    notes: list[str] = field(default_factory=list)
    #: the machine's spindle speed range (min, max), rad/s, from the configuration's
    #: ``spindle: {min_rpm, max_rpm}``; None when the configuration gives none
    spindle_range: tuple[float, float] | None = None
    #: how the intervals were computed: 'zoa' (zero-order, eq. 31) or 'sd'
    #: (semi-discretisation with Floquet multipliers); '' in maps from before issue 8
    method: str = ""
    #: the method's resolution (steps per tooth period, depth grid, ...), for the record
    resolution: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        if self.spindle_range is None and isinstance(self.config, dict) \
                and isinstance(self.config.get("spindle"), dict):
            sp = self.config["spindle"]
            try:
                self.spindle_range = (float(sp.get("min_rpm", 0.0)) * math.pi / 30.0,
                                      float(sp["max_rpm"]) * math.pi / 30.0)
            except (KeyError, TypeError, ValueError):
                raise MapFileError(f"stability map: bad spindle range in its configuration: {sp!r}") from None
        if self.spindle_range is not None:
            lo, hi = (float(v) for v in self.spindle_range)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
                raise MapFileError(f"stability map: spindle range must be 0 <= min < max rad/s, "
                                   f"got {self.spindle_range!r}")
            self.spindle_range = (lo, hi)
        self.speeds = np.asarray(self.speeds, dtype=float)
        self.intervals = [np.asarray(iv, dtype=float).reshape(-1, 2) for iv in self.intervals]
        if self.speeds.ndim != 1 or self.speeds.size < 2:
            raise MapFileError("stability map: needs at least two grid speeds")
        if not np.all(np.isfinite(self.speeds)) or not all(np.all(np.isfinite(iv)) for iv in self.intervals):
            raise MapFileError("stability map: grid speeds and intervals must be finite")
        if np.any(np.diff(self.speeds) <= 0):
            raise MapFileError("stability map: grid speeds must increase strictly")
        if len(self.intervals) != self.speeds.size:
            raise MapFileError(f"stability map: {len(self.intervals)} interval lists for "
                               f"{self.speeds.size} speeds")
        # first unstable depth at each grid speed (depth_max + inf-like if none)
        first = np.full(self.speeds.size, np.inf)
        for i, iv in enumerate(self.intervals):
            if iv.size:
                first[i] = iv[:, 0].min()
        self._first_unstable = first

    # ------------------------------------------------------------------ queries
    @property
    def speed_range(self) -> tuple[float, float]:
        return float(self.speeds[0]), float(self.speeds[-1])

    @property
    def first_unstable_depth(self) -> np.ndarray:
        """Lowest unstable depth at each grid speed, m (inf where none up to depth_max)."""
        return self._first_unstable

    def neighbours(self, speed: float) -> tuple[int, int]:
        """Indices of the grid speeds at or around ``speed`` (equal if on the grid)."""
        lo, hi = self.speed_range
        if not (lo <= speed <= hi):
            raise ValueError(f"speed {speed} rad/s outside the map range [{lo}, {hi}]")
        j = int(np.searchsorted(self.speeds, speed))
        if j < self.speeds.size and self.speeds[j] == speed:
            return j, j
        return j - 1, j

    def intervals_at(self, speed: float) -> np.ndarray:
        """Unstable depth intervals at ``speed`` (rad/s), shape (k, 2), merged.

        Between grid speeds the union of both neighbours' intervals is used,
        so interpolation never invents stability.
        """
        i, j = self.neighbours(speed)
        iv = self.intervals[i] if i == j else np.vstack([self.intervals[i], self.intervals[j]])
        return merge_intervals(iv)

    def is_stable(self, speed: float, depth: float) -> bool:
        """True if ``depth`` (m) is outside every unstable interval at ``speed``."""
        iv = self.intervals_at(speed)
        return not bool(np.any((iv[:, 0] <= depth) & (depth <= iv[:, 1])))

    # ------------------------------------------------------------------ file I/O
    def to_json_dict(self) -> dict[str, Any]:
        """The file content, ending in its ``content_sha256`` checksum (map_integrity)."""
        d = {
            "format": FORMAT,
            "version": VERSION,
            "solver_version": self.solver_version,
            "config_hash": self.config_hash,
            "config": self.config,
            "speeds_rad_s": self.speeds.tolist(),
            "depth_max_m": self.depth_max,
            "unstable_intervals_m": [iv.tolist() for iv in self.intervals],
            # derived, for plotting and other tools: lowest unstable depth per speed
            # (null where the speed is stable up to depth_max); not read back
            "envelope_m": [None if not np.isfinite(v) else float(v) for v in self._first_unstable],
            "critical_speed_rad_s": self.critical_speed,
            "mode_instability_thresholds_rad_s": list(self.mode_thresholds),
            "instability_threshold_rad_s": self.system_threshold,
            "high_speed_region_onset_rad_s": self.high_speed_region_onset,
            "critical_depth_m": self.critical_depth,
            "spindle_range_rad_s": None if self.spindle_range is None else list(self.spindle_range),
            "lobes": [{"kind": c.kind, "index": c.index,
                       "speeds_rad_s": np.asarray(c.speeds_rad_s).tolist(),
                       "depths_m": np.asarray(c.depths_m).tolist(),
                       "chatter_frequencies_rad_s": np.asarray(c.chatter_frequencies_rad_s).tolist()}
                      for c in self.lobes],
            "notes": list(self.notes),
            "method": self.method,
            "resolution": dict(self.resolution),
        }
        d[map_integrity.CHECKSUM_KEY] = map_integrity.canonical_checksum(d)
        return d

    def save(self, path: str | Path) -> Path:
        """Write the map as JSON (gzip if the name ends with .gz); atomic replace."""
        p = Path(path)
        data = json.dumps(self.to_json_dict(), allow_nan=False).encode()
        if p.suffix == ".gz":
            data = gzip.compress(data, mtime=0)
        tmp = p.with_name(p.name + ".tmp")
        tmp.write_bytes(data)
        tmp.replace(p)
        return p

    @classmethod
    def from_json_dict(cls, d: Any, source: str = "map") -> "StabilityMap":
        """Rebuild a map from its file content; refuses (MapFileError, naming the reason)
        anything but what :meth:`save` wrote: checksum, every number and invariant
        (see :mod:`chatter_monitor.stability.map_integrity`)."""
        map_integrity.check_content(d, source, version=VERSION, fmt=FORMAT)
        try:
            lobes = [LobeCurve(kind=str(c["kind"]), index=int(c["index"]),
                               speeds_rad_s=np.asarray(c["speeds_rad_s"], dtype=float),
                               depths_m=np.asarray(c["depths_m"], dtype=float),
                               chatter_frequencies_rad_s=np.asarray(
                                   c["chatter_frequencies_rad_s"], dtype=float))
                     for c in d.get("lobes", [])]
            depth_max = float(d["depth_max_m"])
            if not (math.isfinite(depth_max) and depth_max > 0):
                raise MapFileError(f"{source}: depth_max_m must be a positive number")
            return cls(
                speeds=np.asarray(d["speeds_rad_s"], dtype=float),
                depth_max=depth_max,
                intervals=[np.asarray(iv, dtype=float).reshape(-1, 2)
                           for iv in d["unstable_intervals_m"]],
                critical_speed=_opt_float(d.get("critical_speed_rad_s")),
                mode_thresholds=[_opt_float(t) for t in d.get("mode_instability_thresholds_rad_s", [])],
                system_threshold=_opt_float(d.get("instability_threshold_rad_s")),
                high_speed_region_onset=_opt_float(d.get("high_speed_region_onset_rad_s")),
                critical_depth=_opt_float(d.get("critical_depth_m")),
                lobes=lobes,
                config=d.get("config", {}),
                config_hash=str(d.get("config_hash", "")),
                solver_version=str(d.get("solver_version", "")),
                notes=[str(n) for n in d.get("notes", [])],
                spindle_range=(None if d.get("spindle_range_rad_s") is None
                               else tuple(float(v) for v in d["spindle_range_rad_s"])),
                method=str(d.get("method", "")),
                resolution=dict(d.get("resolution") or {}),
            )
        except MapFileError:
            raise
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise MapFileError(f"{source}: corrupt stability map ({type(exc).__name__})") from None

    @classmethod
    def load(cls, path: str | Path) -> "StabilityMap":
        """Read a map file; missing, oversized, corrupt, edited or unknown-version files
        raise MapFileError (sizes capped: map_integrity.MAX_FILE_BYTES / MAX_JSON_BYTES)."""
        p = Path(path)
        return cls.from_json_dict(map_integrity.read_json(p), source=str(p))


def _opt_float(v: Any) -> float | None:
    return None if v is None else float(v)


def merge_intervals(iv: np.ndarray) -> np.ndarray:
    """Union of closed intervals (k, 2) as sorted, non-overlapping (m, 2)."""
    iv = np.asarray(iv, dtype=float).reshape(-1, 2)
    if iv.shape[0] <= 1:
        return iv
    iv = iv[np.argsort(iv[:, 0])]
    out = [iv[0].copy()]
    for lo, hi in iv[1:]:
        if lo <= out[-1][1]:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append(np.array([lo, hi]))
    return np.array(out)
