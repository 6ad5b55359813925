"""Test bags as the node records them (small MCAP chunks), for truncation tests.

The bundled bags are written by rosbags' writer in one 1 MiB chunk, so a cut
copy of one has no complete chunk left; a recording made by the node
(McapRecorder, 64 KiB chunks and a chunk a second) is what gets cut in real
life.  :func:`recorded_copy` re-records a bag's messages that way.
"""

from __future__ import annotations

from pathlib import Path

from chatter_monitor.bags import rosbag2
from chatter_monitor.recording.mcap_log import McapRecorder
from chatter_monitor.recording.mcap_read import write_rosbag2_metadata


def recorded_copy(src: Path, dst: Path, chunk_size: int = 4096) -> Path:
    """``dst``: a bag with ``src``'s Float64 messages recorded by McapRecorder; returns its .mcap."""
    info = rosbag2.open_bag(src)
    rec = McapRecorder(dst, prefix=dst.name, chunk_size=chunk_size, chunk_interval_s=None,
                       clock_ns=lambda: info.starting_time_ns)
    for m in rosbag2.BagReader(info).messages():
        rec.write(m.topic, m.type, {"data": rosbag2.decode_float64(m.data)}, m.log_time_ns)
    rec.close()
    write_rosbag2_metadata(dst)
    (mcap,) = rec.paths
    return mcap
