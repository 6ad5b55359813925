"""The monitor's services: query an operating point, reload the maps.

``~/query_operating_point`` -- ``rcl_interfaces/srv/SetParametersAtomically``
    No standard service type takes a speed and a depth and returns a verdict
    with its numbers.  A type of our own (``QueryOperatingPoint.srv``) would
    be the right one, but it cannot be built here: the node runs from the
    PyPI ROS wheels, which carry rosidl's generators but not ament_cmake or
    rosidl_default_generators, so no interface package can be compiled.  The
    closest honest standard type: the request is a list of typed, named
    parameters (the operating point), the response one result with a
    success flag and a text.

    request ``parameters``: ``spindle_speed_rad_s`` (double, required),
    ``depth_of_cut_m`` (double, required), ``tool_number`` (integer, optional:
    the active tool), ``speed_override`` (double fraction, optional: 1.0).
    response ``result.successful``: the request could be evaluated;
    ``result.reason``: on success a JSON object with the evaluation's keys
    (``verdict``, ``level``, ``message``, ``spindle_speed_rad_s``,
    ``depth_of_cut_m``, ``limit_depth_m``, ``depth_margin``,
    ``instability_threshold_rad_s``, ``threshold_margin``,
    ``recommended_spindle_speed_rad_s``, ``tool_number``; null where a value
    does not apply), otherwise the one-line reason (naming the parameter).
    The query uses a fresh evaluator (no hysteresis memory) and does not
    touch the live evaluation.  Example::

        ros2 service call /chatter_monitor/query_operating_point \\
          rcl_interfaces/srv/SetParametersAtomically \\
          "{parameters: [{name: spindle_speed_rad_s, value: {type: 3, double_value: 1500.0}},
                         {name: depth_of_cut_m, value: {type: 3, double_value: 0.001}}]}"

``~/reload_map`` -- ``std_srvs/srv/Trigger``
    Reads the maps the parameters name now (``stability_map``/``cutter_config``
    or ``tools_file``, which may have been changed with ``ros2 param set``),
    validates every one of them and only then replaces the old ones; on any
    error the old maps stay and ``success`` is false with the reason.  It
    only loads: a map that would have to be computed is refused (computing
    takes seconds and would stall the monitor), run ``chatter-monitor lobes``
    first.
"""

from __future__ import annotations

import json
import math

from rcl_interfaces.srv import SetParametersAtomically
from rclpy.parameter import parameter_value_to_python
from std_srvs.srv import Trigger

from chatter_monitor.core.errors import ChatterMonitorError
from chatter_monitor.monitor.evaluator import Evaluator
from chatter_monitor.monitor.settings import evaluator_options
from chatter_monitor.ros.input_types import override_fraction

QUERY_KEYS = ("verdict", "level", "message", "spindle_speed_rad_s", "depth_of_cut_m",
              "limit_depth_m", "depth_margin", "instability_threshold_rad_s", "threshold_margin",
              "recommended_spindle_speed_rad_s")


def _json_number(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


class MonitorServices:
    """Creates the two services on ``node`` (a MonitorCore)."""

    def __init__(self, node):
        self.node = node
        self.query = node.create_service(SetParametersAtomically, "~/query_operating_point",
                                         self._on_query)
        self.reload = node.create_service(Trigger, "~/reload_map", self._on_reload)

    def destroy(self) -> None:
        self.node.destroy_service(self.query)
        self.node.destroy_service(self.reload)

    # ------------------------------------------------------------------ query
    def evaluate(self, values: dict) -> dict:
        """The query's answer for ``values`` (name -> python value); ChatterMonitorError."""
        node = self.node
        unknown = sorted(set(values) - {"spindle_speed_rad_s", "depth_of_cut_m", "tool_number",
                                        "speed_override"})
        if unknown:
            raise ChatterMonitorError(f"{unknown[0]}: unknown parameter (known: "
                                      f"spindle_speed_rad_s, depth_of_cut_m, tool_number, "
                                      f"speed_override)")
        numbers = {}
        for key in ("spindle_speed_rad_s", "depth_of_cut_m"):
            if key not in values:
                raise ChatterMonitorError(f"{key}: required")
            v = values[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ChatterMonitorError(f"{key}: expected a number, got {v!r}")
            numbers[key] = float(v)
        override = values.get("speed_override", 1.0)
        if isinstance(override, bool) or not isinstance(override, (int, float)):
            raise ChatterMonitorError(f"speed_override: expected a number, got {override!r}")
        why = override_fraction(float(override))
        if why is not None:
            raise ChatterMonitorError(f"speed_override: {why}")
        tool = values.get("tool_number", node.active_tool)
        if node._library is None:
            if "tool_number" in values:
                raise ChatterMonitorError("tool_number: this monitor has no tool library "
                                          "(tools_file)")
            smap = node.stability_map
        else:
            if isinstance(tool, bool) or not isinstance(tool, int):
                raise ChatterMonitorError(f"tool_number: expected an integer tool number, "
                                          f"got {tool!r}")
            if tool not in node._maps:
                raise ChatterMonitorError(f"tool_number: tool {tool} is not in the tool library "
                                          f"(tools: {', '.join(map(str, sorted(node._maps)))})")
            smap = node._maps[tool]
        ev = node._make_evaluator(smap).evaluate(
            numbers["spindle_speed_rad_s"] * float(override), numbers["depth_of_cut_m"],
            node._stamp_ns())
        answer = {k: _json_number(getattr(ev, k)) for k in QUERY_KEYS}
        answer["tool_number"] = tool if node._library is not None else None
        return answer

    def _on_query(self, request, response):
        try:
            values = {p.name: parameter_value_to_python(p.value) for p in request.parameters}
            answer = self.evaluate(values)
            response.result.successful = True
            response.result.reason = json.dumps(answer, allow_nan=False)
        except ChatterMonitorError as exc:
            response.result.successful = False
            response.result.reason = str(exc)
        except Exception as exc:
            response.result.successful = False
            response.result.reason = f"{type(exc).__name__}: {exc}"
        return response

    # ------------------------------------------------------------------ reload
    def _on_reload(self, request, response):
        node = self.node
        try:
            maps, library = node.load_maps(compute=False)   # everything validated first
            for m in maps.values():
                Evaluator(m, **evaluator_options(node.settings))
            if (library is None) != (node._library is None):
                raise ChatterMonitorError("tools_file: switching between one map and a tool "
                                          "library needs a restart (the tool_number "
                                          "subscription exists only with a library)")
            node._install_maps(maps, library)
            response.success = True
            response.message = (f"reloaded {len(maps)} map(s)" +
                                (f"; tools {', '.join(map(str, sorted(maps)))}, active "
                                 f"{node.active_tool}" if library is not None else ""))
            node._log.info(response.message)
            if node.active:
                node._emit(node._evaluate_now(None), force_diagnostics=True)
        except ChatterMonitorError as exc:
            response.success = False
            response.message = f"reload refused, the old map(s) stay: {exc}"
            node._log.warning(response.message)
        except Exception as exc:
            response.success = False
            response.message = f"reload refused, the old map(s) stay: {type(exc).__name__}: {exc}"
            node._log.warning(response.message)
        return response


__all__ = ["MonitorServices", "QUERY_KEYS"]
