"""What the monitor publishes and records, as plain data (no ROS).

One fan-out for the live node (:mod:`chatter_monitor.ros.monitor_node`
publishes and records the list) and ``evaluate-bag``
(:mod:`chatter_monitor.bags.offline` records it), so both write the same
topics, types, messages and QoS profiles.

- :data:`TOPICS`: the one topic table -- role, name (relative as the node
  declares it), ROS type and :class:`Qos` (why each profile: the node's
  module docstring).
- :class:`Outputs`: turns an :class:`~chatter_monitor.monitor.evaluation.Evaluation`
  (and the recording-health status) into :class:`Output` tuples
  ``(topic, type_name, message)``; messages are dicts in the layout of the ROS
  message (``mcap_ros2`` and :mod:`chatter_monitor.recording.schemas` encode
  them, :mod:`chatter_monitor.ros.publish` copies them into rclpy messages).

Diagnostic key-value formatting rule (one rule for every number):
``repr(float(x))`` for finite numbers (shortest text that reads back to the
same float, e.g. ``'0.002'``, ``'1e-05'``), ``'nan'``/``'inf'``/``'-inf'`` for
non-finite ones, and ``'none'`` for a field that does not apply (``None`` in
the Evaluation).  The ``verdict`` value is the verdict string itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

from chatter_monitor.core.qos import Qos
from chatter_monitor.monitor.evaluation import ERROR, STALE_INPUT, WARN, Evaluation, stability_margin

FLOAT64 = "std_msgs/msg/Float64"
STRING = "std_msgs/msg/String"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"

#: name of the status that carries the verdict
STATUS_NAME = "chatter_monitor: cutting stability"
#: name of the status that carries the recorders' health
RECORDING_STATUS_NAME = "chatter_monitor: recording"
NODE_NAME = "chatter_monitor"

#: Key-value keys of the stability status, in publication order (Evaluation field names).
DIAGNOSTIC_KEYS = (
    "verdict",
    "spindle_speed_rad_s",
    "depth_of_cut_m",
    "limit_depth_m",
    "depth_margin",
    "instability_threshold_rad_s",
    "threshold_margin",
    "recommended_spindle_speed_rad_s",
)


@dataclass(frozen=True)
class Topic:
    role: str          # key in Outputs.names
    name: str          # as the node declares it (relative, remappable)
    type_name: str
    qos: Qos


INPUT_QOS = Qos(depth=1000)
TOPICS: tuple[Topic, ...] = (
    Topic("spindle_speed", "spindle_speed", FLOAT64, INPUT_QOS),
    Topic("depth_of_cut", "depth_of_cut", FLOAT64, INPUT_QOS),
    Topic("diagnostics", "/diagnostics", DIAGNOSTIC_ARRAY, Qos(depth=100)),
    Topic("warning", "~/warning", STRING, Qos(durability="transient_local")),
    Topic("stability_margin", "~/stability_margin", FLOAT64, Qos()),
    # on change only (a speed a machine interface reads as state): the newest kept for a
    # late subscriber; the status carries it on every evaluation
    Topic("recommended_spindle_speed", "~/recommended_spindle_speed", FLOAT64,
          Qos(depth=1, durability="transient_local")),
    # the live node's stability status of EVERY evaluation (/diagnostics carries it at
    # diagnostics_period_s and on every change of level or verdict)
    Topic("status", "~/status", DIAGNOSTIC_ARRAY, Qos(depth=100)),
)
BY_ROLE: dict[str, Topic] = {t.role: t for t in TOPICS}
INPUT_ROLES = ("spindle_speed", "depth_of_cut")
OUTPUT_ROLES = tuple(t.role for t in TOPICS if t.role not in INPUT_ROLES)


def resolve(name: str, node_fqn: str = "/" + NODE_NAME) -> str:
    """Fully qualified topic name of ``name`` for a node ``node_fqn`` without remaps
    (``~/x`` -> ``<node>/x``, ``x`` -> ``<namespace>/x``)."""
    if name.startswith("~/"):
        return node_fqn.rstrip("/") + name[1:]
    if name.startswith("/"):
        return name
    namespace = node_fqn.rsplit("/", 1)[0]
    return f"{namespace}/{name}"


class Output(NamedTuple):
    topic: str         # fully qualified
    type_name: str
    message: dict


# --------------------------------------------------------------------------- messages
def format_value(value: Any) -> str:
    """The one formatting rule for diagnostic values (see the module docstring)."""
    if value is None:
        return "none"
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return "true" if value else "false"
    x = float(value)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(x)


def parse_value(text: str) -> float | None:
    """Inverse of :func:`format_value` for numbers: 'none' -> None, else float."""
    return None if text == "none" else float(text)


def time_msg(stamp_ns: int) -> dict:
    """``builtin_interfaces/Time`` from integer nanoseconds (floor division, so negative works)."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return {"sec": sec, "nanosec": nanosec}


