"""Integrity of a stability-map file: bounded reading, checksum, every number checked.

A map that is believed while damaged turns chatter into green lights, so a map
file is refused (:class:`MapFileError` naming the reason) unless

* it is a regular file of at most :data:`MAX_FILE_BYTES`, and a gzip stream
  decompresses to at most :data:`MAX_JSON_BYTES` (checked while decompressing:
  a 5 GB gzip bomb fails after reading 64 MiB, in well under a second);
* the JSON parses (deep nesting, 5000-digit integers: a named error, not a RecursionError);
* its ``content_sha256`` equals the SHA-256 of the canonical JSON of the rest
  of the content (written by :meth:`StabilityMap.save`), so an edited or
  bit-flipped file is refused even where every number is still plausible;
* every number is finite and of the right sign, grid speeds increase strictly,
  intervals are ``0 <= lower <= upper <= depth_max``, sorted and disjoint, the
  thresholds are finite and positive or explicitly ``null``, and the
  ``config_hash`` is the hash of the embedded ``config`` (when one is embedded).
"""

from __future__ import annotations

import hashlib
import json
import math
import zlib
from pathlib import Path
from typing import Any

from chatter_monitor.core.errors import MapFileError
from chatter_monitor.core.yamlio import read_bytes

#: Largest map file read from disk, bytes (a 2000-speed map is 0.2 MB gzip, 0.5 MB JSON).
MAX_FILE_BYTES = 64 << 20
#: Largest decompressed JSON, bytes.
MAX_JSON_BYTES = 64 << 20
#: The key that carries the checksum.
CHECKSUM_KEY = "content_sha256"


def canonical_checksum(d: dict[str, Any]) -> str:
    """SHA-256 hex of the canonical JSON (sorted keys, no spaces) of ``d`` without its checksum."""
    body = {k: v for k, v in d.items() if k != CHECKSUM_KEY}
    blob = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(blob.encode()).hexdigest()


def read_json(path: str | Path) -> Any:
    """The parsed JSON of a (possibly gzip) map file, with size and nesting bounded."""
    p = Path(path)
    raw = read_bytes(p, what="a stability map file", limit=MAX_FILE_BYTES, error=MapFileError,
                     missing="no such stability map file")
    if raw[:2] == b"\x1f\x8b":
        raw = _gunzip(raw, p)
    elif len(raw) > MAX_JSON_BYTES:
        raise MapFileError(f"{p}: more than {MAX_JSON_BYTES >> 20} MiB of JSON")
    return parse_json(raw, str(p))


def _gunzip(raw: bytes, p: Path) -> bytes:
    d = zlib.decompressobj(wbits=31)
    try:
        out = d.decompress(raw, MAX_JSON_BYTES + 1)
    except zlib.error as exc:
        raise MapFileError(f"{p}: corrupt stability map file (gzip: {exc})") from None
    if len(out) > MAX_JSON_BYTES or d.unconsumed_tail:
        raise MapFileError(f"{p}: corrupt stability map file (decompresses to more than "
                           f"{MAX_JSON_BYTES >> 20} MiB)")
    if not d.eof:
        raise MapFileError(f"{p}: corrupt stability map file (truncated gzip stream)")
    return out


def parse_json(raw: bytes | str, source: str) -> Any:
    """Parse map JSON; any failure (bad UTF-8, syntax, nesting, huge integers) is a MapFileError."""
    try:
        text = raw.decode("utf-8") if isinstance(raw, (bytes, bytearray)) else raw
    except UnicodeDecodeError:
        raise MapFileError(f"{source}: corrupt stability map file (not UTF-8 text)") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise MapFileError(f"{source}: corrupt stability map file ({exc.msg} at line {exc.lineno} "
                           f"column {exc.colno})") from None
    except (ValueError, RecursionError, MemoryError) as exc:
        raise MapFileError(f"{source}: corrupt stability map file ({type(exc).__name__})") from None


# ----------------------------------------------------------------------------- content checks


class _Bad(Exception):
    pass


