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


__all__ = ["PARAMETERS", "BY_NAME", "SPEED_UNITS", "DEPTH_UNITS", "descriptor",
           "validate_value", "validate_all"]