def float64(value: float) -> dict:
    """``std_msgs/msg/Float64`` as a dict."""
    return {"data": float(value)}


def string(text: str) -> dict:
    """``std_msgs/msg/String`` as a dict."""
    return {"data": str(text)}


def status_array(*, level: int, name: str, message: str, hardware_id: str,
                 values: list[tuple[str, str]] | dict[str, str], stamp_ns: int,
                 frame_id: str = "") -> dict:
    """``diagnostic_msgs/msg/DiagnosticArray`` with one status.  ``level`` is an int
    0..3 (the wire type is ``byte``; an rclpy message needs ``bytes([level])``)."""
    items = values.items() if isinstance(values, dict) else values
    return {"header": {"stamp": time_msg(stamp_ns), "frame_id": frame_id},
            "status": [{"level": int(level), "name": name, "message": message,
                        "hardware_id": hardware_id,
                        "values": [{"key": k, "value": v} for k, v in items]}]}


#: SI keys that get a display-unit twin (``spindle_speed_rpm`` beside ``spindle_speed_rad_s``)
_DISPLAY_TWINS = (("spindle_speed_rad_s", "speed"), ("depth_of_cut_m", "depth"), ("limit_depth_m", "depth"),
                  ("instability_threshold_rad_s", "speed"), ("recommended_spindle_speed_rad_s", "speed"))


def display_values(evaluation: Evaluation, units) -> list[tuple[str, str]]:
    """Key-values in the display units (``units``: a DisplayUnits), unit in the key name,
    for each SI key whose display unit differs (none for rad/s and m)."""
    out = []
    for key, kind in _DISPLAY_TWINS:
        stem = key.rsplit("_rad_s", 1)[0] if kind == "speed" else key.rsplit("_m", 1)[0]
        unit = units.speed_unit if kind == "speed" else units.depth_unit
        if unit in ("rad_s", "m"):
            continue
        value = getattr(evaluation, key)
        if value is not None:
            value = units.speed(value) if kind == "speed" else units.depth(value)
        out.append((f"{stem}_{unit}", format_value(value)))
    return out


def display_keys(units) -> tuple[str, ...]:
    """The keys :func:`display_values` adds for ``units``, in order."""
    probe = Evaluation(verdict="stable", level=0, message="", spindle_speed_rad_s=None, depth_of_cut_m=None,
                       limit_depth_m=None, depth_margin=None, instability_threshold_rad_s=None,
                       threshold_margin=None, recommended_spindle_speed_rad_s=None)
    return tuple(k for k, _ in display_values(probe, units))


def diagnostic_array(evaluation: Evaluation, *, name: str = STATUS_NAME, hardware_id: str,
                     stamp_ns: int | None = None, frame_id: str = "",
                     extra_values: list[tuple[str, str]] | None = None, units=None) -> dict:
    """The stability status of ``evaluation``, exactly as the node publishes it.

    ``stamp_ns`` is the header stamp (default: ``evaluation.stamp_ns``); the
    values follow :data:`DIAGNOSTIC_KEYS` and :func:`format_value`, then
    ``extra_values`` (the live node's context: active tool, input pairing,
    speed override).
    """
    values = [(key, format_value(getattr(evaluation, key))) for key in DIAGNOSTIC_KEYS]
    if units is not None:           # the same numbers in the display units (issue 10)
        values += display_values(evaluation, units)
    if extra_values:
        values += list(extra_values)
    return status_array(
        level=evaluation.level, name=name, message=evaluation.message, hardware_id=hardware_id,
        values=values, stamp_ns=evaluation.stamp_ns if stamp_ns is None else stamp_ns,
        frame_id=frame_id)


