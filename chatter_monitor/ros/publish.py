"""rclpy side of :mod:`chatter_monitor.monitor.outputs`: QoS profiles and publishers.

:class:`OutputPublishers` creates one publisher per output role of
:data:`~chatter_monitor.monitor.outputs.TOPICS` (name, type and QoS from that
table) and publishes :class:`~chatter_monitor.monitor.outputs.Output` dicts,
copying them into message objects it reuses (one per topic and status layout)
so that a 1 kHz input stream does not build eight ``KeyValue`` objects per
status.

Event handlers: rclpy gives every publisher and subscription two default QoS
event handlers (incompatible QoS, incompatible type), each a waitable that
the executor polls on every wake-up.  With the node's eight publishers and
five inputs that was 24 waitables, and the executor's wait-set rebuild cost
about 75 us per input at 1 kHz (test/benchmarks/bench_node_latency.py,
``--wait-cost``).  The output publishers therefore carry none
(:func:`quiet_publisher_events`: a subscriber that asks for incompatible QoS
is told on its own side, by its own default handler); the input
subscriptions keep the incompatible-QoS handler that the node reports on its
STALE status, while wrong-type publishers are found by the node's once-a-
second graph check.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, String

from chatter_monitor.monitor import outputs as O

MESSAGE_TYPES = {O.FLOAT64: Float64, O.STRING: String, O.DIAGNOSTIC_ARRAY: DiagnosticArray}
_LEVEL_BYTES = [bytes([level]) for level in range(4)]


def quiet_publisher_events() -> PublisherEventCallbacks:
    """No QoS event handler on an output publisher (see the module docstring)."""
    return PublisherEventCallbacks(use_default_callbacks=False)


def qos_profile(qos: O.Qos, reliability: str | None = None) -> QoSProfile:
    """The rclpy QoSProfile of ``qos`` (``reliability`` overrides its reliability)."""
    reliability = reliability or qos.reliability
    return QoSProfile(
        reliability=ReliabilityPolicy.BEST_EFFORT if reliability == "best_effort"
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if qos.durability == "transient_local"
        else DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_ALL if qos.history == "keep_all" else HistoryPolicy.KEEP_LAST,
        depth=qos.depth)


class OutputPublishers:
    """The node's output publishers; :attr:`names` are their resolved topic names by role."""

    def __init__(self, node):
        self._pubs = {}
        self.names: dict[str, str] = {}
        self.by_role = {}                 # role -> rclpy Publisher
        for role in O.OUTPUT_ROLES:
            t = O.BY_ROLE[role]
            pub = node.create_publisher(MESSAGE_TYPES[t.type_name], t.name, qos_profile(t.qos),
                                        event_callbacks=quiet_publisher_events())
            self.names[role] = pub.topic_name
            self.by_role[role] = pub
            self._pubs[pub.topic_name] = pub
        self._cache: dict[tuple, object] = {}

    def publish(self, out: O.Output) -> None:
        self._pubs[out.topic].publish(self._message(out))

    def _message(self, out: O.Output):
        m = out.message
        if out.type_name == O.FLOAT64:
            msg = self._cache.get(out.topic) or self._cache.setdefault(out.topic, Float64())
            msg.data = m["data"]
            return msg
        if out.type_name == O.STRING:
            return String(data=m["data"])
        statuses = m["status"]
        layout = (out.topic, tuple((s["name"], tuple(kv["key"] for kv in s["values"]))
                                   for s in statuses))
        msg = self._cache.get(layout)
        if msg is None:
            msg = DiagnosticArray(status=[
                DiagnosticStatus(name=s["name"], values=[KeyValue(key=kv["key"])
                                                         for kv in s["values"]])
                for s in statuses])
            self._cache[layout] = msg
        stamp = m["header"]["stamp"]
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp["sec"], stamp["nanosec"]
        msg.header.frame_id = m["header"]["frame_id"]
        for status, s in zip(msg.status, statuses):
            status.level = _LEVEL_BYTES[s["level"]]
            status.message = s["message"]
            status.hardware_id = s["hardware_id"]
            for kv, item in zip(status.values, s["values"]):
                kv.value = item["value"]
        return msg


__all__ = ["MESSAGE_TYPES", "qos_profile", "OutputPublishers"]
