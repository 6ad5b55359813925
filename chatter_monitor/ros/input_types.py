"""The node's input message types and what rclpy's graph says about their publishers.

Spindle speed as real cells publish it (parameter ``speed_message_type``):

=============  =============================  ==========================================
value          type                           spindle speed (in ``speed_unit``)
=============  =============================  ==========================================
float64        ``std_msgs/msg/Float64``       ``data``
float32        ``std_msgs/msg/Float32``       ``data``
int32          ``std_msgs/msg/Int32``         ``data`` (e.g. an rpm register)
joint_state    ``sensor_msgs/msg/JointState`` ``velocity[i]`` of ``name[i] ==
                                              speed_joint_name``, rad/s by definition
                                              (REP 103) whatever ``speed_unit`` says
=============  =============================  ==========================================

A JointState without the joint, or without a velocity for it, is an input
error (``invalid_input`` naming the joint and the names present).

Combined input ``operating_point`` (``geometry_msgs/msg/Vector3Stamped``):
``vector.x`` = spindle speed (``speed_unit``), ``vector.y`` = depth of cut
(``depth_unit``), ``vector.z`` unused (publish 0).  Why this type: one
message carries both values sampled together, so no evaluation ever combines
a new speed with an old depth; it has a ``std_msgs/Header`` (the stamp says
when the pair was sampled); it is in ``common_interfaces`` (every ROS install,
no custom package to build -- which the PyPI wheels here cannot do); it is
fixed-size (40 bytes on the wire, cheap at 1 kHz) and ``ros2 topic pub``
writes it in one line.  A message type of our own (``speed_rad_s``,
``depth_m`` fields) would document itself better, and would be the choice in
a full ROS workspace; the field mapping above is the price of not needing one.

Graph checks (:func:`foreign_publishers`, :func:`offered_qos_yaml`) use
``Node.get_publishers_info_by_topic``: DDS never matches a publisher of
another type, so without this check it would be silence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from geometry_msgs.msg import Vector3Stamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32, Float64, Int32

from chatter_monitor.core.text import short

OPERATING_POINT_TYPE = "geometry_msgs/msg/Vector3Stamped"
TOOL_NUMBER_TYPE = "std_msgs/msg/Int32"
OVERRIDE_TYPE = "std_msgs/msg/Float64"


class InputError(ValueError):
    """An input message that carries no usable value (the text says why)."""


@dataclass(frozen=True)
class SpeedType:
    """One accepted spindle-speed message type."""

    key: str                      # parameter value
    type_name: str                # pkg/msg/Name
    msg_class: type
    si: bool = False              # value already rad/s (JointState velocity)


SPEED_TYPES = {
    "float64": SpeedType("float64", "std_msgs/msg/Float64", Float64),
    "float32": SpeedType("float32", "std_msgs/msg/Float32", Float32),
    "int32": SpeedType("int32", "std_msgs/msg/Int32", Int32),
    "joint_state": SpeedType("joint_state", "sensor_msgs/msg/JointState", JointState, si=True),
}


def speed_extractor(kind: SpeedType, joint: str) -> Callable[[object], float]:
    """msg -> spindle speed in the topic's unit (rad/s for JointState); InputError if none."""
    if kind.key != "joint_state":
        return lambda msg: float(msg.data)

    def from_joint_state(msg) -> float:
        names = list(msg.name)
        try:
            i = names.index(joint)
        except ValueError:
            shown = ", ".join(short(n, 40) for n in names[:8]) + (", ..." if len(names) > 8 else "")
            raise InputError(f"JointState on spindle_speed has no joint {short(joint, 40)} "
                             f"(names: {shown or 'none'}; set speed_joint_name)") from None
        if i >= len(msg.velocity):
            raise InputError(f"JointState on spindle_speed has no velocity for joint {joint!r}")
        return float(msg.velocity[i])
    return from_joint_state


def override_fraction(value: float) -> str | None:
    """Why a speed-override fraction is unusable, or None (0 = spindle held, 1 = 100 %)."""
    if not math.isfinite(value):
        return f"spindle speed override {value} is not a finite number"
    if value < 0.0:
        return f"spindle speed override {value:g} is negative"
    if value > 10.0:
        return (f"spindle speed override {value:g} is not a fraction (1.0 = 100 %); "
                f"a percentage? publish {value / 100:g}")
    return None


# --------------------------------------------------------------------------- graph
def foreign_publishers(node, topic: str, expected_type: str) -> list[str]:
    """Publishers on ``topic`` whose type is not ``expected_type``: 'node (type)' each."""
    out = []
    for info in node.get_publishers_info_by_topic(topic):
        if info.topic_type != expected_type:
            if "_NODE_NAME_UNKNOWN_" in info.node_name:   # discovery has not named it yet
                out.append(f"a not yet named node ({info.topic_type})")
                continue
            ns = info.node_namespace.rstrip("/")
            out.append(f"{ns}/{info.node_name} ({info.topic_type})")
    return sorted(out)


def offered_qos_yaml(node, topic: str, type_name: str) -> str | None:
    """``offered_qos_profiles`` (rosbag2 YAML) of the publishers on ``topic`` of ``type_name``,
    as the graph reports them; None when no such publisher is known (yet)."""
    from chatter_monitor.recording.mcap_log import qos_profile_yaml
    profiles = []
    for info in node.get_publishers_info_by_topic(topic):
        if info.topic_type != type_name:
            continue
        q = info.qos_profile
        reliability = "best_effort" if q.reliability == ReliabilityPolicy.BEST_EFFORT else "reliable"
        durability = ("transient_local" if q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      else "volatile")
        history = "keep_all" if q.history == HistoryPolicy.KEEP_ALL else "keep_last"
        # the graph reports no history depth for remote endpoints (0): rosbag2 writes 0 too
        profiles.append(qos_profile_yaml(reliability=reliability, durability=durability,
                                         history=history, depth=int(q.depth)))
    return "\n".join(profiles) if profiles else None


__all__ = ["InputError", "SpeedType", "SPEED_TYPES", "speed_extractor", "override_fraction",
           "foreign_publishers", "offered_qos_yaml", "OPERATING_POINT_TYPE", "TOOL_NUMBER_TYPE",
           "OVERRIDE_TYPE", "Vector3Stamped", "Int32", "Float64"]
