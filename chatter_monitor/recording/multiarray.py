"""``std_msgs/msg/Float32MultiArray`` and ``Float64MultiArray``: fast CDR encoders for the
vibration chunks (issue 9).  No ROS import.

Registered into :data:`chatter_monitor.recording.schemas.FAST_ENCODERS` (additively) when
``schemas`` is imported (definitions and type hashes come from rosbags' type store there),
so the MCAP recorder writes the raw chunks like any other message.

Message dicts: ``{"layout": {"dim": [{"label": str, "size": int, "stride": int}],
"data_offset": int}, "data": sequence or numpy array}``.
"""

from __future__ import annotations

import struct

import numpy as np

FLOAT32_MULTI_ARRAY = "std_msgs/msg/Float32MultiArray"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"

_pack_I = struct.Struct("<I").pack
_pack_II = struct.Struct("<II").pack


def _pad(buf: bytearray, align: int) -> None:
    pad = -(len(buf) - 4) % align
    if pad:
        buf += b"\x00" * pad


def _encode(msg: dict, dtype: str, align: int) -> bytes:
    buf = bytearray(b"\x00\x01\x00\x00")
    layout = msg.get("layout") or {"dim": [], "data_offset": 0}
    dims = layout.get("dim", [])
    buf += _pack_I(len(dims))
    for d in dims:
        _pad(buf, 4)
        text = str(d["label"]).encode()
        buf += _pack_I(len(text) + 1)
        buf += text
        buf += b"\x00"
        _pad(buf, 4)
        buf += _pack_II(int(d["size"]), int(d["stride"]))
    _pad(buf, 4)
    buf += _pack_I(int(layout.get("data_offset", 0)))
    data = np.asarray(msg["data"], dtype=dtype)
    buf += _pack_I(data.size)
    if data.size:
        _pad(buf, align)
        buf += data.tobytes()
    return bytes(buf)


def encode_float32_multi_array(msg: dict) -> bytes:
    return _encode(msg, "<f4", 4)


def encode_float64_multi_array(msg: dict) -> bytes:
    return _encode(msg, "<f8", 8)


FAST_ENCODERS = {FLOAT32_MULTI_ARRAY: encode_float32_multi_array,
                 FLOAT64_MULTI_ARRAY: encode_float64_multi_array}


def chunk_message(samples, label: str = "samples") -> dict:
    """The documented chunk layout: one dimension ``label`` of size = stride = N, offset 0."""
    n = int(np.asarray(samples).size)
    return {"layout": {"dim": [{"label": label, "size": n, "stride": n}], "data_offset": 0},
            "data": samples}


def decode_multi_array(data: bytes, type_name: str = FLOAT32_MULTI_ARRAY) -> np.ndarray:
    """The ``data`` of a little- or big-endian CDR ``type_name`` message, as float64."""
    e = "<" if data[1] == 1 else ">"
    u32 = struct.Struct(e + "I")
    pos = 4
    (ndim,) = u32.unpack_from(data, pos)
    pos += 4
    for _ in range(ndim):
        pos += -(pos - 4) % 4
        (ln,) = u32.unpack_from(data, pos)
        pos += 4 + ln
        pos += -(pos - 4) % 4
        pos += 8
    pos += -(pos - 4) % 4
    pos += 4                                   # data_offset
    (count,) = u32.unpack_from(data, pos)
    pos += 4
    wide = type_name == FLOAT64_MULTI_ARRAY
    if count and wide:
        pos += -(pos - 4) % 8
    return np.frombuffer(data, dtype=e + ("f8" if wide else "f4"), count=count,
                         offset=pos).astype(float)


def register(encoders: dict) -> None:
    """Add the fast encoders (definitions and hashes come from rosbags' type store)."""
    for k, v in FAST_ENCODERS.items():
        encoders.setdefault(k, v)


__all__ = ["FLOAT32_MULTI_ARRAY", "FLOAT64_MULTI_ARRAY", "FAST_ENCODERS",
           "encode_float32_multi_array", "encode_float64_multi_array", "chunk_message",
           "decode_multi_array", "register"]
