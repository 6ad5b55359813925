"""Issue 11 in-process: the monitor as a good ROS 2 citizen in a cell (real rclpy, real DDS).

Diagnostics rate and names, namespaces, sim time, input types, the combined
input and pairing, speed override, tool changes, services and the lifecycle.
Numbers come from the hand-built map of ``synthetic_maps`` (lobe from 1 mm at
500 rad/s, pocket to 3 mm at 1000-1200 rad/s, threshold 1800 rad/s); a second
map for tool changes is the same grid with the lobe from 2 mm.
"""

from __future__ import annotations

import contextlib
import json
import os
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from conftest import isolated_domain_id  # noqa: E402
from geometry_msgs.msg import Vector3Stamped  # noqa: E402
from rcl_interfaces.srv import SetParametersAtomically  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64, Int32, String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from chatter_monitor.stability.stability_map import StabilityMap  # noqa: E402

from ros_harness import MM, Harness, wait_for  # noqa: E402
from synthetic_maps import make_map  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def context():
    os.environ["ROS_DOMAIN_ID"] = str(isolated_domain_id(12))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def deep_map() -> StabilityMap:
    """Tool 2: the lobe starts at 2 mm everywhere below the threshold."""
    speeds = np.arange(100.0, 2001.0, 100.0)
    return StabilityMap(speeds=speeds, depth_max=5 * MM, system_threshold=1800.0,
                        intervals=[[[2 * MM, 5 * MM]]] * len(speeds), config_hash="deep")


@pytest.fixture(scope="module")
def maps(tmp_path_factory):
    d = tmp_path_factory.mktemp("maps")
    make_map().save(d / "a.json")
    deep_map().save(d / "b.json")
    (d / "tools.yaml").write_text("default_tool: 1\ntools:\n  1: {stability_map: a.json}\n"
                                  "  2: {stability_map: b.json, name: deep}\n")
    return d


@pytest.fixture
def make(context, maps):
    made = []

    def factory(**kw):
        h = Harness(context, maps / "a.json", **kw)
        made.append(h)
        return h
    yield factory
    for h in made:
        h.close()


def param(name, value):
    return Parameter(name, value=value).to_parameter_msg()


# --------------------------------------------------------------------------- diagnostics
def test_diagnostics_at_the_period_and_at_once_on_a_change(make):
    h = make(diagnostics_period_s=0.5)
    h.send(speed=500.0, depth=0.3 * MM)
    first = wait_for(lambda: [d for d in h.diagnostics if d.verdict == "stable"],
                     what="stable on /diagnostics")[0]
    n_status, n_diag = len(h.stability), len(h.diagnostics)
    t0 = time.monotonic()
    n_inputs = h.monitor.input_count
    for i in range(200):                           # 200 inputs, verdict unchanged
        h.pub_depth.publish(Float64(data=(0.3 + 1e-4 * i) * MM))
    # (a burst: evaluated keep-latest, issue 13 -- the newest input is always evaluated)
    # (and its ~/status received: skipped inputs have none, so until the newest one's has
    # arrived the next send() could take it for its own -- a race seen under CPU load)
    newest = (0.3 + 1e-4 * 199) * MM
    wait_for(lambda: h.monitor.input_count >= n_inputs + 200 and not h.monitor.keep_latest.due()
             and len(h.stability) > n_status
             and h.stability[-1].number("depth_of_cut_m") == pytest.approx(newest, rel=1e-9),
             what="200 inputs taken, the newest evaluated and its status received")
    elapsed = time.monotonic() - t0
    periodic = h.diagnostics[n_diag:]
    assert all(d.verdict == "stable" for d in periodic)
    assert len(periodic) <= elapsed / 0.5 + 2          # the period, not one per input
    # a change of verdict goes out at once: the /diagnostics status IS that evaluation
    s = h.send(depth=2.0 * MM)
    d = wait_for(lambda: [x for x in h.diagnostics if x.verdict == "chatter"], what="chatter")[0]
    assert d.stamp_ns == s.stamp_ns and d.level == 2
    assert first.name == "chatter_monitor: cutting stability"


