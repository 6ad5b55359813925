"""The map(s) a monitor evaluates with: one map, or one per tool of a tool library (no ROS).

:func:`load` finds the maps (loading, or computing and caching, through
:mod:`.mapcache` and :mod:`.tools`); :class:`MapSet` holds them with one
:class:`~chatter_monitor.monitor.evaluator.Evaluator` each, built up front,
so that a tool change is a dictionary lookup (0.2 µs) and never computes.
An unknown tool number leaves the set in an error state (``tool_error``
names the number and the known ones) until a known tool is selected.
"""

from __future__ import annotations

from typing import Callable

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.monitor import mapcache
from chatter_monitor.monitor.tools import Tool, ToolLibrary, is_current, load_library, load_maps

Log = Callable[[str], None]


def load(map_path: str, config_path: str, tools_path: str, *, compute: bool = True,
         progress=None, log: Log | None = None) -> tuple[dict, ToolLibrary | None]:
    """({tool number, or None for the single map: StabilityMap}, library or None).

    ``tools_path`` wins over the single map.  With ``compute=False`` a map that
    is not current is a ConfigError instead of being computed (a reload must
    not stall a running monitor for seconds).  Raises ConfigError / MapFileError.
    """
    log = log or (lambda text: None)
    if tools_path:
        library = load_library(tools_path)
        if not compute:
            stale = [t.label() for t in library.tools.values() if not is_current(t)]
            if stale:
                raise ConfigError(f"tools_file: the maps of {', '.join(stale)} are not current; "
                                  f"compute them first (chatter-monitor lobes --tools "
                                  f"{library.path})")
        return load_maps(library, log=log), library
    if not compute and not is_current(Tool(-1, config_path, map_path)):
        raise ConfigError(f"stability_map: {map_path or '(none)'} is missing or not current for "
                          f"{config_path or 'its configuration'}; compute it first "
                          f"(chatter-monitor lobes)")
    smap = mapcache.load_or_compute(map_path or None, config_path or None, progress=progress,
                                    log=log)
    return {None: smap}, None


class MapSet:
    """Maps with their evaluators and the active tool (``None`` keys the single map)."""

    def __init__(self, maps: dict, library: ToolLibrary | None, make_evaluator: Callable,
                 previous_tool: int | None = None):
        self.maps = maps
        self.library = library
        self.evaluators = {k: make_evaluator(m) for k, m in maps.items()}
        self.tool_error: str | None = None
        self.active_tool = None if library is None else (
            library.default_tool if previous_tool is None else previous_tool)
        self.evaluator = self.evaluators.get(self.active_tool) or next(iter(self.evaluators.values()))
        self.stability_map = self.maps.get(self.active_tool) or next(iter(self.maps.values()))
        if library is not None and self.active_tool is not None:
            self.switch(self.active_tool)        # a tool no longer listed: tool_error

    def rebuild(self, make_evaluator: Callable) -> None:
        """New evaluators (new settings; hysteresis state restarts), same maps and tool."""
        self.evaluators = {k: make_evaluator(m) for k, m in self.maps.items()}
        key = self.active_tool if self.active_tool in self.evaluators else next(iter(self.evaluators))
        self.evaluator = self.evaluators[key]

    def replace(self, key, stability_map, evaluator) -> None:
        """Put ``stability_map`` (e.g. corrected by observed chatter, :mod:`.correction`) and
        its ``evaluator`` in place of ``key``'s; the active evaluator's hysteresis latches
        carry over."""
        old = self.evaluators.get(key)
        if old is not None:
            evaluator.take_latches(old)
        self.maps[key] = stability_map
        self.evaluators[key] = evaluator
        if key == self.active_tool or self.library is None:
            self.evaluator = evaluator
            self.stability_map = stability_map

    def switch(self, number: int) -> None:
        """Make ``number`` the active tool; unknown: ``tool_error`` until a known one comes."""
        evaluator = self.evaluators.get(number)
        self.active_tool = number
        if evaluator is None:
            self.tool_error = (f"tool {number} is not in the tool library {self.library.path} "
                               f"(tools: {', '.join(map(str, sorted(self.evaluators)))})")
            return
        if evaluator is not self.evaluator:
            self.evaluator = evaluator
            self.stability_map = self.maps[number]
            evaluator.reset()
        self.tool_error = None

    def describe(self) -> list[str]:
        """One log line per map."""
        lines = []
        for key, m in self.maps.items():
            lines.append((f"tool {key}: " if key is not None else "") +
                         f"stability map: {m.speeds.size} speeds {m.speed_range[0]:.0f}-"
                         f"{m.speed_range[1]:.0f} rad/s, depth up to {m.depth_max * 1e3:.2f} mm, "
                         f"system threshold " +
                         (f"{m.system_threshold:.0f} rad/s" if m.system_threshold else "none"))
        return lines


__all__ = ["load", "MapSet"]
