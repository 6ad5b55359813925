"""Recorders shared by the ROS node and the offline bag tools (no rclpy here).

- :mod:`.schemas`: ros2msg definitions and type hashes (rosbags' type store), fast CDR encoders.
- :mod:`.mcap_log`: :class:`McapRecorder` (rosbag2-compatible MCAP).
- :mod:`.mcap_read`: the truncation-tolerant :func:`read_messages` and the
  rosbag2 ``metadata.yaml`` writer.
- :mod:`.rerun_log`: :class:`RerunRecorder` (lobe diagram, operating point, series, warnings).

Import the submodule you need (using MCAP then does not import rerun).
"""