def test_namespaced_monitor_names_its_statuses_and_topics(make):
    h = make(namespace="/cell_a/spindle_1")
    s = h.send(speed=500.0, depth=0.3 * MM)
    assert s.name == "cell_a/spindle_1/chatter_monitor: cutting stability"
    assert s.hardware_id == "cell_a/spindle_1/chatter_monitor"
    assert h.monitor._sub_speed.topic_name == "/cell_a/spindle_1/spindle_speed"
    rec = wait_for(lambda: h.recording, what="recording status")[-1]
    assert rec.name == "cell_a/spindle_1/chatter_monitor: recording"


# --------------------------------------------------------------------------- input types
@pytest.mark.parametrize("kind, msg, expected", [
    ("float32", None, 500.0),
    ("int32", Int32(data=500), 500.0),
    ("joint_state", JointState(name=["x", "spindle"], velocity=[0.0, 500.0]), 500.0),
])
def test_speed_message_types(make, kind, msg, expected):
    from std_msgs.msg import Float32
    msg = Float32(data=500.0) if msg is None else msg
    h = make(speed_message_type=kind, speed_unit="rad_s", speed_msg_class=type(msg))
    pub = h.pub_speed
    h.send(depth=0.3 * MM)
    s = h.publish_and_wait(pub, msg)
    assert s.verdict == "stable" and s.number("spindle_speed_rad_s") == pytest.approx(expected)
    if kind == "joint_state":          # a JointState without the joint is an input error
        s = h.publish_and_wait(pub, JointState(name=["x"], velocity=[1.0]))
        assert s.verdict == "invalid_input" and "no joint 'spindle'" in s.message


def test_publisher_of_another_type_is_named_on_stale(make):
    from std_msgs.msg import Float32
    h = make(speed_message_type="float32", speed_msg_class=Float32)
    other = rclpy.Context()                  # another participant: a topic has one type in each
    rclpy.init(context=other)
    try:
        bridge = rclpy.create_node("cnc_bridge", context=other)
        bridge.create_publisher(String, "/spindle_speed", 10)
        h.pub_depth.publish(Float64(data=0.3 * MM))
        st = wait_for(lambda: [d for d in h.diagnostics if "/cnc_bridge (" in d.message],
                      timeout=8, what="wrong-type publisher named on /diagnostics")[-1]
        assert st.verdict == "stale" and "waiting for spindle_speed" in st.message
        assert "/cnc_bridge (std_msgs/msg/String)" in st.message
        assert "expected std_msgs/msg/Float32 (speed_message_type float32)" in st.message
        bridge.destroy_node()
    finally:
        rclpy.try_shutdown(context=other)


# --------------------------------------------------------------------------- pairing, override
def test_operating_point_is_paired_and_plain_topics_report_the_other_age(make):
    h = make(pairing_window_s=0.05)
    pub = h.publisher(Vector3Stamped, "operating_point")
    msg = Vector3Stamped()
    msg.vector.x, msg.vector.y = 500.0, 2.0 * MM
    s = h.publish_and_wait(pub, msg)
    assert s.verdict == "chatter" and s.values["input"] == "operating_point"
    assert s.values["paired"] == "true" and s.number("other_input_age_s") == 0.0
    h.send(speed=500.0)
    t_speed = time.monotonic()
    wait_for(lambda: time.monotonic() - t_speed > 0.2, what="0.2 s")   # the other input ages
    s = h.send(depth=0.3 * MM)
    assert s.values["input"] == "separate" and s.values["paired"] == "false"
    assert 0.2 <= s.number("other_input_age_s") < 5.0


