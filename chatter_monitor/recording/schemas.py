"""ROS 2 message definitions (ros2msg texts, type hashes) and the fast CDR encoders.

The definitions are the ``ros2msg`` texts that rosbag2 stores in an MCAP
Schema record: the type's own ``.msg`` text followed, for every dependency,
by a line of 80 ``=``, a ``MSG: pkg/Type`` line and the dependency's text
(the concatenation of ROS 1 ``gendeps``, reused by rosbag2_storage_mcap).
They are copied from the Jazzy ``std_msgs``/``diagnostic_msgs``/
``builtin_interfaces`` packages, comments included, so that a recorded file
carries the same schema text as one recorded by ``ros2 bag record``.

Messages are plain dicts built by :mod:`chatter_monitor.monitor.outputs`
(the mcap_ros2 encoder also accepts any object with the same attributes, e.g.
an rclpy message).  No ROS import here.
"""

from __future__ import annotations

import struct
from typing import Any, Callable

# the message builders and type names live with the fan-out (re-exported here)
from chatter_monitor.monitor.outputs import (DIAGNOSTIC_ARRAY, DIAGNOSTIC_KEYS, FLOAT64,  # noqa: F401
                                             STATUS_NAME, STRING, diagnostic_array, float64,
                                             format_value, parse_value, string, time_msg)

SEPARATOR = "=" * 80

_TIME = """\
# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component.
# e.g.
# The time -1.7 seconds is represented as {sec: -2, nanosec: 3e8}
# The time 1.7 seconds is represented as {sec: 1, nanosec: 7e8}
uint32 nanosec
"""

_HEADER = """\
# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
"""

_FLOAT64 = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

float64 data
"""

_STRING = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string data
"""

_DIAGNOSTIC_ARRAY = """\
# This message is used to send diagnostic information about the state of the robot.
std_msgs/Header header # for timestamp
DiagnosticStatus[] status # an array of components being reported on
"""

_DIAGNOSTIC_STATUS = """\
# This message holds the status of an individual component of the robot.

# Possible levels of operations.
byte OK=0
byte WARN=1
byte ERROR=2
byte STALE=3

# Level of operation enumerated above.
byte level
# A description of the test/component reporting.
string name
# A description of the status.
string message
# A hardware unique string.
string hardware_id
# An array of values associated with the status.
KeyValue[] values
"""

_KEY_VALUE = """\
# What to label this value when viewing.
string key
# A value to track over time.
string value
"""


def _concatenate(own: str, deps: list[tuple[str, str]]) -> str:
    parts = [own.rstrip("\n")]
    for name, text in deps:
        parts.append(f"{SEPARATOR}\nMSG: {name}\n{text.rstrip(chr(10))}")
    return "\n".join(parts) + "\n"



#: ROS 2 type name -> ros2msg definition text (with dependencies), as rosbag2 stores it.
SCHEMAS: dict[str, str] = {
    FLOAT64: _concatenate(_FLOAT64, []),
    STRING: _concatenate(_STRING, []),
    DIAGNOSTIC_ARRAY: _concatenate(_DIAGNOSTIC_ARRAY, [
        ("std_msgs/Header", _HEADER),
        ("builtin_interfaces/Time", _TIME),
        ("diagnostic_msgs/DiagnosticStatus", _DIAGNOSTIC_STATUS),
        ("diagnostic_msgs/KeyValue", _KEY_VALUE),
    ]),
}

#: ROS 2 Jazzy type hashes (RIHS01, REP 2011) that rosbag2 stores as the channel's
#: ``topic_type_hash``; checked against the definitions above in the tests (rosbags).
TYPE_HASHES: dict[str, str] = {
    FLOAT64: "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a",
    STRING: "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    DIAGNOSTIC_ARRAY: "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
}

# ------------------------------------------------------------------ fast CDR
# Hand-written little-endian XCDR1 encoders for the three types, for dict
# messages as built above (what the recorders write at up to 1 kHz).  They are
# byte-identical to mcap_ros2's generic encoder (checked in the tests) and
# about 5-10x faster; anything else goes through mcap_ros2.
_CDR_HEADER = b"\x00\x01\x00\x00"
_pack_d = struct.Struct("<d").pack
_pack_I = struct.Struct("<I").pack
_pack_iI = struct.Struct("<iI").pack


def _put_string(buf: bytearray, text: str) -> None:
    pad = -(len(buf) - 4) % 4
    if pad:
        buf += b"\x00" * pad
    data = text.encode()
    buf += _pack_I(len(data) + 1)
    buf += data
    buf += b"\x00"


def _encode_float64(msg: dict) -> bytes:
    return _CDR_HEADER + _pack_d(msg["data"])


def _encode_string(msg: dict) -> bytes:
    buf = bytearray(_CDR_HEADER)
    _put_string(buf, msg["data"])
    return bytes(buf)


def _encode_diagnostic_array(msg: dict) -> bytes:
    header = msg["header"]
    stamp = header["stamp"]
    buf = bytearray(_CDR_HEADER)
    buf += _pack_iI(stamp["sec"], stamp["nanosec"])
    _put_string(buf, header["frame_id"])
    statuses = msg["status"]
    buf += b"\x00" * (-(len(buf) - 4) % 4)
    buf += _pack_I(len(statuses))
    for status in statuses:
        level = status["level"]
        if not 0 <= level <= 255:
            raise ValueError(f"level {level} does not fit a byte")
        buf.append(level)
        _put_string(buf, status["name"])
        _put_string(buf, status["message"])
        _put_string(buf, status["hardware_id"])
        values = status["values"]
        buf += b"\x00" * (-(len(buf) - 4) % 4)
        buf += _pack_I(len(values))
        for kv in values:
            _put_string(buf, kv["key"])
            _put_string(buf, kv["value"])
    return bytes(buf)


def generic_encoder(type_name: str, definition: str) -> Callable[[Any], bytes]:
    """The CDR encoder of any ros2msg ``definition`` (dicts, or objects such as rclpy
    messages with the fields as attributes).

    mcap_ros2 (0.6) has no public encoder factory: its own ``Writer`` builds encoders with
    the private ``mcap_ros2._dynamic.serialize_dynamic``, and that Writer cannot set the
    channel metadata rosbag2 needs (QoS).  This is the one place that uses it;
    ``test_private_apis.py::test_mcap_ros2_encoder`` fails loudly when mcap_ros2 changes it.
    """
    from mcap_ros2._dynamic import serialize_dynamic
    return serialize_dynamic(type_name, definition)[type_name]


#: type name -> fast encoder for dict messages (KeyError/TypeError/ValueError otherwise).
FAST_ENCODERS: dict[str, Callable[[dict], bytes]] = {
    FLOAT64: _encode_float64,
    STRING: _encode_string,
    DIAGNOSTIC_ARRAY: _encode_diagnostic_array,
}

# issue 9: the vibration chunks (std_msgs/Float32MultiArray, Float64MultiArray), additively
from chatter_monitor.recording.multiarray import register as _register_multiarray  # noqa: E402

_register_multiarray(SCHEMAS, TYPE_HASHES, FAST_ENCODERS)


__all__ = ["generic_encoder", "SCHEMAS", "TYPE_HASHES", "FAST_ENCODERS", "FLOAT64", "STRING", "DIAGNOSTIC_ARRAY", "STATUS_NAME", "DIAGNOSTIC_KEYS",
           "format_value", "parse_value", "time_msg", "float64", "string", "diagnostic_array"]
