"""ROS 2 message definitions and type hashes (from rosbags' Jazzy type store) and the fast
CDR encoders of the recorded types.

:data:`SCHEMAS` (type name -> ``ros2msg`` text in rosbag2's concatenated form: the type's
fields, then for each dependency a line of 80 ``=``, ``MSG: pkg/Type`` and its fields) and
:data:`TYPE_HASHES` (type name -> RIHS01 hash, REP 2011) are computed on first use from
rosbags' ROS 2 Jazzy type store, which holds std_msgs, diagnostic_msgs, sensor_msgs,
geometry_msgs, ...: the same source as the bag writer (:mod:`chatter_monitor.bags.rosbag2`),
so recordings and bags carry the same definitions.  A type the store does not know can be
added with ``McapRecorder.register_schema``.

Messages are plain dicts built by :mod:`chatter_monitor.monitor.outputs`
(the mcap_ros2 encoder also accepts any object with the same attributes, e.g.
an rclpy message).  No ROS import here.
"""

from __future__ import annotations

import struct
from functools import lru_cache
from typing import Any, Callable

# the message builders and type names live with the fan-out (re-exported here)
from chatter_monitor.monitor.outputs import (DIAGNOSTIC_ARRAY, DIAGNOSTIC_KEYS, FLOAT64,  # noqa: F401
                                             STATUS_NAME, STRING, diagnostic_array, float64,
                                             format_value, parse_value, string, time_msg)

SEPARATOR = "=" * 80


@lru_cache(maxsize=1)
def typestore():
    """rosbags' ROS 2 Jazzy type store (loaded once, ~0.1 s)."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


class _FromTypestore(dict):
    """type name -> value computed on first use from :func:`typestore`; ``in`` is true for
    every type the store knows or that was added; KeyError for any other name."""

    def __init__(self, compute: Callable[[str], str]):
        super().__init__()
        self._compute = compute

    def __missing__(self, type_name: str) -> str:
        if type_name not in typestore().types:
            raise KeyError(type_name)
        value = self[type_name] = self._compute(type_name)
        return value

    def __contains__(self, type_name: object) -> bool:
        return dict.__contains__(self, type_name) or type_name in typestore().types

    def get(self, type_name: str, default: Any = None) -> Any:
        try:
            return self[type_name]
        except KeyError:
            return default


#: ROS 2 type name -> ros2msg definition text (with dependencies), as rosbag2 stores it.
SCHEMAS: dict[str, str] = _FromTypestore(lambda t: typestore().generate_msgdef(t, ros_version=2)[0])
#: ROS 2 type name -> RIHS01 type hash (rosbag2's ``topic_type_hash``).
TYPE_HASHES: dict[str, str] = _FromTypestore(lambda t: typestore().hash_rihs01(t))


# ------------------------------------------------------------------ fast CDR
# Hand-written little-endian XCDR1 encoders for the three types, for dict
# messages as built by monitor/outputs (what the recorders write at up to 1 kHz).
# Byte-identical to mcap_ros2's generic encoder (test_mcap_log); measured by
# test/benchmarks/bench_cdr.py: 3x (DiagnosticArray) to 12x (Float64) faster per
# message than mcap_ros2, 1.6x per input update, 8 % of evaluate-bag's CPU.
# Anything else goes through generic_encoder.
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


_ZEROS = (b"", b"\x00", b"\x00\x00", b"\x00\x00\x00")
_LEVELS = [bytes([level]) for level in range(256)]
_CONSTANT_STRINGS: dict[str, bytes] = {}       # keys, names, hardware ids: encoded once


def _cdr_string(text: str) -> bytes:
    """uint32 length (with the NUL) + UTF-8 + NUL, unaligned."""
    data = text.encode()
    return _pack_I(len(data) + 1) + data + b"\x00"


def _constant_string(text: str) -> bytes:
    data = _CONSTANT_STRINGS.get(text)
    if data is None:
        if len(_CONSTANT_STRINGS) > 4096:       # bounded: only a handful ever repeat
            _CONSTANT_STRINGS.clear()
        data = _CONSTANT_STRINGS[text] = _cdr_string(text)
    return data


def _encode_diagnostic_array(msg: dict) -> bytes:
    # parts joined once; ``pos`` is the offset after the encapsulation header, which
    # CDR aligns to (every string starts at a multiple of 4, a level byte anywhere)
    header = msg["header"]
    stamp = header["stamp"]
    frame = _cdr_string(header["frame_id"])
    statuses = msg["status"]
    pos = 8 + len(frame)
    pad = -pos % 4
    out = [_CDR_HEADER, _pack_iI(stamp["sec"], stamp["nanosec"]), frame, _ZEROS[pad],
           _pack_I(len(statuses))]
    pos += pad + 4
    append = out.append
    for status in statuses:
        level = status["level"]
        if not 0 <= level <= 255:
            raise ValueError(f"level {level} does not fit a byte")
        append(_LEVELS[level])
        pos += 1
        for text in (_constant_string(status["name"]), _cdr_string(status["message"]),
                     _constant_string(status["hardware_id"])):
            pad = -pos % 4
            append(_ZEROS[pad])
            append(text)
            pos += pad + len(text)
        values = status["values"]
        pad = -pos % 4
        append(_ZEROS[pad])
        append(_pack_I(len(values)))
        pos += pad + 4
        for kv in values:
            key = _constant_string(kv["key"])
            pad = -pos % 4
            append(_ZEROS[pad])
            append(key)
            pos += pad + len(key)          # a key ends anywhere: its value aligns again
            value = kv["value"].encode()
            pad = -pos % 4
            append(_ZEROS[pad])
            append(_pack_I(len(value) + 1))
            append(value)
            append(b"\x00")
            pos += pad + 5 + len(value)
    return b"".join(out)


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

_register_multiarray(FAST_ENCODERS)


__all__ = ["generic_encoder", "SCHEMAS", "TYPE_HASHES", "FAST_ENCODERS", "FLOAT64", "STRING", "DIAGNOSTIC_ARRAY", "STATUS_NAME", "DIAGNOSTIC_KEYS",
           "format_value", "parse_value", "time_msg", "float64", "string", "diagnostic_array"]