def test_an_input_taken_from_a_backlog_is_paired_with_the_other_as_it_was_then(make):
    """The executor takes the two topics in turn, one message each: when it falls behind
    (blocked here for 1 s while a speed ramp and two depths are published), the speeds
    still queued after the depth queue has emptied arrive beside a depth published
    later, and the later depth beside speeds published before it.  Each input is
    evaluated with the other as published at or before it (by the publishers' source
    times), in publication order, and other_input_age_s says how far apart they were."""
    h = make(pairing_window_s=0.05)
    h.send(speed=300.0, depth=0.2 * MM)
    gate, blocked = threading.Event(), threading.Event()

    def block():
        timer.cancel()
        blocked.set()
        gate.wait(10.0)
    timer = h.tester.create_timer(0.001, block)
    try:
        assert blocked.wait(5.0), "the executor never ran the blocking timer"
        n_before, base = len(h.stability), h.monitor.input_count
        sent = []                                  # (what, value, monotonic time)
        for k, speed in enumerate((310.0, 320.0, 330.0, 340.0, 350.0, 360.0)):
            h.pub_speed.publish(Float64(data=speed))
            sent.append(("speed", speed, time.monotonic()))
            if k in (0, 3):                        # depths beside the first and fourth speed
                depth = (0.3 if k == 0 else 0.4) * MM
                h.pub_depth.publish(Float64(data=depth))
                sent.append(("depth", depth, time.monotonic()))
            time.sleep(0.08)
    finally:
        gate.set()
    wait_for(lambda: h.monitor.input_count >= base + 8, what="the backlog taken")
    wait_for(lambda: len(h.stability) >= n_before + 8, what="its evaluations")
    statuses = h.stability[n_before:n_before + 8]

    def published_depth_at(speed):
        t = next(ts for what, v, ts in sent if what == "speed" and v == speed)
        return [v for what, v, ts in sent if what == "depth" and ts <= t][-1]
    for speed in (320.0, 330.0, 350.0, 360.0):
        st = next(s for s in statuses if s.number("spindle_speed_rad_s") == pytest.approx(speed))
        assert st.number("depth_of_cut_m") == pytest.approx(published_depth_at(speed)), \
            (speed, [(s.number("spindle_speed_rad_s"), s.number("depth_of_cut_m"))
                     for s in statuses])
        assert 0.0 <= st.number("other_input_age_s") < 0.5
    # ... and the depths too: each is evaluated after the speeds published before it were
    # taken out of their reader (monitor/merge.py), so every evaluation is that of the
    # messages in their publication order, in that order
    speed = depth = None
    expected = []
    for what, v, _ in sent:
        speed, depth = (v, depth) if what == "speed" else (speed, v)
        expected.append((speed, pytest.approx(depth if depth is not None else 0.2 * MM)))
    assert [(s.number("spindle_speed_rad_s"), s.number("depth_of_cut_m"))
            for s in statuses] == expected


def test_the_newest_input_after_a_skipped_backlog_is_evaluated_paired(context, maps):
    """Under overload the node skips inputs queued behind its last evaluation and leaves
    the newest to the housekeeping timer; that evaluation, too, pairs the input with the
    other as it was when it was published (a node not spun: its callbacks called with
    the message info rclpy gives, so the backlog is exact)."""
    from chatter_monitor.ros.monitor_node import MonitorNode
    node = MonitorNode(context=context, parameter_overrides=[
        Parameter("stability_map", value=str(maps / "a.json")),
        Parameter("stale_timeout_s", value=5.0), Parameter("display_speed_unit", value="rad_s"),
        Parameter("pairing_window_s", value=0.05)])
    try:
        def info(source_s, received_ns):
            return {"source_timestamp": int(source_s * 1e9), "received_timestamp": received_ns,
                    "publication_sequence_number": 0}
        t0 = time.time()
        node._on_depth(Float64(data=0.3 * MM), info(t0, time.time_ns()))
        node._on_depth(Float64(data=0.4 * MM), info(t0 + 0.5, time.time_ns()))
        # speeds from a backlog (received 1 s ago, behind the last evaluation), published
        # after the first depth and before the second
        old = time.time_ns() - 1_000_000_000
        start, k = time.monotonic(), 0
        while k < 2000 and not (node.keep_latest.pending and time.monotonic() - start > 0.15):
            node._on_speed(Float64(data=300.0 + 0.01 * k), info(t0 + 0.01 + 1e-4 * k, old))
            k += 1
            time.sleep(0.0002)
        assert node.keep_latest.pending and node.keep_latest.skipped > 0, k
        node._on_housekeeping()
        ev = node.evaluation
        assert ev.spindle_speed_rad_s == pytest.approx(300.0 + 0.01 * (k - 1))
        assert ev.depth_of_cut_m == pytest.approx(0.3 * MM)     # not the later 0.4 mm
        assert not node.keep_latest.pending
    finally:
        node.destroy_node()


