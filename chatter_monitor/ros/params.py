"""The node's parameters: ROS descriptors for :mod:`chatter_monitor.monitor.settings`.

Names, types, ranges, defaults, descriptions and validation live in
:mod:`chatter_monitor.monitor.settings` (ROS-free, shared with the offline
tools); this module only turns a :class:`~chatter_monitor.monitor.settings.Setting`
into an ``rcl_interfaces/ParameterDescriptor``.
"""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType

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


__all__ = ["parameter_overrides", "PARAMETERS", "BY_NAME", "SPEED_UNITS", "DEPTH_UNITS", "descriptor",
           "validate_value", "validate_all"]
