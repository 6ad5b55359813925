"""The monitor node's parameters: one table, one validation rule per parameter.

The table (:data:`PARAMETERS`) drives the declarations (descriptions, ranges,
read-only flags), the start-up validation and the on-set-parameters callback,
so a value is judged the same way whether it comes from ``--params-file``,
``-p name:=value`` or ``ros2 param set``.  Validation itself is plain Python
(:func:`validate_value`, :func:`validate_all`) and raises
:class:`~chatter_monitor.core.errors.ConfigError` with a message that names the
parameter; only :func:`descriptor` touches ROS message types.

``rerun_mode`` and YAML booleans
    ROS parses parameter values as YAML 1.1, so ``-p rerun_mode:=off`` (and
    ``rerun_mode: off`` in a params file) arrives as the boolean ``false``.
    The parameter is dynamically typed and the boolean ``false`` means
    ``off``.  The boolean ``true`` (``on``, ``yes``, ``true``) is rejected
    with a reason: it does not say whether to spawn a viewer, connect to one
    or save a file.

Integers for floating-point parameters
    ``stale_timeout_s: 2`` is an integer in YAML; for a floating-point
    parameter it is accepted as 2.0 (at start-up and at run time) instead of
    failing on the type as plain rclpy would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from chatter_monitor.core.errors import ConfigError

SPEED_UNITS = {"rad_s": 1.0, "rpm": 2.0 * math.pi / 60.0}   # -> rad/s
DEPTH_UNITS = {"m": 1.0, "mm": 1e-3}                          # -> m
RERUN_MODES = ("off", "spawn", "connect", "save")


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default, kind ('string' | 'double'), text, limits."""

    name: str
    default: Any
    kind: str
    description: str
    lo: float | None = None          # inclusive range for doubles
    hi: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False          # start-up only (changing it needs a restart)
    dynamic: bool = False            # dynamically typed (rerun_mode)


PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("stability_map", "", "string",
              "Stability map file (JSON, .json.gz); computed from cutter_config and cached "
              "here when missing or stale. Relative paths are relative to the working "
              "directory.", read_only=True),
    ParamSpec("cutter_config", "", "string",
              "Cutter configuration (YAML) the map must belong to; empty: use the map file "
              "as it is.", read_only=True),
    ParamSpec("speed_unit", "rad_s", "string",
              "Unit of the spindle_speed topic: rad_s or rpm (converted to rad/s on receipt).",
              choices=tuple(SPEED_UNITS), read_only=True),
    ParamSpec("depth_unit", "m", "string",
              "Unit of the depth_of_cut topic: m or mm (converted to m on receipt).",
              choices=tuple(DEPTH_UNITS), read_only=True),
    ParamSpec("input_reliability", "reliable", "string",
              "QoS reliability of the spindle_speed and depth_of_cut subscriptions: reliable "
              "(matches default-QoS publishers, ros2 bag play and replay; nothing lost) or "
              "best_effort (also matches SensorDataQoS publishers).",
              choices=("reliable", "best_effort"), read_only=True),
    ParamSpec("warn_margin", 0.2, "double",
              "WARN (near_limit) when the depth margin (limit - depth) / limit falls "
              "below this fraction.", lo=0.0, hi=0.9),
    ParamSpec("threshold_warn_fraction", 0.9, "double",
              "WARN (near_threshold) when the spindle speed exceeds this fraction of the "
              "system instability threshold.", lo=0.1, hi=1.0),
    ParamSpec("hysteresis", 0.02, "double",
              "Band (fraction) a margin must clear before a WARN returns to OK; never "
              "delays an ERROR.", lo=0.0, hi=0.09),
    ParamSpec("stale_timeout_s", 1.0, "double",
              "STALE when spindle_speed or depth_of_cut has not been received for this "
              "long, s.", lo=0.01, hi=3600.0),
    ParamSpec("hardware_id", "cutter_bar", "string",
              "hardware_id of the published diagnostic statuses."),
    ParamSpec("mcap_dir", "", "string",
              "Directory for the MCAP recording of inputs and outputs (one file per run); "
              "empty: no MCAP recording.", read_only=True),
    ParamSpec("rerun_mode", "off", "string",
              "Rerun logging: off, spawn (start a viewer), connect (stream to rerun_url) or "
              "save (write rerun_path). The YAML boolean false (rerun_mode:=off) means off.",
              choices=RERUN_MODES, read_only=True, dynamic=True),
    ParamSpec("rerun_url", "", "string",
              "Viewer URL for rerun_mode connect (empty: the Rerun default, "
              "rerun+http://127.0.0.1:9876/proxy).", read_only=True),
    ParamSpec("rerun_path", "", "string",
              "Output .rrd file for rerun_mode save.", read_only=True),
)

