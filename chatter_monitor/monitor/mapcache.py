"""Find the stability map to monitor with: load it, or compute and cache it.

The node (and any other tool) asks :func:`load_or_compute` for a map given an
optional map file and an optional cutter configuration:

================  ====================  ==========================================
map file          cutter_config          result
================  ====================  ==========================================
exists, readable  none                  the file's map, as is
exists, readable  given, same hash      the file's map (the cache is current)
exists, readable  given, other hash     recomputed from the config, file replaced
missing/corrupt   given                 computed from the config, file (re)written
                                        (any corruption: bad checksum, NaN, deep
                                        nesting, a gzip bomb, an unexpected error)
missing/corrupt   none                  :class:`MapFileError` naming the file
not set           given                 computed from the config, not cached
not set           none                  :class:`MapFileError`
================  ====================  ==========================================

"Same hash" compares the map's ``config_hash`` with
``config.load(cutter_config).hash()``.  The cache is written atomically (a
temporary file in the same directory, then ``os.replace``), so a reader never
sees half a map and two monitors starting together cannot corrupt it.  A cache
that cannot be written (read-only directory, full disk) is reported through
``log`` and the computed map is still returned.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable

from chatter_monitor.model import config as config_module
from chatter_monitor.core.errors import ConfigError, MapFileError
from chatter_monitor.stability.stability_map import StabilityMap

Progress = Callable[[float, str], None]


def _compute(cfg, progress: Progress | None) -> StabilityMap:
    """The solver (late import: loading a cached map must not import it)."""
    from chatter_monitor.stability.lobes import compute_map
    return compute_map(cfg, progress=progress)


def _say(progress: Progress | None, log: Callable[[str], None] | None,
         fraction: float, text: str) -> None:
    if log is not None:
        log(text)
    elif progress is not None:
        progress(fraction, text)


def save_atomic(stability_map: StabilityMap, path: str | os.PathLike) -> Path:
    """Write ``stability_map`` to ``path`` (gzip if it ends in .gz) atomically."""
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".part" + final.suffix,
                                    dir=final.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        stability_map.save(tmp)        # writes tmp (itself via tmp.tmp + replace)
        os.replace(tmp, final)
    finally:
        for leftover in (tmp, tmp.with_name(tmp.name + ".tmp")):
            try:
                leftover.unlink()
            except FileNotFoundError:
                pass
    return final


def load_or_compute(map_path: str | os.PathLike | None, cutter_config: str | os.PathLike | None,
                    progress: Progress | None = None, *,
                    log: Callable[[str], None] | None = None) -> StabilityMap:
    """The map to monitor with (see the module docstring for the rules).

    ``progress(fraction, text)`` receives the solver's progress while a map is
    computed; ``log(text)`` one-line notes on what was decided (falls back to
    ``progress(0.0, text)`` when not given).  Raises :class:`MapFileError`
    (no usable map and nothing to compute it from) or
    :class:`~chatter_monitor.core.errors.ConfigError` (bad cutter config).
    """
    map_path = Path(map_path) if map_path not in (None, "") else None
    cutter_config = cutter_config if cutter_config not in (None, "") else None

    if cutter_config is None:
        if map_path is None:
            raise MapFileError("no stability map: set stability_map (a map file) "
                               "or cutter_config (to compute one)")
        try:
            return StabilityMap.load(map_path)
        except MapFileError as exc:
            raise MapFileError(f"{exc}; set cutter_config to compute the map") from None

    try:
        cfg = config_module.load(cutter_config)
    except ConfigError as exc:     # (the file's own errors name the file; say which setting)
        raise ConfigError(f"cutter_config: {exc}") from None
    wanted = cfg.hash()
    if map_path is not None:
        try:
            cached = StabilityMap.load(map_path)
        except MapFileError as exc:
            _say(progress, log, 0.0, f"{exc}: computing it from {cutter_config}")
        except Exception as exc:  # noqa: BLE001 - ANY damage to a cache means: recompute it
            _say(progress, log, 0.0, f"{map_path}: unreadable stability map ({type(exc).__name__}): "
                                     f"computing it from {cutter_config}")
        else:
            if cached.config_hash == wanted:
                _say(progress, log, 1.0, f"{map_path}: stability map is current for {cutter_config}")
                return cached
            _say(progress, log, 0.0,
                 f"{map_path}: stability map was computed for another configuration "
                 f"(hash {cached.config_hash[:12] or 'none'}, {cutter_config} has {wanted[:12]}): "
                 f"recomputing")
    else:
        _say(progress, log, 0.0, f"computing the stability map from {cutter_config} (not cached)")

    computed = _compute(cfg, progress)
    if not computed.config_hash:
        computed.config_hash = wanted
    elif computed.config_hash != wanted:
        _say(progress, log, 1.0, f"solver returned a map with config_hash {computed.config_hash[:12]}, "
                                 f"expected {wanted[:12]}: the cache will not be reused")
    if map_path is not None:
        try:
            save_atomic(computed, map_path)
        except OSError as exc:
            _say(progress, log, 1.0, f"{map_path}: cannot cache the stability map "
                                     f"({exc.strerror or exc}); using it uncached")
        else:
            _say(progress, log, 1.0, f"{map_path}: stability map cached")
    return computed


__all__ = ["load_or_compute", "save_atomic"]
