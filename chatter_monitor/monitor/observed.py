"""Observed boundary points: measured chatter onsets, kept next to the map (no ROS).

Every chatter onset the monitor measures is a point (spindle speed, depth of
cut, chatter frequency) where the real process was unstable.  A process
engineer corrects the model with them, so they are appended to a small CSV
file next to the stability map -- ``<map stem>.observed.csv`` beside
``<map stem>.json[.gz]`` -- one line per onset, and recorded in the MCAP.

Columns (SI): ``utc`` (ISO 8601), ``spindle_speed_rad_s``, ``depth_of_cut_m``,
``chatter_frequency_hz``, ``indicator_db``, ``model_verdict`` (what the map
said there), ``map_limit_depth_m`` (the map's limit at that speed, empty if
none), ``model_mismatch`` (true when the map said stable).
"""

from __future__ import annotations

import csv
import datetime as _dt
import io
import math
from dataclasses import dataclass
from pathlib import Path

COLUMNS = ("utc", "spindle_speed_rad_s", "depth_of_cut_m", "chatter_frequency_hz",
           "indicator_db", "model_verdict", "map_limit_depth_m", "model_mismatch")


@dataclass(frozen=True)
class ObservedPoint:
    stamp_ns: int
    spindle_speed_rad_s: float
    depth_of_cut_m: float | None
    chatter_frequency_hz: float | None
    indicator_db: float | None
    model_verdict: str
    map_limit_depth_m: float | None
    model_mismatch: bool

    def row(self) -> list[str]:
        utc = _dt.datetime.fromtimestamp(self.stamp_ns / 1e9, tz=_dt.timezone.utc)
        return [utc.isoformat(timespec="milliseconds"), _num(self.spindle_speed_rad_s),
                _num(self.depth_of_cut_m), _num(self.chatter_frequency_hz), _num(self.indicator_db),
                self.model_verdict, _num(self.map_limit_depth_m),
                "true" if self.model_mismatch else "false"]


def _num(v: float | None) -> str:
    return "" if v is None or not math.isfinite(v) else repr(float(v))


def default_path(map_path: str | Path) -> Path:
    """``dir/name.observed.csv`` for a map ``dir/name.json`` or ``dir/name.json.gz``."""
    p = Path(map_path)
    name = p.name
    for suffix in (".json.gz", ".json", ".gz"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    return p.with_name(name + ".observed.csv")


def append_point(path: str | Path, point: ObservedPoint) -> Path:
    """Append one point (writing the header into a new file).  OSError propagates."""
    p = Path(path)
    new = not p.exists() or p.stat().st_size == 0
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    if new:
        w.writerow(COLUMNS)
    w.writerow(point.row())
    with open(p, "a", encoding="utf-8") as f:
        f.write(buf.getvalue())
    return p


def read_points(path: str | Path) -> list[dict[str, str]]:
    """The rows of an observed-points file as dicts (column -> text)."""
    with open(path, encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


__all__ = ["COLUMNS", "ObservedPoint", "default_path", "append_point", "read_points"]
