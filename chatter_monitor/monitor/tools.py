"""The tool library: tool number -> cutter configuration and cached stability map.

A cell changes tools; each tool (bar) has its own stability map.  The library
is a YAML file (``config/tools.yaml``)::

    default_tool: 1            # optional: active before the first tool_number message
    tools:
      1:
        name: "composite bar, sigma 0.5"          # optional, for people
        cutter_config: example2_sigma05.yaml      # the bar (optional if the map is given)
        stability_map: ../bags/stability_map.json.gz   # the map, or its cache
      2:
        cutter_config: example2_solid.yaml
        stability_map: ~/.cache/chatter_monitor/maps/example2_solid.json.gz

Tool numbers are integers (MTConnect ``ToolNumber``; 0 is a valid number).
Relative paths are relative to the directory of the library file; ``~`` is
expanded.  Each entry follows the rules of :func:`mapcache.load_or_compute`
(map loaded when current, else computed from ``cutter_config`` and cached).

:func:`load_maps` loads or computes every map of the library (the node does
it at start-up / configure, so a tool change later is a dictionary lookup);
maps that must be computed are computed in parallel, one process per core
(``chatter-monitor lobes --tools``).  No ROS here.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from chatter_monitor.core import yamlio
from chatter_monitor.core.errors import ConfigError, MapFileError
from chatter_monitor.core.text import short

KNOWN_KEYS = {"default_tool", "tools"}
#: tool numbers arrive on an Int32 topic: 0 to its largest value
MAX_TOOL_NUMBER = 2**31 - 1
ENTRY_KEYS = {"name", "cutter_config", "stability_map"}


@dataclass(frozen=True)
class Tool:
    """One entry of the library (paths absolute)."""

    number: int
    cutter_config: str          # "" when the map file alone is used
    stability_map: str          # "" when the map is computed and not cached
    name: str = ""

    def label(self) -> str:
        return f"tool {self.number}" + (f" ({self.name})" if self.name else "")


@dataclass(frozen=True)
class ToolLibrary:
    """The parsed library: tools by number and the default tool (or None)."""

    path: Path
    tools: dict[int, Tool]
    default_tool: int | None = None


def _tool_number(value, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        try:
            if isinstance(value, str) and value.strip().lstrip("+-").isdigit():
                return int(value)
        except ValueError:
            pass
        raise ConfigError(f"{where}: tool numbers are integers, got {short(value)}")
    if not 0 <= value <= MAX_TOOL_NUMBER:
        raise ConfigError(f"{where}: tool numbers are 0 to {MAX_TOOL_NUMBER}, got {short(value)}")
    return int(value)


def _path(value, base: Path, where: str) -> str:
    if value in (None, ""):
        return ""
    if not isinstance(value, str):
        raise ConfigError(f"{where}: expected a file path, got {short(value)}")
    p = Path(os.path.expanduser(value))
    return str(p if p.is_absolute() else (base / p).resolve())


def load_library(path: str | os.PathLike) -> ToolLibrary:
    """Parse and check a tool library; ConfigError naming the file, key and value."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"tools_file {path}: no such file")
    data = yamlio.load_file(path)
    src = str(path)
    if not isinstance(data, dict):
        raise ConfigError(f"{src}: expected a mapping with 'tools', got {type(data).__name__}")
    unknown = sorted(set(map(str, data)) - KNOWN_KEYS)
    if unknown:
        raise ConfigError(f"{src}: {unknown[0]}: unknown key (known: default_tool, tools)")
    raw = data.get("tools")
    if not isinstance(raw, dict) or not raw:
        raise ConfigError(f"{src}: tools: expected a mapping of tool number -> entry, got {short(raw)}")
    base = path.resolve().parent
    tools: dict[int, Tool] = {}
    for key, entry in raw.items():
        number = _tool_number(key, f"{src}: tools.{str(key)[:40]}")
        where = f"{src}: tools.{number}"
        if number in tools:
            raise ConfigError(f"{where}: tool number listed twice")
        if not isinstance(entry, dict):
            raise ConfigError(f"{where}: expected a mapping with cutter_config and/or "
                              f"stability_map, got {short(entry)}")
        bad = sorted(set(map(str, entry)) - ENTRY_KEYS)
        if bad:
            raise ConfigError(f"{where}.{bad[0]}: unknown key (known: {', '.join(sorted(ENTRY_KEYS))})")
        tool = Tool(number=number,
                    cutter_config=_path(entry.get("cutter_config"), base, f"{where}.cutter_config"),
                    stability_map=_path(entry.get("stability_map"), base, f"{where}.stability_map"),
                    name=str(entry.get("name") or ""))
        if not tool.cutter_config and not tool.stability_map:
            raise ConfigError(f"{where}: give cutter_config and/or stability_map")
        if tool.cutter_config and not Path(tool.cutter_config).is_file():
            raise ConfigError(f"{where}.cutter_config: {tool.cutter_config}: no such file")
        tools[number] = tool
    default = data.get("default_tool")
    if default is not None:
        default = _tool_number(default, f"{src}: default_tool")
        if default not in tools:
            raise ConfigError(f"{src}: default_tool: {default} is not in tools "
                              f"({', '.join(map(str, sorted(tools)))})")
    return ToolLibrary(path=path, tools=tools, default_tool=default)


def _load_one(tool: Tool):
    """Worker: the map of one tool (process pool; module-level so it pickles)."""
    from chatter_monitor.monitor import mapcache
    notes: list[str] = []
    smap = mapcache.load_or_compute(tool.stability_map or None, tool.cutter_config or None,
                                    log=notes.append)
    return tool.number, smap, notes


def is_current(tool: Tool) -> bool:
    """True when the tool's map can be loaded without computing (cheap to do in-process)."""
    from chatter_monitor.model import config as config_module
    from chatter_monitor.stability.stability_map import StabilityMap
    if not tool.stability_map or not Path(tool.stability_map).is_file():
        return False
    if not tool.cutter_config:
        return True
    try:
        return StabilityMap.load(tool.stability_map).config_hash == \
            config_module.load(tool.cutter_config).hash()
    except (MapFileError, ConfigError):
        return False


def load_maps(library: ToolLibrary, *, workers: int | None = None,
              log: Callable[[str], None] | None = None) -> dict:
    """The stability map of every tool, by number: loaded when current, else computed
    (in parallel, ``workers`` processes, default one per core) and cached."""
    log = log or (lambda text: None)
    maps = {}
    todo = []
    for number, tool in sorted(library.tools.items()):
        if is_current(tool):
            maps[number] = _load_one(tool)[1]
            log(f"{tool.label()}: {tool.stability_map} is current")
        else:
            todo.append(tool)
    if not todo:
        return maps
    workers = max(1, min(workers or os.cpu_count() or 1, len(todo)))
    log(f"computing {len(todo)} stability map(s) ({', '.join(t.label() for t in todo)}) "
        f"with {workers} process(es)")
    if workers == 1:
        for tool in todo:
            number, smap, notes = _load_one(tool)
            maps[number] = smap
            for note in notes:
                log(f"{tool.label()}: {note}")
        return maps
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(_load_one, tool): tool for tool in todo}
        for done, future in enumerate(as_completed(futures), 1):
            tool = futures[future]
            number, smap, notes = future.result()    # a ChatterMonitorError propagates
            maps[number] = smap
            for note in notes:
                log(f"{tool.label()}: {note}")
            log(f"{tool.label()}: done ({done}/{len(todo)})")
    return maps


__all__ = ["Tool", "ToolLibrary", "load_library", "load_maps", "is_current"]
