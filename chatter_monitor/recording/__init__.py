"""Recorders shared by the ROS node and the offline bag tools (no rclpy here).

- :mod:`.schemas`: ros2msg definitions and message builders (DiagnosticArray, Float64, String).
- :mod:`.mcap_log`: :class:`McapRecorder` (rosbag2-compatible MCAP).
- :mod:`.mcap_read`: the truncation-tolerant :func:`read_messages` and the
  rosbag2 ``metadata.yaml`` writer.
- :mod:`.rerun_log`: :class:`RerunRecorder` (lobe diagram, operating point, series, warnings).

The submodules are imported lazily so that using MCAP does not import rerun.
"""

from __future__ import annotations

__all__ = ["McapRecorder", "read_messages", "RerunRecorder", "SCHEMAS"]


def __getattr__(name: str):
    if name == "McapRecorder":
        from chatter_monitor.recording.mcap_log import McapRecorder
        return McapRecorder
    if name == "read_messages":
        from chatter_monitor.recording.mcap_read import read_messages
        return read_messages
    if name == "RerunRecorder":
        from chatter_monitor.recording.rerun_log import RerunRecorder
        return RerunRecorder
    if name == "SCHEMAS":
        from chatter_monitor.recording.schemas import SCHEMAS
        return SCHEMAS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