def _num(v: Any, what: str, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _Bad(f"{what} must be a number, got a {type(v).__name__}")
    try:
        f = float(v)
    except OverflowError:
        raise _Bad(f"{what} is out of range") from None
    if not math.isfinite(f):
        raise _Bad(f"{what} must be finite, got {f}")
    if positive and not f > 0:
        raise _Bad(f"{what} must be > 0, got {f:g}")
    if nonneg and not f >= 0:
        raise _Bad(f"{what} must be >= 0, got {f:g}")
    return f


def _list(v: Any, what: str) -> list:
    if not isinstance(v, list):
        raise _Bad(f"{what} must be a list, got a {type(v).__name__}")
    return v


def _opt_positive(d: dict, key: str, *, required: bool = True) -> None:
    if key not in d:
        if required:
            raise _Bad(f"{key} missing (null when absent)")
        return
    if d[key] is not None:
        _num(d[key], key, positive=True)


def check_content(d: Any, source: str, *, version: int, fmt: str) -> None:
    """Refuse a map dictionary that is not exactly what :meth:`StabilityMap.save` writes."""
    if not isinstance(d, dict) or d.get("format") != fmt:
        raise MapFileError(f"{source}: not a chatter_monitor stability map")
    if d.get("version") != version:
        v = d.get("version")
        shown = repr(v) if isinstance(v, (int, float, type(None))) and not isinstance(v, bool) \
            and abs(v or 0) < 1e9 else "of another kind"
        raise MapFileError(f"{source}: unsupported map version {shown} (this build reads version {version})")
    stored = d.get(CHECKSUM_KEY)
    if stored is None:
        raise MapFileError(f"{source}: refused: no integrity checksum ({CHECKSUM_KEY}); "
                           f"recompute the map (a configuration given recomputes it)")
    try:
        actual = canonical_checksum(d)
    except (ValueError, TypeError, RecursionError):
        actual = ""
    if not isinstance(stored, str) or stored != actual:
        raise MapFileError(f"{source}: corrupt stability map (checksum mismatch: the content was "
                           f"edited or damaged after it was written)")
    try:
        _check_numbers(d)
    except _Bad as exc:
        raise MapFileError(f"{source}: corrupt stability map ({exc})") from None


def _check_numbers(d: dict) -> None:
    for key in ("speeds_rad_s", "depth_max_m", "unstable_intervals_m"):
        if key not in d:
            raise _Bad(f"{key} missing")
    speeds = [_num(v, f"speeds_rad_s[{i}]", positive=True)
              for i, v in enumerate(_list(d["speeds_rad_s"], "speeds_rad_s"))]
    if len(speeds) < 2:
        raise _Bad("needs at least two grid speeds")
    for i in range(1, len(speeds)):
        if not speeds[i] > speeds[i - 1]:
            raise _Bad(f"grid speeds must increase strictly (speeds_rad_s[{i}])")
    depth_max = _num(d["depth_max_m"], "depth_max_m", positive=True)
    intervals = _list(d["unstable_intervals_m"], "unstable_intervals_m")
    if len(intervals) != len(speeds):
        raise _Bad(f"{len(intervals)} interval lists for {len(speeds)} speeds")
    for i, ivs in enumerate(intervals):
        prev_hi = -1.0
        for j, iv in enumerate(_list(ivs, f"unstable_intervals_m[{i}]")):
            where = f"unstable_intervals_m[{i}][{j}]"
            if not isinstance(iv, list) or len(iv) != 2:
                raise _Bad(f"{where} must be [lower, upper]")
            lo = _num(iv[0], where, nonneg=True)
            hi = _num(iv[1], where, nonneg=True)
            if not lo <= hi:
                raise _Bad(f"{where} is inverted (lower {lo:g} > upper {hi:g} m)")
            if hi > depth_max:
                raise _Bad(f"{where} ends at {hi:g} m, beyond depth_max_m {depth_max:g}")
            if lo < prev_hi:
                raise _Bad(f"{where} overlaps or is out of order")
            prev_hi = hi
    for key in ("critical_speed_rad_s", "instability_threshold_rad_s",
                "high_speed_region_onset_rad_s", "critical_depth_m"):
        _opt_positive(d, key, required=key == "instability_threshold_rad_s")
    for i, t in enumerate(_list(d.get("mode_instability_thresholds_rad_s", []),
                                "mode_instability_thresholds_rad_s")):
        if t is not None:
            _num(t, f"mode_instability_thresholds_rad_s[{i}]", positive=True)
    for i, c in enumerate(_list(d.get("lobes", []), "lobes")):
        if not isinstance(c, dict) or c.get("kind") not in ("lobe", "high_speed"):
            raise _Bad(f"lobes[{i}] must have kind lobe or high_speed")
        if isinstance(c.get("index"), bool) or not isinstance(c.get("index"), int):
            raise _Bad(f"lobes[{i}].index must be an integer")
        sizes = set()
        for k in ("speeds_rad_s", "depths_m", "chatter_frequencies_rad_s"):
            values = _list(c.get(k), f"lobes[{i}].{k}")
            sizes.add(len(values))
            for v in values:
                _num(v, f"lobes[{i}].{k}", nonneg=True)
        if len(sizes) != 1:
            raise _Bad(f"lobes[{i}]: speeds, depths and frequencies differ in length")
    config = d.get("config", {})
    if not isinstance(config, dict):
        raise _Bad("config must be a mapping")
    chash = d.get("config_hash", "")
    if not isinstance(chash, str) or len(chash) > 128:
        raise _Bad("config_hash must be a short string")
    if config:
        from chatter_monitor.model.config import config_hash
        if config_hash(config) != chash:
            raise _Bad("config_hash is not the hash of the embedded config")
    for k in ("solver_version", "method"):
        if not isinstance(d.get(k, ""), str):
            raise _Bad(f"{k} must be a string")
    if d.get("method", "") not in ("", "zoa", "sd"):
        raise _Bad("method must be zoa or sd")
    if not isinstance(d.get("resolution") or {}, dict):
        raise _Bad("resolution must be a mapping")
    sr = d.get("spindle_range_rad_s")
    if sr is not None:
        if not isinstance(sr, list) or len(sr) != 2:
            raise _Bad("spindle_range_rad_s must be [min, max]")
        lo, hi = (_num(v, "spindle_range_rad_s", nonneg=True) for v in sr)
        if not lo < hi:
            raise _Bad("spindle_range_rad_s must have min < max")
    if not all(isinstance(n, str) for n in _list(d.get("notes", []), "notes")):
        raise _Bad("notes must be strings")