def _matched_publishers(node, feeder):
    """Publishers of the two plain inputs on ``feeder``, once the (not spun) node's
    readers have matched them."""
    pub_speed = feeder.create_publisher(Float64, "spindle_speed", 1000)
    pub_depth = feeder.create_publisher(Float64, "depth_of_cut", 10)
    wait_for(lambda: node._sub_speed.get_publisher_count() == 1
             and node._sub_depth.get_publisher_count() == 1, what="discovery")
    return pub_speed, pub_depth


def _deliver(node, name):
    """What the executor does: the next message of input ``name`` from the node's reader
    (waiting for it to arrive) handed to the merge."""
    from chatter_monitor.ros.monitor_node import _take
    sub = node._sub_speed if name == "spindle_speed" else node._sub_depth
    got = []
    wait_for(lambda: got.append(_take(sub)) or got[-1] is not None, what=name)
    node._merge.arrived(name, *got[-1])


def test_a_fresh_depth_beside_a_speed_backlog_longer_than_the_budget_goes_after_it(context, maps):
    """The merge on the node's real readers (a node not spun, so the backlog is exact): 100
    speeds wait in the speed reader when the executor delivers a depth published after
    the first 60 of them.  The depth is evaluated after those 60 and before the other 40,
    with the 60th speed, although one call hands on at most 32 inputs (the rest follows
    in the next calls: the executor's next delivery, the housekeeping timer)."""
    from chatter_monitor.ros.monitor_node import MonitorNode, _take
    node = MonitorNode(context=context, parameter_overrides=[
        Parameter("stability_map", value=str(maps / "a.json")),
        Parameter("stale_timeout_s", value=5.0), Parameter("display_speed_unit", value="rad_s")])
    feeder = rclpy.create_node("backlog_feeder", context=context)
    try:
        node.keep_latest.sustain_ns = 10**12          # evaluate every input (no overload rule)
        evaluated = []
        emit = node._emit

        def record(ev, **kw):
            evaluated.append((ev.spindle_speed_rad_s, pytest.approx(ev.depth_of_cut_m)))
            emit(ev, **kw)
        node._emit = record
        pub_speed, pub_depth = _matched_publishers(node, feeder)
        pub_depth.publish(Float64(data=0.2 * MM))
        _deliver(node, "depth_of_cut")
        for k in range(100):
            pub_speed.publish(Float64(data=300.0 + k))
            if k == 59:
                pub_depth.publish(Float64(data=0.4 * MM))
            time.sleep(0.0005)
        time.sleep(0.5)                                # all of them in the readers
        evaluated.clear()
        _deliver(node, "depth_of_cut")                 # the 0.4 mm, beside 100 speeds
        assert len(evaluated) == 32
        while node._merge.drain():                     # the housekeeping timer
            pass
        while (got := _take(node._sub_speed)) is not None:   # the executor's deliveries
            node._merge.arrived("spindle_speed", *got)
        assert evaluated == [(300.0 + k, 0.2 * MM) for k in range(60)] + [(359.0, 0.4 * MM)] \
            + [(300.0 + k, 0.4 * MM) for k in range(60, 100)]
    finally:
        feeder.destroy_node()
        node.destroy_node()


def test_an_input_left_in_the_merge_does_not_outlive_a_deactivation(context, maps):
    """A depth the merge took from its reader but had not handed on when the budget ran out
    is dropped at deactivation, counted in ``inputs_skipped``: after activation it must not
    be evaluated as if received then (found in review: a 2.5 mm depth published 2.3 s
    earlier was evaluated as chatter)."""
    from chatter_monitor.ros.monitor_node import MonitorNode
    node = MonitorNode(context=context, parameter_overrides=[
        Parameter("stability_map", value=str(maps / "a.json")),
        Parameter("stale_timeout_s", value=1.0), Parameter("display_speed_unit", value="rad_s")])
    feeder = rclpy.create_node("leftover_feeder", context=context)
    try:
        node.keep_latest.sustain_ns = 10**12          # evaluate every input (no overload rule)
        pub_speed, pub_depth = _matched_publishers(node, feeder)
        for _ in range(32):
            pub_speed.publish(Float64(data=500.0))
            time.sleep(0.0005)
        pub_depth.publish(Float64(data=2.5 * MM))      # inside the lobe from 1 mm
        time.sleep(0.5)
        _deliver(node, "spindle_speed")
        assert node._merge.pending == 1 and node.inputs.values["depth_of_cut"] is None
        skipped = int(node.recording_status()["values"]["inputs_skipped"])
        node._deactivate()
        assert node._merge.pending == 0
        # ... and counted, never silently: with the inputs taken but never evaluated
        assert int(node.recording_status()["values"]["inputs_skipped"]) == skipped + 1
        node._activate()
        pub_speed.publish(Float64(data=500.0))
        time.sleep(0.3)
        _deliver(node, "spindle_speed")
        assert node.evaluation.verdict == "stale" and "depth_of_cut" in node.evaluation.message
    finally:
        feeder.destroy_node()
        node.destroy_node()


