"""Names the node gives its diagnostics, as ``diagnostic_updater`` does (no rclpy here).

``diagnostic_updater`` names every status ``<node>: <task>`` where ``<node>``
is the node's fully qualified name without its leading slash, so two
monitors on one aggregator never collide once they are namespaced or
renamed::

    /chatter_monitor                      -> "chatter_monitor: cutting stability"
    /cell_a/spindle_1/chatter_monitor     -> "cell_a/spindle_1/chatter_monitor: cutting stability"

The default ``hardware_id`` is the same qualified name: it identifies the
spindle (namespace) and cell of the monitored bar.
"""

from __future__ import annotations

STABILITY_TASK = "cutting stability"
RECORDING_TASK = "recording"


def status_name(fully_qualified_name: str, task: str) -> str:
    """``<fully qualified node name without the leading '/'>: <task>``."""
    return f"{fully_qualified_name.lstrip('/')}: {task}"


def default_hardware_id(fully_qualified_name: str) -> str:
    """The hardware_id when the parameter is empty: the node's qualified name."""
    return fully_qualified_name.lstrip("/") or "chatter_monitor"


__all__ = ["STABILITY_TASK", "RECORDING_TASK", "status_name", "default_hardware_id"]
