"""The monitor as a managed (lifecycle) node: ``rclpy.lifecycle``.

=================  ===========================================================
transition         what the monitor does
=================  ===========================================================
(construction)     declares its parameters; nothing else, nothing published
configure          loads (or computes, with progress on the log) the map(s),
                   creates subscriptions, publishers, services and the
                   recorders (the MCAP file is opened); publishes nothing
activate           starts evaluating: inputs are evaluated and every output
                   published; the first /diagnostics goes out at once
deactivate         stops evaluating and publishing (inputs are ignored); the
                   recordings stay open, so a later activate continues the
                   same files
cleanup            finalises the recordings (MCAP footer, ``metadata.yaml``)
                   and removes everything configure created
shutdown           finalises the recordings (from any state)
=================  ===========================================================

A failing configure (bad parameter, no usable map) returns FAILURE with the
reason on the log and leaves the node unconfigured, so the lifecycle manager
can retry after fixing the parameters.  Start it with
``chatter-monitor node --managed`` or ``ros2 run chatter_monitor monitor_managed``,
then drive it with the lifecycle services (``ros2 lifecycle set
/chatter_monitor configure`` / ``activate``, or a lifecycle manager).
"""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from chatter_monitor.core.errors import ChatterMonitorError
from chatter_monitor.ros.monitor_node import NODE_NAME, MonitorCore


class ManagedMonitorNode(MonitorCore, LifecycleNode):
    """The monitor with the managed-node life cycle (see the module docstring)."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        self._declare()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self._closed = False
            self._configure()
        except ChatterMonitorError as exc:
            self.get_logger().error(f"configure failed: {' '.join(str(exc).split())}")
            self._undo_configure()
            return TransitionCallbackReturn.FAILURE
        except Exception as exc:
            self.get_logger().error(f"configure failed: {type(exc).__name__}: {exc}")
            self._undo_configure()
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def _undo_configure(self) -> None:
        try:
            self.configured = True       # whatever was created goes
            self._cleanup()
        except Exception:
            pass
        self.configured = False

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._activate()
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._deactivate()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._cleanup()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._cleanup()
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self):
        self.close()
        return super().destroy_node()


__all__ = ["ManagedMonitorNode"]
