"""The node publishes its outputs as bytes from the recorder's CDR encoders (ros/publish.py):
rclpy must decode those bytes to the very message, they must be as long as rclpy's own
serialization and equal to it except in alignment padding (ours is zero; rclpy's Fast CDR
leaves those bytes unset), for every output type, and a real DDS subscriber must receive
the message they encode."""

from __future__ import annotations

import math
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from chatter_monitor.monitor import outputs as O  # noqa: E402
from chatter_monitor.monitor.evaluator import Evaluator  # noqa: E402
from chatter_monitor.recording.schemas import FAST_ENCODERS  # noqa: E402
from synthetic_maps import make_map  # noqa: E402


def _outputs():
    ev = Evaluator(make_map())
    outs = O.Outputs("bar é 1", units=None)
    msgs = []
    for e in (ev.evaluate(1000.0, 0.1e-3, 5), ev.evaluate(1000.0, 9e-3, 1_700_000_000_123_456_789),
              ev.stale(7, detail="waiting for spindle_speed"), ev.evaluate(float("nan"), 1e-3, 8)):
        msgs += outs.evaluation(e, [("input", "separate"), ("odd length", "x" * 5)]).messages
    msgs.append(O.Output("/t", O.FLOAT64, O.float64(math.nan)))
    msgs.append(O.Output("/t", O.STRING, O.string("")))
    return msgs


@pytest.fixture(scope="module")
def publishers():
    from chatter_monitor.ros.publish import OutputPublishers
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=_domain())
    node = rclpy.create_node("raw_publish_test", context=ctx)
    try:
        yield node, OutputPublishers(node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _domain():
    from conftest import isolated_domain_id
    return isolated_domain_id(41)


def test_published_bytes_are_rclpy_serialization(publishers):
    _, pubs = publishers
    seen = set()
    for out in _outputs():
        msg = pubs.message(out)
        data = FAST_ENCODERS[out.type_name](out.message)
        theirs = serialize_message(msg)
        assert len(data) == len(theirs), out
        differ = [i for i, (a, b) in enumerate(zip(data, theirs)) if a != b]
        assert all(data[i] == 0 for i in differ), (out, differ)       # padding only
        back = deserialize_message(data, type(msg))
        assert back == msg or (out.type_name == O.FLOAT64 and math.isnan(back.data))
        seen.add(out.type_name)
    assert seen == {O.FLOAT64, O.STRING, O.DIAGNOSTIC_ARRAY}


def test_a_dds_subscriber_receives_the_published_bytes(publishers):
    node, pubs = publishers
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    got = []
    topic = pubs.names["status"]
    node.create_subscription(DiagnosticArray, topic, got.append, 10)
    ex = SingleThreadedExecutor(context=node.context)
    ex.add_node(node)
    status = next(o for o in _outputs() if o.type_name == O.DIAGNOSTIC_ARRAY)
    status = O.Output(topic, status.type_name, status.message)
    deadline = time.monotonic() + 10
    while not got and time.monotonic() < deadline:
        if pubs.by_role["status"].get_subscription_count():
            data = pubs.publish(status)
        ex.spin_once(timeout_sec=0.05)
    assert got, "nothing received"
    assert got[0] == pubs.message(status)
    assert deserialize_message(data, DiagnosticArray) == got[0]
    ex.remove_node(node)


def test_an_output_of_another_type_is_refused_not_sent_as_bytes(publishers):
    """Bytes carry no type: the publisher checks the Output's type against its own."""
    _, pubs = publishers
    with pytest.raises(TypeError, match="DiagnosticArray, not std_msgs/msg/String"):
        pubs.publish(O.Output(pubs.names["status"], O.STRING, O.string("x")))
    with pytest.raises(TypeError, match="String, not"):
        pubs.publish(O.Output(pubs.names["warning"], O.DIAGNOSTIC_ARRAY,
                              _outputs()[0].message))