# --------------------------------------------------------------------------- fan-out
@dataclass
class Step:
    """What one evaluation produces: messages in publication order, the warning text
    (a change of verdict into WARN or ERROR) and whether the verdict changed."""

    messages: list[Output]
    warning: str | None
    changed: bool


class Outputs:
    """The monitor's outputs for one evaluation stream.

    ``names`` maps a role of :data:`TOPICS` to its fully qualified topic name
    (the node passes its publishers' resolved names; default: :func:`resolve`
    for a node ``/chatter_monitor``).  Keeps the last verdict, so a warning is
    produced once per change of verdict, starting from stale (the node starts
    stale, waiting for input).
    """

    def __init__(self, hardware_id: str = "cutter_bar", names: dict[str, str] | None = None, *,
                 stability_name: str = STATUS_NAME, recording_name: str = RECORDING_STATUS_NAME,
                 units=None):
        self.hardware_id = hardware_id
        #: display units (a DisplayUnits) of the extra unit-named diagnostic keys; None: SI only
        self.units = units
        self.names = {t.role: (names or {}).get(t.role) or resolve(t.name) for t in TOPICS}
        self.stability_name = stability_name      # status names (the node: <fqn>: <task>)
        self.recording_name = recording_name
        self.last_verdict = STALE_INPUT
        self._last_recommended: str | None = None    # repr: NaN equals NaN

    def qos_profiles(self) -> dict[str, Qos]:
        """Topic -> QoS to store as ``offered_qos_profiles`` (what a replay offers)."""
        return {self.names[t.role]: t.qos for t in TOPICS}

    def input(self, role: str, value: float) -> Output:
        """An input as received (in its topic's unit)."""
        return Output(self.names[role], FLOAT64, float64(value))

    def stability_status(self, ev: Evaluation, stamp_ns: int | None = None,
                         extra_values: list[tuple[str, str]] | None = None) -> Output:
        return Output(self.names["diagnostics"], DIAGNOSTIC_ARRAY,
                      diagnostic_array(ev, name=self.stability_name, hardware_id=self.hardware_id,
                                       stamp_ns=stamp_ns, extra_values=extra_values, units=self.units))

    def evaluation(self, ev: Evaluation,
                   extra_values: list[tuple[str, str]] | None = None) -> Step:
        """The stability status, ``~/stability_margin``, ``~/recommended_spindle_speed``
        when it changed (NaN: none) and, on a change of verdict into WARN or ERROR,
        ``~/warning``."""
        changed = ev.verdict != self.last_verdict
        self.last_verdict = ev.verdict
        rec = ev.recommended_spindle_speed_rad_s
        rec = math.nan if rec is None else float(rec)
        n = self.names
        out = [self.stability_status(ev, extra_values=extra_values),
               Output(n["stability_margin"], FLOAT64, float64(stability_margin(ev)))]
        key = repr(rec)
        if key != self._last_recommended:
            self._last_recommended = key
            out.append(Output(n["recommended_spindle_speed"], FLOAT64, float64(rec)))
        warning = ev.message if changed and ev.level in (WARN, ERROR) else None
        if warning is not None:
            out.append(Output(n["warning"], STRING, string(warning)))
        return Step(out, warning, changed)

    def recording_status(self, status: dict, stamp_ns: int) -> Output:
        """The ``chatter_monitor: recording`` status from ``Recorders.status()``
        (level, message, values)."""
        return Output(self.names["diagnostics"], DIAGNOSTIC_ARRAY, status_array(
            level=status["level"], name=self.recording_name, message=status["message"],
            hardware_id=self.hardware_id, values=status["values"], stamp_ns=stamp_ns))


__all__ = ["FLOAT64", "STRING", "DIAGNOSTIC_ARRAY", "STATUS_NAME", "RECORDING_STATUS_NAME",
           "NODE_NAME", "DIAGNOSTIC_KEYS", "display_values", "display_keys", "Qos", "Topic", "TOPICS", "BY_ROLE", "INPUT_QOS",
           "INPUT_ROLES", "OUTPUT_ROLES", "resolve", "Output", "Step", "Outputs", "format_value",
           "parse_value", "time_msg", "float64", "string", "status_array", "diagnostic_array"]
