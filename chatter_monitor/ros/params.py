"""The node's parameters: ROS descriptors for :mod:`chatter_monitor.monitor.settings`.

Names, types, ranges, defaults, descriptions and validation live in
:mod:`chatter_monitor.monitor.settings` (ROS-free, shared with the offline
tools); this module turns a :class:`~chatter_monitor.monitor.settings.Setting`
into an ``rcl_interfaces/ParameterDescriptor`` and declares and checks them on a
node (:func:`declare_all`, the set-parameters callbacks).
"""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import (FloatingPointRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

from chatter_monitor.core.errors import ConfigError

from chatter_monitor.monitor.settings import (BY_NAME, DEPTH_UNITS, SETTINGS, SPEED_UNITS, Setting,
                                              validate_all, validate_value)

PARAMETERS = SETTINGS


def descriptor(spec: Setting) -> ParameterDescriptor:
    """The ParameterDescriptor of ``spec`` (type, range or choices, read-only flag)."""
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
        if spec.dynamic:
            d.additional_constraints += " (or the boolean false, meaning off)"
    return d


def parameter_overrides(node) -> dict:
    """The parameter overrides a node was started with (``--params-file``, ``-p``,
    ``parameter_overrides=``), name -> rclpy Parameter.

    rclpy (Jazzy 7.x) has no public accessor: ``declare_parameter`` reads them from the
    private ``Node._parameter_overrides``.  This is the one place that reads it (to report
    unknown names and the given value of a mistyped one);
    ``test_private_apis.py::test_rclpy_parameter_overrides`` fails loudly when rclpy changes it.
    """
    overrides = node._parameter_overrides
    if not isinstance(overrides, dict):
        raise TypeError(f"rclpy changed Node._parameter_overrides: {type(overrides).__name__}")
    return overrides


#: parameters rclpy declares itself
ROS_PARAMETERS = {"use_sim_time", "start_type_description_service"}


def declare_all(node) -> dict[str, Any]:
    """Declare every setting on ``node`` (descriptors, ranges, read-only flags); the validated
    values (ConfigError naming the parameter and value).  An integer given for a
    floating-point parameter (YAML ``2``) is taken as 2.0; unknown names are logged."""
    overrides = parameter_overrides(node)
    values = {}
    for spec in PARAMETERS:
        desc = descriptor(spec)
        try:
            param = node.declare_parameter(spec.name, spec.default, desc)
        except InvalidParameterTypeException:
            given_value = getattr(overrides.get(spec.name), "value", None)
            if spec.kind == "double" and isinstance(given_value, int) \
                    and not isinstance(given_value, bool):
                value = validate_value(spec.name, given_value)
                param = node.declare_parameter(spec.name, value, desc, ignore_override=True)
            else:
                raise ConfigError(f"{spec.name}: expected a {spec.kind}, got "
                                  f"{given_value!r}") from None
        except InvalidParameterValueException as exc:  # outside the descriptor's range
            validate_value(spec.name, getattr(overrides.get(spec.name), "value", None))
            raise ConfigError(f"{spec.name}: {exc}") from None
        values[spec.name] = param.value
    for name in sorted(set(overrides) - set(BY_NAME) - ROS_PARAMETERS):
        node.get_logger().warning(f"unknown parameter {name!r} ignored "
                                  f"(known: {', '.join(s.name for s in PARAMETERS)})")
    if not values.get("tools_file"):
        return validate_all(values)
    # with a tool library the single map is optional
    checked = validate_all({**values, "stability_map": values["stability_map"] or "-"})
    checked["stability_map"] = values["stability_map"]
    return checked


def _name_matches(pattern: str, fqn: str) -> bool:
    """Does a params file's node key match the node's fully qualified name?  rcl's rules:
    ``/**`` any, ``*`` one name token, ``**`` any number of them; a key without a leading
    slash is relative to the root."""
    import re
    pattern = pattern if pattern.startswith("/") else "/" + pattern
    parts = []
    for token in pattern.strip("/").split("/"):
        parts.append("(?:/[^/]+)*" if token == "**" else
                     "/[^/]+" if token == "*" else "/" + re.escape(token))
    return re.fullmatch("".join(parts) or "/", fqn) is not None


def params_file_problems(ros_argv: list[str], fqn: str) -> list[str]:
    """For every ``--params-file`` of ``ros_argv`` with no section for the node ``fqn``
    (rcl then takes nothing from it, silently): a sentence naming the file and the node
    names it has.  A file that cannot be read here is left to rcl."""
    from chatter_monitor.core.yamlio import loads, read_text
    problems = []
    for flag, path in zip(ros_argv, ros_argv[1:]):
        if flag != "--params-file":
            continue
        try:
            doc = loads(read_text(path), source=path)
        except Exception:
            continue
        if not isinstance(doc, dict) or not doc:
            continue
        keys = [str(k) for k in doc]
        if not any(_name_matches(k, fqn) for k in keys):
            shown = ", ".join(keys[:5]) + (", ..." if len(keys) > 5 else "")
            problems.append(f"--params-file {path}: no section for this node {fqn} (the file has "
                            f"{shown}), so none of its parameters were taken; key them under "
                            f"{fqn.rsplit('/', 1)[-1]}: or /**:")
    return problems


def integers_as_floats(parameters: list[Parameter]) -> list[Parameter]:
    """Pre-set callback: integers for floating-point parameters become floats
    (``ros2 param set /chatter_monitor stale_timeout_s 2``)."""
    out = []
    for p in parameters:
        spec = BY_NAME.get(p.name)
        if spec is not None and spec.kind == "double" and p.type_ == Parameter.Type.INTEGER:
            p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
        out.append(p)
    return out


def check_changes(parameters: list[Parameter]) -> SetParametersResult:
    """On-set callback: validate a run-time change, reject it with the reason."""
    try:
        for p in parameters:
            if p.name in BY_NAME:
                validate_value(p.name, p.value)
    except ConfigError as exc:
        return SetParametersResult(successful=False, reason=str(exc))
    except Exception as exc:  # never let a bad value crash the parameter service
        return SetParametersResult(successful=False, reason=f"{type(exc).__name__}: {exc}")
    return SetParametersResult(successful=True)


__all__ = ["declare_all", "integers_as_floats", "check_changes", "ROS_PARAMETERS",
           "parameter_overrides", "PARAMETERS", "BY_NAME", "SPEED_UNITS", "DEPTH_UNITS", "descriptor",
           "validate_value", "validate_all"]
