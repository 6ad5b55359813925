"""rclpy side of :mod:`chatter_monitor.monitor.outputs`: QoS profiles and publishers.

:class:`OutputPublishers` creates one publisher per output role of
:data:`~chatter_monitor.monitor.outputs.TOPICS` (name, type and QoS from that
table) and publishes :class:`~chatter_monitor.monitor.outputs.Output` dicts
serialized by the recorder's CDR encoders (:meth:`OutputPublishers.publish`):
rclpy publishes bytes as they are, and the recording stores the same bytes.

Event handlers: rclpy gives every publisher and subscription two default QoS
event handlers (incompatible QoS, incompatible type), each a waitable that
the executor polls on every wake-up: 20 on the node, now 6 (the inputs' own
handler and rclpy's /parameter_events publisher); a self-publish round trip
through the executor went 168 -> 125 us (a bare node: 95 us).  The output publishers therefore carry none
(:func:`quiet_publisher_events`: a subscriber that asks for incompatible QoS
is told on its own side, by its own default handler); the input
subscriptions keep the incompatible-QoS handler that the node reports on its
STALE status, while wrong-type publishers are found by the node's once-a-
second graph check.
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, Header, String

from chatter_monitor.monitor import outputs as O
from chatter_monitor.recording.schemas import FAST_ENCODERS

MESSAGE_TYPES = {O.FLOAT64: Float64, O.STRING: String, O.DIAGNOSTIC_ARRAY: DiagnosticArray}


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

    def publish(self, out: O.Output) -> bytes:
        """Publish ``out`` serialized by the recorder's own CDR encoder (rclpy decodes it to
        the same message: test_publish_raw.py) and return those bytes, so that the recording does not
        encode it again.  Publishing bytes skips rclpy's conversion of a Python message into
        its C struct: a 16-key status 34 -> 20 us, encoding included (a Float64 8 -> 3 us)."""
        pub = self._pubs[out.topic]
        if MESSAGE_TYPES[out.type_name] is not pub.msg_type:   # bytes carry no type
            raise TypeError(f"{out.topic}: publishes {pub.msg_type.__name__}, not {out.type_name}")
        data = FAST_ENCODERS[out.type_name](out.message)
        pub.publish(data)
        return data

    def publish_bytes(self, topic: str, data: bytes) -> None:
        """Publish an already serialized message (e.g. the status on /diagnostics too)."""
        self._pubs[topic].publish(data)

    def message(self, out: O.Output):
        """``out`` as an rclpy message object (what a subscriber receives)."""
        m = out.message
        if out.type_name == O.FLOAT64:
            return Float64(data=m["data"])
        if out.type_name == O.STRING:
            return String(data=m["data"])
        return DiagnosticArray(
            header=Header(stamp=Time(sec=m["header"]["stamp"]["sec"],
                                     nanosec=m["header"]["stamp"]["nanosec"]),
                          frame_id=m["header"]["frame_id"]),
            status=[DiagnosticStatus(level=bytes([s["level"]]), name=s["name"],
                                     message=s["message"], hardware_id=s["hardware_id"],
                                     values=[KeyValue(key=kv["key"], value=kv["value"])
                                             for kv in s["values"]])
                    for s in m["status"]])