def test_a_take_that_fails_is_counted_and_the_node_goes_on(context, maps):
    """A take of the other reader raising (anything but a destroyed subscription) is a
    callback error on the node's count and log, never an exception out of the executor."""
    from chatter_monitor.ros.monitor_node import MonitorNode
    node = MonitorNode(context=context, parameter_overrides=[
        Parameter("stability_map", value=str(maps / "a.json"))])
    try:
        def broken():
            raise RuntimeError("rcl_take failed")
        take = node._merge._take["depth_of_cut"]
        node._merge._take["depth_of_cut"] = broken
        node._on_input("spindle_speed", Float64(data=500.0),
                       {"source_timestamp": time.time_ns(), "received_timestamp": time.time_ns()})
        assert node.callback_errors == 1
        node._merge.clear()
        node._merge._take["depth_of_cut"] = take
        node._on_input("depth_of_cut", Float64(data=0.3 * MM),
                       {"source_timestamp": time.time_ns(), "received_timestamp": time.time_ns()})
        assert node.callback_errors == 1 and node.inputs.values["depth_of_cut"] == 0.3 * MM
    finally:
        node.destroy_node()


def test_speed_override_scales_the_commanded_speed(make):
    h = make()
    pub = h.publisher(Float64, "spindle_speed_override")
    h.send(speed=1000.0, depth=0.3 * MM)
    s = h.publish_and_wait(pub, Float64(data=0.5))
    assert s.number("spindle_speed_rad_s") == pytest.approx(500.0)
    assert s.values["speed_override"] == "0.5"
    s = h.publish_and_wait(pub, Float64(data=120.0))          # a percentage, not a fraction
    assert s.verdict == "invalid_input" and "publish 1.2" in s.message


# --------------------------------------------------------------------------- tools
def test_tool_changes_switch_maps_and_unknown_tools_are_invalid(make, maps, tmp_path):
    h = make(stability_map="", tools_file=str(maps / "tools.yaml"), mcap_dir=str(tmp_path))
    tool = h.publisher(Int32, "tool_number")
    s = h.send(speed=500.0, depth=1.5 * MM)
    assert s.values["active_tool"] == "1" and s.verdict == "chatter"      # map a: lobe from 1 mm
    s = h.publish_and_wait(tool, Int32(data=2))
    assert s.values["active_tool"] == "2" and s.verdict == "stable"       # map b: lobe from 2 mm
    assert s.number("limit_depth_m") == pytest.approx(2 * MM)
    s = h.publish_and_wait(tool, Int32(data=42))
    assert s.verdict == "invalid_input" and "tool 42 is not in the tool library" in s.message
    assert s.values["active_tool"] == "42"
    s = h.publish_and_wait(tool, Int32(data=1))
    assert s.verdict == "chatter"
    path = h.monitor.recorders.mcap.current_path
    h.close()
    from chatter_monitor.recording.mcap_read import read_messages
    recorded = [m.message.data for m in read_messages(path) if m.topic == "/tool_number"]
    assert recorded == [2, 42, 1]


# --------------------------------------------------------------------------- services
def test_query_operating_point_service(make):
    h = make()
    req = SetParametersAtomically.Request(parameters=[param("spindle_speed_rad_s", 500.0),
                                                      param("depth_of_cut_m", 2.0 * MM)])
    res = h.call(SetParametersAtomically, "/chatter_monitor/query_operating_point", req).result
    assert res.successful, res.reason
    answer = json.loads(res.reason)
    assert answer["verdict"] == "chatter" and answer["level"] == 2
    assert answer["limit_depth_m"] == pytest.approx(1 * MM)
    assert answer["recommended_spindle_speed_rad_s"] == 1100.0
    req = SetParametersAtomically.Request(parameters=[param("spindle_speed_rad_s", 500.0)])
    res = h.call(SetParametersAtomically, "/chatter_monitor/query_operating_point", req).result
    assert not res.successful and res.reason == "depth_of_cut_m: required"
    assert h.monitor.input_count == 0          # the live evaluation is untouched


