"""``std_msgs/msg/Float32MultiArray`` and ``Float64MultiArray``: definitions, type hashes
and fast CDR encoders for the vibration chunks (issue 9).  No ROS import.

Registered into :data:`chatter_monitor.recording.schemas.SCHEMAS`,
``TYPE_HASHES`` and ``FAST_ENCODERS`` (additively) when ``schemas`` is imported,
so the MCAP recorder writes the raw chunks like any other message.

Message dicts: ``{"layout": {"dim": [{"label": str, "size": int, "stride": int}],
"data_offset": int}, "data": sequence or numpy array}``.  The texts are the Jazzy
``std_msgs`` ``.msg`` files, comments included (rosbag2 stores them so).
"""

from __future__ import annotations

import struct

import numpy as np

SEPARATOR = "=" * 80
FLOAT32_MULTI_ARRAY = "std_msgs/msg/Float32MultiArray"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"

_HEAD = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.
"""

_ARRAY = _HEAD + """
# Please look at the MultiArrayLayout message definition for
# documentation on all multiarrays.

MultiArrayLayout  layout        # specification of data layout
{kind}[]         data          # array of data
"""

_LAYOUT = _HEAD + """
# The multiarray declares a generic multi-dimensional array of a
# particular data type.  Dimensions are ordered from outer most
# to inner most.
#
# Accessors should ALWAYS be written in terms of dimension stride
# and specified outer-most dimension first.
#
# multiarray(i,j,k) = data[data_offset + dim_stride[1]*i + dim_stride[2]*j + k]
#
# A standard, 3-channel 640x480 image with interleaved color channels
# would be specified as:
#
# dim[0].label  = "height"
# dim[0].size   = 480
# dim[0].stride = 3*640*480 = 921600  (note dim[0] stride is just size of image)
# dim[1].label  = "width"
# dim[1].size   = 640
# dim[1].stride = 3*640 = 1920
# dim[2].label  = "channel"
# dim[2].size   = 3
# dim[2].stride = 3
#
# multiarray(i,j,k) refers to the ith row, jth column, and kth channel.

MultiArrayDimension[] dim # Array of dimension properties
uint32 data_offset        # padding bytes at front of data
"""

_DIMENSION = _HEAD + """
string label   # label of given dimension
uint32 size    # size of given dimension (in type units)
uint32 stride  # stride of given dimension
"""


def _concatenate(own: str, deps: list[tuple[str, str]]) -> str:
    parts = [own.rstrip("\n")]
    for name, text in deps:
        parts.append(f"{SEPARATOR}\nMSG: {name}\n{text.rstrip(chr(10))}")
    return "\n".join(parts) + "\n"


SCHEMAS = {
    name: _concatenate(_ARRAY.format(kind=kind), [("std_msgs/MultiArrayLayout", _LAYOUT),
                                                  ("std_msgs/MultiArrayDimension", _DIMENSION)])
    for name, kind in ((FLOAT32_MULTI_ARRAY, "float32"), (FLOAT64_MULTI_ARRAY, "float64"))
}
TYPE_HASHES = {
    FLOAT32_MULTI_ARRAY: "RIHS01_0599f6f85b4bfca379873a0b4375a0aca022156bd2d7021275d116ed1fa8bfe0",
    FLOAT64_MULTI_ARRAY: "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f",
}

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


def register(schemas: dict, hashes: dict, encoders: dict) -> None:
    for table, own in ((schemas, SCHEMAS), (hashes, TYPE_HASHES), (encoders, FAST_ENCODERS)):
        for k, v in own.items():
            table.setdefault(k, v)


__all__ = ["FLOAT32_MULTI_ARRAY", "FLOAT64_MULTI_ARRAY", "SCHEMAS", "TYPE_HASHES", "FAST_ENCODERS",
           "encode_float32_multi_array", "encode_float64_multi_array", "chunk_message",
           "decode_multi_array", "register"]
