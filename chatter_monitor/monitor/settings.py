"""The monitor's settings: one definition (name, type, range, default, description) each.

:data:`SETTINGS` is the only place a setting of the monitor is defined.  From it come

- the node's ``ParameterDescriptor``\\ s (:mod:`chatter_monitor.ros.params`, a thin adapter),
- the validation of every value, whether from ``--params-file``, ``-p name:=value``,
  ``ros2 param set``, ``evaluate-bag --warn-margin`` or ``Evaluator(...)``
  (:func:`validate_value`, :func:`validate_all`, :func:`check_evaluator`),
- the comments of ``config/monitor.yaml`` (:func:`params_yaml`) and the README's
  parameter table (:func:`markdown_table`); ``test/test_settings.py`` fails when
  either file drifts from this module.

No ROS import here: the offline tools use it without rclpy.

Ranges are chosen so that the rules between the evaluator's settings always
hold: ``warn_margin + hysteresis <= 0.9 + 0.09 < 1`` (a recommended depth
stays above zero) and ``threshold_warn_fraction - hysteresis >= 0.1 - 0.09 > 0``
(the threshold latch can clear).  So every combination of in-range values is
valid and a run-time change of one value can never clash with another.

``rerun_mode`` and YAML booleans
    ROS parses parameter values as YAML 1.1, so ``-p rerun_mode:=off`` (and
    ``rerun_mode: off`` in a params file) arrives as the boolean ``false``.
    The parameter is dynamically typed and ``false`` means ``off``.  ``true``
    (``on``, ``yes``) is rejected with a reason: it does not say whether to
    spawn a viewer, connect to one or save a file.

Integers for floating-point settings
    ``stale_timeout_s: 2`` is an integer in YAML; for a floating-point setting
    it is taken as 2.0 instead of failing on the type as plain rclpy would.
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass
from typing import Any

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.core.text import short

#: longest value of a string setting, characters (paths; hardware_id is a label that ends
#: up in every /diagnostics message, so it is kept short)
MAX_STRING = {"": 4096, "hardware_id": 256}

SPEED_UNITS = {"rad_s": 1.0, "rpm": 2.0 * math.pi / 60.0}   # topic unit -> rad/s
DEPTH_UNITS = {"m": 1.0, "mm": 1e-3}                          # topic unit -> m
RERUN_MODES = ("off", "spawn", "connect", "save")
DISPLAY_SPEED_UNITS = ("rpm", "rad_s")   # chatter_monitor.core.units.SPEED_UNITS
DISPLAY_DEPTH_UNITS = ("mm", "m")
RELIABILITIES = ("reliable", "best_effort")


@dataclass(frozen=True)
class Setting:
    """One setting: name, default, kind ('string' | 'double'), description, limits."""

    name: str
    default: Any
    kind: str
    description: str
    lo: float | None = None          # inclusive range (doubles)
    hi: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False          # start-up only (changing it needs a restart)
    dynamic: bool = False            # dynamically typed (rerun_mode: also the boolean false)

    def range_text(self) -> str:
        """'[lo, hi]', 'a, b, c' or '' (for the README and the YAML comments)."""
        if self.kind == "double":
            return f"[{self.lo:g}, {self.hi:g}]"
        return ", ".join(self.choices)


SETTINGS: tuple[Setting, ...] = (
    Setting("base_dir", "", "string",
            "Directory that relative stability_map, cutter_config and tools_file paths are "
            "resolved against; empty: the package share directory (ament_index; the source "
            "checkout when the package is not installed). mcap_dir and rerun_path are "
            "relative to the working directory.", read_only=True),
    Setting("stability_map", "", "string",
            "Stability map file (JSON, .json.gz); computed from cutter_config and cached "
            "here when missing or stale. Relative to base_dir. A change takes effect at the "
            "~/reload_map service (which only loads: a map that needs computing is refused)."),
    Setting("cutter_config", "", "string",
            "Cutter configuration (YAML) the map must belong to; empty: use the map file "
            "as it is. Relative to base_dir. A change takes effect at ~/reload_map."),
    Setting("tools_file", "", "string",
            "Tool library (YAML: tool number -> cutter_config and stability_map, see "
            "config/tools.yaml); empty: one map, no tool changes. Every map is loaded or "
            "computed at start-up (configure); the tool_number topic switches between them. "
            "Relative to base_dir. A change takes effect at ~/reload_map."),
    Setting("speed_message_type", "float64", "string",
            "Message type of the spindle_speed topic: float64, float32, int32 (std_msgs) or "
            "joint_state (sensor_msgs/JointState: velocity of speed_joint_name, rad/s).",
            choices=("float64", "float32", "int32", "joint_state"), read_only=True),
    Setting("speed_joint_name", "spindle", "string",
            "Joint whose velocity is the spindle speed when speed_message_type is "
            "joint_state.", read_only=True),
    Setting("pairing_window_s", 0.05, "double",
            "For the two plain topics: an evaluation is 'paired' when the other input was "
            "received at most this long before (s); the age is reported with every "
            "evaluation either way.", lo=0.0, hi=60.0),
    Setting("diagnostics_period_s", 1.0, "double",
            "Period of /diagnostics (s; diagnostic_updater's 1 Hz by default); a change of "
            "level or verdict is published at once.", lo=0.05, hi=60.0),
    Setting("speed_unit", "rad_s", "string",
            "Unit of the spindle_speed topic (converted to rad/s on receipt).",
            choices=tuple(SPEED_UNITS), read_only=True),
    Setting("depth_unit", "m", "string",
            "Unit of the depth_of_cut topic (converted to m on receipt).",
            choices=tuple(DEPTH_UNITS), read_only=True),
    Setting("input_reliability", "reliable", "string",
            "QoS reliability of the spindle_speed and depth_of_cut subscriptions: reliable "
            "(matches default-QoS publishers, ros2 bag play and replay; nothing lost) or "
            "best_effort (also matches SensorDataQoS publishers).",
            choices=RELIABILITIES, read_only=True),
    Setting("warn_margin", 0.2, "double",
            "WARN (near_limit) when the depth margin (limit - depth) / limit falls "
            "below this fraction.", lo=0.0, hi=0.9),
    Setting("threshold_warn_fraction", 0.9, "double",
            "WARN (near_threshold) when the spindle speed exceeds this fraction of the "
            "system instability threshold.", lo=0.1, hi=1.0),
    Setting("hysteresis", 0.02, "double",
            "Band (fraction) a margin must clear before a WARN returns to OK; never "
            "delays an ERROR.", lo=0.0, hi=0.09),
    Setting("stale_timeout_s", 1.0, "double",
            "STALE when spindle_speed or depth_of_cut has not been received for this "
            "long, s.", lo=0.01, hi=3600.0),
    Setting("hardware_id", "", "string",
            "hardware_id of the published diagnostic statuses; empty: the node's namespace "
            "and name (e.g. cell_a/spindle_1/chatter_monitor), which identify the "
            "spindle in a cell."),
    Setting("mcap_dir", "", "string",
            "Directory for the MCAP recording of inputs and outputs (one rosbag2-compatible "
            "file per run); empty: no MCAP recording.", read_only=True),
    Setting("rerun_mode", "off", "string",
            "Rerun logging: off, spawn (start a viewer), connect (stream to rerun_url) or "
            "save (write rerun_path). The YAML boolean false (unquoted off) also means off.",
            choices=RERUN_MODES, read_only=True, dynamic=True),
    Setting("rerun_url", "", "string",
            "Viewer URL for rerun_mode connect (empty: the Rerun default, "
            "rerun+http://127.0.0.1:9876/proxy).", read_only=True),
    Setting("rerun_path", "", "string",
            "Output .rrd file for rerun_mode save.", read_only=True),
    # ---- issue 10: what a person reads, and the machine's limits
    Setting("display_speed_unit", "rpm", "string",
            "Unit of the spindle speeds a person reads: warnings, /diagnostics messages and "
            "the extra keys named with it (spindle_speed_rpm, ...), the Rerun view. Inputs, "
            "~/recommended_spindle_speed and the SI keys stay as documented.",
            choices=tuple(DISPLAY_SPEED_UNITS), read_only=True),
    Setting("display_depth_unit", "mm", "string",
            "Unit of the depths of cut a person reads (see display_speed_unit).",
            choices=tuple(DISPLAY_DEPTH_UNITS), read_only=True),
    Setting("spindle_min_rpm", -1.0, "double",
            "Lowest spindle speed a recommendation may use, rpm; -1: the spindle range the "
            "map records (spindle: {min_rpm, max_rpm} of its configuration), or none.",
            lo=-1.0, hi=1e6, read_only=True),
    Setting("spindle_max_rpm", -1.0, "double",
            "Highest spindle speed a recommendation may use, rpm; -1: the map's (see "
            "spindle_min_rpm).", lo=-1.0, hi=1e6, read_only=True),
    # ---- issue 9: the vibration input (chatter_monitor/ros/vibration.py)
    Setting("vibration_sample_rate_hz", 0.0, "double",
            "Sample rate of the vibration topic (accelerometer or microphone chunks, "
            "std_msgs/Float32MultiArray), Hz, typically 5000-50000 (100 to 1e6); 0: no vibration "
            "input (the model alone).", lo=0.0, hi=1e6, read_only=True),
    Setting("vibration_message_type", "float32", "string",
            "Message type of the vibration topic: float32 (std_msgs/Float32MultiArray) or "
            "float64 (Float64MultiArray).", choices=("float32", "float64"), read_only=True),
    Setting("vibration_threshold_db", 15.0, "double",
            "Chatter when the strongest non-synchronous line in the listening bands stands "
            "this far over the noise in 25 Hz (dB) for the minimum duration.", lo=3.0, hi=60.0,
            read_only=True),
    Setting("vibration_release_db", 10.0, "double",
            "Chatter clears when the indicator stays below this (dB; hysteresis, at most "
            "vibration_threshold_db).", lo=0.0, hi=60.0, read_only=True),
    Setting("vibration_min_duration_s", 0.01, "double",
            "Minimum duration of a decision (s); the longer of this and 3 spindle "
            "revolutions.", lo=0.0, hi=10.0, read_only=True),
    Setting("vibration_gap_tolerance_s", 0.02, "double",
            "A chunk later than its samples allow by more than this (s) is held until the "
            "next shows whether samples were lost: if so, a gap, reported, and the analysis "
            "restarts; if not, a late chunk, analysed in order.", lo=1e-4, hi=10.0,
            read_only=True),
    Setting("vibration_max_backlog_s", 0.5, "double",
            "The longest a chunk waits for the analysis (s): when the analysis cannot keep "
            "up (a slow machine, a high speed), chunks older than this are skipped -- a gap, "
            "reported -- so that decisions come at most about this late instead of later "
            "and later.",
            lo=0.05, hi=60.0, read_only=True),
    Setting("vibration_mismatch_time_s", 2.0, "double",
            "model_mismatch when the signal stays clean this long (s) while the map predicts "
            "chatter with the depth 10 % past the limit.", lo=0.0, hi=3600.0, read_only=True),
    Setting("observed_points_file", "", "string",
            "CSV file the measured chatter onsets (speed, depth, frequency) are appended to; "
            "empty: <map name>.observed.csv next to the stability map; none: no file.",
            read_only=True),
    Setting("observed_correction_width", 0.0, "double",
            "Correct the map by the measured chatter onsets (observed_points_file's, and every "
            "new one): where the cut chattered at a depth the map called stable, the map's "
            "first unstable depth is lowered to it within this fraction of the speed around it "
            "(tapering to none at twice the fraction). Only ever more conservative. 0: off, "
            "the map as computed.", lo=0.0, hi=0.5, read_only=True),
)

BY_NAME: dict[str, Setting] = {s.name: s for s in SETTINGS}
DEFAULTS: dict[str, Any] = {s.name: s.default for s in SETTINGS}
#: the evaluator's settings (the keyword arguments of Evaluator)
EVALUATOR_SETTINGS = ("warn_margin", "threshold_warn_fraction", "hysteresis")


def validate_value(name: str, value: Any) -> Any:
    """The normalised value of setting ``name``, or ConfigError naming it and the value."""
    spec = BY_NAME.get(name)
    if spec is None:
        shown = name if isinstance(name, str) and len(name) <= 60 else short(name)
        raise ConfigError(f"{shown}: unknown parameter (known: {', '.join(BY_NAME)})")
    if spec.dynamic and value is False:
        return "off"
    if spec.dynamic and value is True:
        raise ConfigError(f"{name}: got the boolean true (YAML on/yes/true); "
                          "say which: spawn, connect or save (or off)")
    if spec.kind == "double":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{name}: expected a number, got {short(value)}")
        try:
            value = float(value)
        except OverflowError:
            raise ConfigError(f"{name}: must be in [{spec.lo:g}, {spec.hi:g}], got {short(value)}") from None
        if not math.isfinite(value) or not (spec.lo <= value <= spec.hi):
            raise ConfigError(f"{name}: must be in [{spec.lo:g}, {spec.hi:g}], got {value:g}")
        return value
    if not isinstance(value, str):
        raise ConfigError(f"{name}: expected a string, got {short(value)}")
    if spec.choices and value not in spec.choices:
        raise ConfigError(f"{name}: {short(value)} is not one of {', '.join(spec.choices)}")
    limit = MAX_STRING.get(name, MAX_STRING[""])
    if len(value) > limit:
        raise ConfigError(f"{name}: longer than {limit} characters, got {short(value)}")
    return value


def evaluator_options(settings: dict[str, Any]) -> dict[str, Any]:
    """The keyword arguments of :class:`~chatter_monitor.monitor.evaluator.Evaluator` from
    validated settings: the margins, the display units of its messages, the spindle
    limits (rad/s; None where the setting is -1, so the map's recorded range applies) and
    the input units (for the messages of the unit plausibility check)."""
    from chatter_monitor.core.units import DisplayUnits, rpm_to_rad_s
    out: dict[str, Any] = {name: settings.get(name, DEFAULTS[name]) for name in EVALUATOR_SETTINGS}
    out["units"] = DisplayUnits(settings.get("display_speed_unit", DEFAULTS["display_speed_unit"]),
                                settings.get("display_depth_unit", DEFAULTS["display_depth_unit"]))
    for key, name in (("spindle_min_rad_s", "spindle_min_rpm"), ("spindle_max_rad_s", "spindle_max_rpm")):
        value = settings.get(name, DEFAULTS[name])
        out[key] = None if value < 0 else rpm_to_rad_s(value)
    # the units the inputs were converted from, named by the plausibility check's messages
    # (a JointState velocity is rad/s whatever speed_unit says)
    speed_unit = ("rad_s" if settings.get("speed_message_type") == "joint_state"
                  else settings.get("speed_unit", DEFAULTS["speed_unit"]))
    out["input_units"] = (speed_unit, settings.get("depth_unit", DEFAULTS["depth_unit"]))
    return out


def check_evaluator(**values: Any) -> dict[str, float]:
    """Validate the evaluator's settings (keyword arguments); normalised dict."""
    return {name: validate_value(name, values[name]) for name in EVALUATOR_SETTINGS}


def validate_all(values: dict[str, Any]) -> dict[str, Any]:
    """Every setting (defaults for the missing ones) and the rules between them;
    a normalised copy.  Unknown names are not judged here (the node warns)."""
    out = {name: validate_value(name, values.get(name, spec.default))
           for name, spec in BY_NAME.items()}
    if not out["stability_map"] and not out["cutter_config"]:
        raise ConfigError("stability_map: no stability map given: set stability_map "
                          "(a map file) and/or cutter_config (to compute one)")
    if out["rerun_mode"] == "save" and not out["rerun_path"]:
        raise ConfigError("rerun_path: required when rerun_mode is save")
    if out["vibration_release_db"] > out["vibration_threshold_db"]:
        raise ConfigError(f"vibration_release_db: must not exceed vibration_threshold_db "
                          f"({out['vibration_threshold_db']:g}), got {out['vibration_release_db']:g}")
    return out


# --------------------------------------------------------------------------- documents
def _yaml_scalar(value: Any) -> str:
    """A YAML scalar that reads back as ``value`` (strings YAML 1.1 would misread are quoted)."""
    import yaml

    if isinstance(value, str):
        if value == "" or yaml.safe_load(value) != value:
            return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
        return value
    return repr(float(value)) if isinstance(value, float) else str(value)


PARAMS_YAML_HEADER = """\
# Parameters of the chatter_monitor node (comments generated from
# chatter_monitor/monitor/settings.py; test/test_settings.py checks them):
#   chatter-monitor node --ros-args --params-file config/monitor.yaml
#   ros2 run chatter_monitor monitor --ros-args --params-file config/monitor.yaml
# "Start-up only" parameters need a restart; the others can be changed while
# running (ros2 param set /chatter_monitor warn_margin 0.25).
# Keyed "/**" (every node), so the file works for a renamed or namespaced
# monitor (-r __ns:=/cell_a/spindle_1, -r __node:=monitor_1) -- a file keyed
# by the node name is silently ignored by a node of another name.  To give two
# monitors in one process tree different values, key them by their full
# names instead ("/cell_a/spindle_1/chatter_monitor:").  Relative
# stability_map, cutter_config and tools_file paths resolve against base_dir
# (default: the package share directory), so this file works as installed.
"""


def params_yaml(values: dict[str, Any] | None = None, node_name: str = "/**") -> str:
    """A ROS 2 ``--params-file`` with every setting (``values`` over the defaults),
    each preceded by its description, range and default as comments."""
    values = {**DEFAULTS, **(values or {})}
    key = f'"{node_name}"' if node_name.startswith(("/", "*")) else node_name
    lines = [PARAMS_YAML_HEADER.rstrip("\n"), f"{key}:", "  ros__parameters:"]
    for s in SETTINGS:
        text = s.description
        if s.range_text():
            text += f" {'Range' if s.kind == 'double' else 'One of'}: {s.range_text()}."
        text += f" Default: {_yaml_scalar(s.default)}." + (" Start-up only." if s.read_only else "")
        lines += textwrap.wrap(text, 78, initial_indent="    # ", subsequent_indent="    # ")
        lines.append(f"    {s.name}: {_yaml_scalar(values[s.name])}")
    return "\n".join(lines) + "\n"


def markdown_table() -> str:
    """The README's parameter table."""
    rows = ["| parameter | type | range | default | changeable at run time | meaning |",
            "|---|---|---|---|---|---|"]
    for s in SETTINGS:
        default = f"`{_yaml_scalar(s.default)}`"
        rng = s.range_text() or "any"
        rows.append(f"| `{s.name}` | {s.kind} | {rng} | {default} | "
                    f"{'no' if s.read_only else 'yes'} | {s.description} |")
    return "\n".join(rows) + "\n"


__all__ = ["Setting", "SETTINGS", "BY_NAME", "DEFAULTS", "EVALUATOR_SETTINGS", "SPEED_UNITS",
           "DEPTH_UNITS", "RERUN_MODES", "RELIABILITIES", "validate_value", "validate_all",
           "check_evaluator", "evaluator_options", "params_yaml", "markdown_table"]