def test_reload_map_validates_before_dropping_the_old(make, tmp_path):
    live = tmp_path / "live.json"
    make_map().save(live)
    h = make(stability_map=str(live))
    assert h.send(speed=500.0, depth=1.5 * MM).verdict == "chatter"
    live.write_text("{ not a map")                                   # a broken new map
    res = h.call(Trigger, "/chatter_monitor/reload_map", Trigger.Request())
    assert not res.success and "the old map(s) stay" in res.message
    assert h.send(depth=1.5 * MM).verdict == "chatter"               # still the old map
    deep_map().save(live)
    res = h.call(Trigger, "/chatter_monitor/reload_map", Trigger.Request())
    assert res.success, res.message
    assert h.send(depth=1.5 * MM).verdict == "stable"                # the new one


# --------------------------------------------------------------------------- time
@contextlib.contextmanager
def sim_clock(h, start_ns: int, step_ns: int, period_s: float):
    """Publish /clock from ``start_ns``, ``step_ns`` every ``period_s`` of wall time, until
    the block ends (then the clock stops)."""
    clock = h.tester.create_publisher(Clock, "/clock", QoSProfile(
        depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    ticking = threading.Event()
    ticking.set()

    def tick():
        k = 0
        while ticking.is_set():
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(start_ns + k * step_ns, 1_000_000_000)
            clock.publish(msg)
            k += 1
            time.sleep(period_s)
    thread = threading.Thread(target=tick, daemon=True)
    thread.start()
    try:
        yield
    finally:
        ticking.clear()
        thread.join(2)


def test_sim_time_without_clock_is_stale_and_stamps_follow_clock(make):
    h = make(use_sim_time=True, stale_timeout_s=0.5)
    st = wait_for(lambda: [d for d in h.diagnostics if "no /clock" in d.message], timeout=4,
                  what="no /clock on /diagnostics")[-1]
    assert st.verdict == "stale" and st.stamp_ns == 0
    t_sim = 1_000_000_000_000                               # sim time starts at 1000 s
    with sim_clock(h, t_sim, 10_000_000, 0.01):             # a clock at 100 Hz, 10 ms a tick
        wait_for(lambda: h.monitor._stamp_ns() >= t_sim, what="sim clock")
        s = h.send(speed=500.0, depth=0.3 * MM)
        assert s.verdict == "stable", s.message
        assert t_sim <= s.stamp_ns < t_sim + 60 * 10**9      # stamps are the ROS (sim) clock
    # the clock stops: STALE after stale_timeout_s of steady time
    st = wait_for(lambda: [d for d in h.diagnostics if "/clock has not advanced" in d.message],
                  timeout=4, what="stopped clock")[-1]
    assert st.verdict == "stale" and st.stamp_ns >= t_sim


def test_sim_time_input_staleness_follows_the_ros_clock(make):
    """A sim clock running 10x faster than the wall: inputs go stale after stale_timeout_s of
    SIM time (0.5 s sim = 0.05 s wall); ages measured on the steady clock would make it
    0.5 s of wall time = 5 s of sim time."""
    h = make(use_sim_time=True, stale_timeout_s=0.5)
    # 5 ms of wall time = 50 ms of sim time
    with sim_clock(h, 2_000_000_000_000, 50_000_000, 0.005):
        wait_for(lambda: h.monitor._stamp_ns() >= 2_000_000_000_000, what="sim clock")
        s = h.send(speed=500.0, depth=0.3 * MM)
        stale = wait_for(lambda: [x for x in h.stability if x.verdict == "stale"
                                  and x.stamp_ns > s.stamp_ns], timeout=4, what="stale")[0]
    assert "no spindle_speed for" in stale.message and "/clock" not in stale.message
    assert 0.5e9 <= stale.stamp_ns - s.stamp_ns < 4.5e9        # sim-time ages, not steady


def test_full_domain_id_range_works_over_dds():
    """ROS_DOMAIN_ID 232 (the top of Fast DDS's range, which the demo accepts) carries data."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=232)
    try:
        node = rclpy.create_node("domain_232_probe", context=ctx)
        got = []
        node.create_subscription(Float64, "/domain_probe", lambda m: got.append(m.data), 10)
        pub = node.create_publisher(Float64, "/domain_probe", 10)
        from rclpy.executors import SingleThreadedExecutor
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        deadline = time.monotonic() + 10
        while not got and time.monotonic() < deadline:
            pub.publish(Float64(data=232.0))
            executor.spin_once(timeout_sec=0.05)
        assert got and got[0] == 232.0
        assert ctx.get_domain_id() == 232
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


# --------------------------------------------------------------------------- lifecycle
def test_lifecycle_nothing_before_activation_recordings_kept_until_cleanup(context, maps, tmp_path):
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    from chatter_monitor.recording.mcap_read import read_summary
    from chatter_monitor.ros.lifecycle_node import ManagedMonitorNode
    h = Harness(context, maps / "a.json", node_class=ManagedMonitorNode, mcap_dir=str(tmp_path))
    try:
        def change(transition_id):
            res = h.call(ChangeState, "/chatter_monitor/change_state",
                         ChangeState.Request(transition=Transition(id=transition_id)))
            assert res.success
            return h.call(GetState, "/chatter_monitor/get_state", GetState.Request()).current_state.label
        assert h.tester.count_publishers("/diagnostics") == 0     # unconfigured: no publisher
        assert change(Transition.TRANSITION_CONFIGURE) == "inactive"
        assert list(tmp_path.glob("*.mcap"))                       # the recording is open
        h.pub_speed.publish(Float64(data=500.0))
        t_active = time.monotonic()
        assert change(Transition.TRANSITION_ACTIVATE) == "active"
        h.wait_discovery()
        assert h.diagnostics and all(d.received >= t_active for d in h.diagnostics + h.stability)
        assert h.monitor.input_count == 0                          # inactive inputs ignored
        assert h.send(speed=500.0, depth=2.0 * MM).verdict == "chatter"
        assert change(Transition.TRANSITION_DEACTIVATE) == "inactive"
        n = len(h.stability)
        h.pub_depth.publish(Float64(data=0.3 * MM))
        path = h.monitor.recorders.mcap.current_path
        assert read_summary(path) is None                          # still recording
        assert change(Transition.TRANSITION_CLEANUP) == "unconfigured"
        assert len(h.stability) == n                               # nothing while inactive
        assert read_summary(path) is not None                      # finalised
        assert (tmp_path / "metadata.yaml").is_file()
        # configured again: a new recording; shutdown from active finalises it too
        assert change(Transition.TRANSITION_CONFIGURE) == "inactive"
        assert change(Transition.TRANSITION_ACTIVATE) == "active"
        second = h.monitor.recorders.mcap.current_path
        assert second != path and read_summary(second) is None
        assert change(Transition.TRANSITION_ACTIVE_SHUTDOWN) == "finalized"
        assert read_summary(second) is not None
    finally:
        h.executor.shutdown(timeout_sec=2.0)
        h.thread.join(2.0)
        h.monitor.destroy_node()
        h.tester.destroy_node()


# --------------------------------------------------------------------------- recorded QoS
def test_recorded_offered_qos_is_the_publishers(make, tmp_path):
    import yaml
    from chatter_monitor.recording.mcap_read import read_messages
    h = make(mcap_dir=str(tmp_path))
    latched = QoSProfile(depth=7, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = h.publisher(Float64, "depth_of_cut", latched)
    h.send(speed=500.0)
    h.publish_and_wait(pub, Float64(data=0.3 * MM))
    path = h.monitor.recorders.mcap.current_path
    h.close()
    stream = read_messages(path, decode=False)
    list(stream)
    channel = next(c for c in stream.channels.values() if c.topic == "/depth_of_cut")
    offered = yaml.safe_load(channel.metadata["offered_qos_profiles"])
    assert {p["durability"] for p in offered} == {"transient_local", "volatile"}   # both publishers
    assert all(p["reliability"] == "reliable" for p in offered)