BY_NAME = {p.name: p for p in PARAMETERS}


def validate_value(name: str, value: Any) -> Any:
    """The normalised value of parameter ``name``, or ConfigError naming it."""
    spec = BY_NAME.get(name)
    if spec is None:
        raise ConfigError(f"{name}: unknown parameter")
    if spec.name == "rerun_mode":
        if value is False:
            return "off"
        if value is True:
            raise ConfigError("rerun_mode: got the boolean true (YAML on/yes/true); "
                              "say which: spawn, connect or save (or off)")
    if spec.kind == "double":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{name}: expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value) or not (spec.lo <= value <= spec.hi):
            raise ConfigError(f"{name}: must be in [{spec.lo:g}, {spec.hi:g}], got {value:g}")
        return value
    if not isinstance(value, str):
        raise ConfigError(f"{name}: expected a string, got {value!r}")
    if spec.choices and value not in spec.choices:
        raise ConfigError(f"{name}: {value!r} is not one of {', '.join(spec.choices)}")
    return value


def validate_all(values: dict[str, Any]) -> dict[str, Any]:
    """Validate every parameter and the rules between them; normalised copy."""
    out = {name: validate_value(name, values.get(name, BY_NAME[name].default))
           for name in BY_NAME}
    if not out["stability_map"] and not out["cutter_config"]:
        raise ConfigError("stability_map: no stability map given: set stability_map "
                          "(a map file) and/or cutter_config (to compute one)")
    if out["rerun_mode"] == "save" and not out["rerun_path"]:
        raise ConfigError("rerun_path: required when rerun_mode is save")
    check_evaluator(out)
    return out


def check_evaluator(values: dict[str, Any]) -> None:
    """Rules between the evaluator's settings (they also hold at run time)."""
    wm, frac, h = values["warn_margin"], values["threshold_warn_fraction"], values["hysteresis"]
    if wm + h >= 1.0:
        raise ConfigError(f"hysteresis: warn_margin + hysteresis must be below 1, "
                          f"got {wm:g} + {h:g}")
    if frac - h <= 0.0:
        raise ConfigError(f"hysteresis: must be below threshold_warn_fraction ({frac:g}), got {h:g}")


def descriptor(spec: ParamSpec):
    """The rcl_interfaces ParameterDescriptor of ``spec``."""
    from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType

    d = ParameterDescriptor(name=spec.name, description=spec.description,
                            read_only=spec.read_only, dynamic_typing=spec.dynamic)
    if not spec.dynamic:
        d.type = ParameterType.PARAMETER_DOUBLE if spec.kind == "double" \
            else ParameterType.PARAMETER_STRING
    if spec.kind == "double":
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                     to_value=float(spec.hi), step=0.0)]
    if spec.choices:
        d.additional_constraints = "one of: " + ", ".join(spec.choices)
        if spec.name == "rerun_mode":
            d.additional_constraints += " (or the boolean false, meaning off)"
    return d


__all__ = ["ParamSpec", "PARAMETERS", "BY_NAME", "SPEED_UNITS", "DEPTH_UNITS", "RERUN_MODES",
           "validate_value", "validate_all", "check_evaluator", "descriptor"]
