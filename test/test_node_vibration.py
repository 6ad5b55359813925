"""The node's vibration input over real DDS (ros/vibration.py): the bundled chatter bag's
chunks, speeds and depths published to an in-process node; ``chatter_detected`` on the
stability status with the model's verdict beside it, ``~/warning``, the vibration status,
the observed boundary point (topic and file next to the map), the raw chunks in the MCAP,
and a gap found from the chunks' timing.  Expectations come from the bag's recorded
ground truth, not from pinned numbers.
"""

from __future__ import annotations

import contextlib
import os
import re
import threading
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from conftest import isolated_domain_id  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import Float32MultiArray, Float64, Float64MultiArray  # noqa: E402

from chatter_monitor.bags import rosbag2  # noqa: E402
from chatter_monitor.bags import vibration as V  # noqa: E402
from chatter_monitor.detection.buffer import ChunkClock  # noqa: E402
from chatter_monitor.monitor.observed import read_points  # noqa: E402
from chatter_monitor.recording.multiarray import decode_multi_array  # noqa: E402
from chatter_monitor.stability.stability_map import StabilityMap  # noqa: E402

from ros_harness import Harness, wait_for  # noqa: E402

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"


@pytest.fixture(scope="module")
def context():
    os.environ["ROS_DOMAIN_ID"] = str(isolated_domain_id(23))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def map_file(tmp_path) -> Path:
    return StabilityMap.load(BAGS / "stability_map.json.gz").save(tmp_path / "stability_map.json.gz")


def _bag(name):
    info = rosbag2.open_bag(BAGS / name)
    items = [(m.log_time_ns, m.topic, m.data) for m in rosbag2.BagReader(info).messages()]
    return info.custom_data, items


def _observed_points(h) -> list:
    """The [speed, depth, frequency, indicator] of every point on ~/observed_boundary."""
    observed = []
    h.tester.create_subscription(Float64MultiArray, "/chatter_monitor/observed_boundary",
                                 lambda m: observed.append(list(m.data)),
                                 rclpy.qos.QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                                      durability=rclpy.qos.DurabilityPolicy.TRANSIENT_LOCAL))
    return observed


class Feeder:
    def __init__(self, h: Harness):
        self.h = h
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_vib = h.tester.create_publisher(Float32MultiArray, "vibration", qos)
        wait_for(lambda: self.pub_vib.get_subscription_count() >= 1, what="vibration matched")
        self.vib = h.monitor.vibration

    def chunk(self, data: np.ndarray):
        target = self.vib.chunks + 1
        self.pub_vib.publish(Float32MultiArray(data=data.astype(np.float32).tolist()))
        wait_for(lambda: self.vib.processed >= target, what="chunk received and analysed")

    def value(self, pub, v):
        target = self.h.monitor.input_count + 1
        pub.publish(Float64(data=float(v)))
        wait_for(lambda: self.h.monitor.input_count >= target, what="input received")

    def replay(self, items, until_s=None):
        """Publish in bag order, each message received before the next (faster than real
        time: the detector times by its sample clock)."""
        t0 = items[0][0]
        for t, topic, data in items:
            if until_s is not None and (t - t0) / 1e9 > until_s:
                break
            if topic == V.VIBRATION_TOPIC:
                self.chunk(decode_multi_array(data))
            elif topic == V.SPEED_TOPIC:
                self.value(self.h.pub_speed, rosbag2.decode_float64(data))
            else:
                self.value(self.h.pub_depth, rosbag2.decode_float64(data))


def test_chatter_bag_through_the_node(context, map_file, tmp_path):
    meta, items = _bag("vibration_chatter")
    truth = float(meta["chatter_monitor.ground_truth_onset_s"])
    # (the feed is not paced: a gap tolerance of 10 s keeps a slow moment of a loaded
    # machine from counting as lost samples; gaps are tested below with real timing)
    h = Harness(context, map_file, vibration_sample_rate_hz=20000.0, vibration_gap_tolerance_s=10.0,
                mcap_dir=str(tmp_path / "rec"))
    try:
        observed = _observed_points(h)
        f = Feeder(h)
        f.replay(items, until_s=truth + 1.0)
        st = wait_for(lambda: next((s for s in reversed(h.stability)
                                    if s.verdict == "chatter_detected"), None),
                      what="chatter_detected on ~/status")
        assert st.level == 2
        assert st.values["model_verdict"] in ("chatter", "stable", "near_limit")
        f_meas = float(st.values["measured_chatter_frequency_hz"])
        assert f_meas == pytest.approx(float(meta["chatter_monitor.expected_chatter_frequency_hz"]),
                                       rel=0.05)
        assert f"{f_meas:.0f} Hz" in st.message and "model" in st.message
        wait_for(lambda: any(s.verdict == "chatter_detected" for s in h.diagnostics),
                 what="chatter_detected on /diagnostics")
        wait_for(lambda: any("chatter measured" in w for w in h.warnings), what="warning")
        vib = wait_for(lambda: [s for s in h.recording if s.name.endswith(": vibration")
                                and s.values.get("state") == "chatter"], what="vibration status")[-1]
        assert vib.level == 2 and float(vib.values["threshold_db"]) == 15.0
        assert float(vib.values["indicator_db"]) >= 15.0 and vib.values["gaps"] == "0"
        # the onset came after the ground truth's growth started (sample clock)
        onset = h.monitor.vibration.detector.first_onset()
        assert 0.0 < onset.t_s - truth < 0.6
        # observed boundary point: topic and the file next to the map
        wait_for(lambda: observed, what="observed boundary point")
        speed, depth, freq, _ = observed[0]
        assert freq == pytest.approx(f_meas, rel=0.05) and depth > 0 and speed > 0
        rows = read_points(map_file.parent / "stability_map.observed.csv")
        assert len(rows) == 1 and float(rows[0]["chatter_frequency_hz"]) == pytest.approx(freq)
    finally:
        h.close()
    # the raw chunks are in the MCAP
    from chatter_monitor.recording.mcap_read import MessageStream
    files = sorted((tmp_path / "rec").glob("*.mcap"))
    stream = MessageStream(files[0], topics={"/vibration"})
    chunks = [m for m in stream]
    stream.close()
    assert len(chunks) > 20 and all(m.type_name == "std_msgs/msg/Float32MultiArray" for m in chunks)
    ref = decode_multi_array(next(d for _, t, d in items if t == V.VIBRATION_TOPIC))
    assert np.array_equal(np.asarray(chunks[0].message.data, dtype=float), ref)


def test_observed_point_takes_the_depth_when_the_chatter_was_decided(context, map_file):
    """A depth input that arrives after the decision, before the executor hears of it (the
    analysis runs in its own thread), is not the observed point's depth: the point takes
    the depth published before the decision (by the inputs' and chunks' source times).
    Before: the executor's latest depth, one ramp step (0.0094 mm) too deep in the demo."""
    import threading
    _, items = _bag("vibration_chatter")
    h = Harness(context, map_file, vibration_sample_rate_hz=20000.0, vibration_gap_tolerance_s=10.0)
    try:
        observed = _observed_points(h)
        f = Feeder(h)
        vib = h.monitor.vibration
        gate = threading.Event()
        add_chunk = vib.detector.add_chunk

        def held(data, *a, on_event=None, **k):
            # the analysis thread tells the executor of a decision only once the test lets it
            def later():
                gate.wait(20)
                on_event()
            return add_chunk(data, *a, on_event=later if on_event is not None else None, **k)
        vib.detector.add_chunk = held
        before = None                      # the last depth sent, m
        for _, topic, data in items:
            if topic == V.DEPTH_TOPIC:
                before = rosbag2.decode_float64(data)
                f.value(h.pub_depth, before)
            elif topic == V.SPEED_TOPIC:
                f.value(h.pub_speed, rosbag2.decode_float64(data))
            else:
                target = vib.processed + 1
                f.pub_vib.publish(Float32MultiArray(data=decode_multi_array(data).astype(np.float32).tolist()))
                wait_for(lambda: vib.processed >= target or any(e.kind == "onset" for e in vib.detector.events),
                         timeout=20, what="chunk analysed or chatter decided")
                if any(e.kind == "onset" for e in vib.detector.events):
                    break
        assert before is not None and any(e.kind == "onset" for e in vib.detector.events)
        later_depth = 1.5 * before                     # published after the decision
        f.value(h.pub_depth, later_depth)
        assert h.monitor.inputs.values["depth_of_cut"] == later_depth   # the executor has it
        gate.set()
        wait_for(lambda: observed, timeout=20, what="observed boundary point")
        assert observed[0][1] == pytest.approx(before, rel=1e-12), (observed[0][1], before, later_depth)
        rows = read_points(map_file.parent / "stability_map.observed.csv")
        assert float(rows[0]["depth_of_cut_m"]) == pytest.approx(before, rel=1e-12)
    finally:
        gate.set()
        h.close()


def test_a_speed_reading_is_dated_on_the_signal_clock_by_its_source_time(context, map_file):
    """The detector has each speed reading where the offline detector, given the readings'
    times, has it: at the last chunk's end plus the time from that chunk's publication to
    the reading's (the publishers' source timestamps) -- not at the end of whichever chunk
    was last when the executor took the reading."""
    meta, items = _bag("vibration_forced")
    chunks = [decode_multi_array(d) for _, t, d in items if t == V.VIBRATION_TOPIC][:3]
    speed0 = next(rosbag2.decode_float64(d) for _, t, d in items if t == V.SPEED_TOPIC)
    h = Harness(context, map_file, vibration_sample_rate_hz=20000.0)
    try:
        f = Feeder(h)
        f.value(h.pub_speed, speed0)
        f.value(h.pub_depth, next(rosbag2.decode_float64(d) for _, t, d in items
                                  if t == V.DEPTH_TOPIC))
        f.chunk(chunks[0])
        vib = h.monitor.vibration
        sent_chunk = time.time()
        f.chunk(chunks[1])                      # ends at 2048 samples: 0.1024 s
        wait_for(lambda: vib.processed >= 2, what="second chunk analysed")
        delays = []
        for k, factor in enumerate((1.001, 1.002)):
            while time.time() < sent_chunk + 0.04 * (k + 1):
                time.sleep(0.0005)
            delays.append(time.time() - sent_chunk)
            f.value(h.pub_speed, speed0 * factor)
            wait_for(lambda: len(vib.detector.speed_readings()) and
                     vib.detector.speed_readings()[-1][1] == pytest.approx(speed0 * factor),
                     what="reading fed to the detector")
        readings = vib.detector.speed_readings()[-2:]
        for (t, _), delay in zip(readings, delays):
            # the chunk's source time is taken inside its publish, a little after sent_chunk
            assert 2048 / 20000.0 + delay - 0.01 <= t <= 2048 / 20000.0 + delay + 0.002, \
                (readings, delays)
    finally:
        h.close()


def test_gap_in_the_chunks_is_reported(context, map_file):
    meta, items = _bag("vibration_forced")
    chunks = [decode_multi_array(d) for _, t, d in items if t == V.VIBRATION_TOPIC][:14]
    h = Harness(context, map_file, vibration_sample_rate_hz=20000.0)
    try:
        f = Feeder(h)
        f.value(h.pub_speed, next(rosbag2.decode_float64(d) for _, t, d in items if t == V.SPEED_TOPIC))
        f.value(h.pub_depth, next(rosbag2.decode_float64(d) for _, t, d in items if t == V.DEPTH_TOPIC))
        period = 1024 / 20000.0
        # published on the DAQ's schedule without waiting for each analysis, the messages
        # made beforehand.  The node's analysis thread shares this process (and its GIL)
        # with the publisher and can stall it by tens of ms, which the node must take for
        # what it is: a late chunk, or a gap.  So the expectation is the chunk clock's
        # verdict on the publication times as they happened (the node reads the
        # publisher's DDS source timestamps): this checks the plumbing, ChunkClock's own
        # rules are test_detection's.  (A loop that waited for each analysis and took the
        # planned 2 chunks as the expectation measured 44 ms for 102 under load.)
        msgs = {k: Float32MultiArray(data=c.astype(np.float32).tolist())
                for k, c in enumerate(chunks) if k not in (10, 11)}   # 10 and 11 are lost
        sent = {}                                 # wall time of each publication, s
        start = time.monotonic()
        for k, msg in msgs.items():
            due = start + (k + 1) * period
            if k == 12:       # the lost chunks' time passes even after a stall: lag >= 2 chunks
                due = max(due, mono_9 + 3 * period)
            while time.monotonic() < due:
                time.sleep(0.0005)
            if k == 9:
                mono_9 = time.monotonic()
            sent[k] = time.time()
            f.pub_vib.publish(msg)
        vib = h.monitor.vibration
        wait_for(lambda: vib.processed >= len(msgs), what="every chunk analysed")
        replica = ChunkClock(20000.0, tolerance_s=vib.detector.settings.gap_tolerance_s)
        expected = [g for k in sorted(sent) for _, g, _ in replica.admit(k, 1024, sent[k])
                    if g is not None]
        assert vib.detector.clock.gaps == replica.gaps >= 1
        got = vib.detector.gap_log
        assert len(got) == len(expected)
        for a, b in zip(got, expected):
            assert a.missing_s == pytest.approx(b.missing_s, abs=0.005)
        # the lost chunks: a gap at chunk 12 of at least their 102 ms
        lost = [g for g in got if abs(g.at_s - sent[12]) < 0.005]
        assert len(lost) == 1 and lost[0].missing_s >= 2 * period - 0.002, got
        st = wait_for(lambda: [s for s in h.recording if s.name.endswith(": vibration")
                               and s.values.get("gaps") == str(replica.gaps)],
                      what="gap on the status")[-1]
        assert st.level >= 1 and "gap" in st.message
    finally:
        h.close()


@contextlib.contextmanager
def _node_not_spun(context, map_file, *, daq: bool = True, **params):
    """A monitor node with the vibration input at 20 kHz, not spun: its chunk callback is
    called directly with the message info rclpy gives (:func:`_give_chunk`), so stamps and
    sequence numbers are exact.  With ``daq``, one real publisher on its vibration topic
    (the sequence-number rule needs exactly one)."""
    from rclpy.parameter import Parameter
    from chatter_monitor.ros.monitor_node import MonitorNode
    node = MonitorNode(context=context, parameter_overrides=[
        Parameter("stability_map", value=str(map_file)),
        Parameter("vibration_sample_rate_hz", value=20000.0),
        *(Parameter(k, value=v) for k, v in params.items())])
    feeder = rclpy.create_node("daq", context=context) if daq else None
    try:
        if feeder is not None:
            feeder.create_publisher(Float32MultiArray, "vibration", 10)
            wait_for(lambda: node.vibration.sub.get_publisher_count() == 1, what="discovery")
        yield node
    finally:
        if feeder is not None:
            feeder.destroy_node()
        node.destroy_node()


def _give_chunk(vib, data: np.ndarray, source_s: float, number: int) -> None:
    """Chunk ``data`` to the vibration callback as published at ``source_s`` (s) with
    publication sequence number ``number``."""
    vib._on_chunk(Float32MultiArray(data=data.tolist()),
                  {"source_timestamp": int(source_s * 1e9), "received_timestamp": time.time_ns(),
                   "publication_sequence_number": number})


def test_a_short_chunk_lost_on_the_way_is_a_gap(context, map_file):
    """256-sample chunks (12.8 ms at 20 kHz, the README's advice where latency matters): a
    lost one leaves a lag inside the 20 ms tolerance, so only the gap in the publisher's
    DDS sequence numbers shows it -- a gap of one chunk, the analysis restarted.  (A node
    not spun: its chunk callback called with the message info rclpy gives, so the loss is
    exact; one real publisher on the topic, which the rule needs.)"""
    with _node_not_spun(context, map_file) as node:
        vib = node.vibration
        x = np.random.default_rng(2).normal(size=256 * 30).astype(np.float32)
        t0, dt = time.time(), 256 / 20000.0
        sent = [k for k in range(30) if k != 20]             # chunk 20 lost
        for k in sent:
            _give_chunk(vib, x[k * 256:(k + 1) * 256], t0 + dt * (k + 1), k + 1)
        wait_for(lambda: vib.processed >= len(sent), what="every chunk analysed")
        assert vib.detector.clock.gaps == 1, vib.detector.gap_log
        (gap,) = vib.detector.gap_log
        assert gap.lost_chunks == 1 and gap.missing_samples == 256
        assert gap.at_s == pytest.approx(t0 + dt * 22, abs=1e-6)   # at chunk 21 (0-based)


@pytest.mark.parametrize("layout, fragment", [
    ({"data_offset": 12}, "a chunk with data_offset 12 (expected 0)"),
    ({"dims": [("samples", 512), ("channels", 2)]}, "a chunk of 2 dimensions (samples:512 x channels:2)"),
    ({"dims": [("samples", 999)]}, "a chunk whose layout says 999 samples but holds 1024"),
])
def test_a_chunk_that_is_not_one_channel_is_not_analysed(context, map_file, layout, fragment):
    """The README's layout: one channel, dim empty or [samples N], data_offset 0.  A chunk
    laid out otherwise (two interleaved channels, an offset) was analysed as one channel and
    reported clean; now it is a hole in the signal (a gap), counted and named on the
    vibration status, and recorded as received."""
    from std_msgs.msg import MultiArrayDimension
    with _node_not_spun(context, map_file, daq=False) as node:
        vib = node.vibration
        x = np.random.default_rng(3).normal(size=1024 * 6).astype(np.float32)
        t0, dt = time.time(), 1024 / 20000.0
        for k in range(6):
            msg = Float32MultiArray(data=x[k * 1024:(k + 1) * 1024].tolist())
            if k == 3:
                msg.layout.data_offset = layout.get("data_offset", 0)
                msg.layout.dim = [MultiArrayDimension(label=lbl, size=n, stride=n)
                                  for lbl, n in layout.get("dims", [])]
            vib._on_chunk(msg, {"source_timestamp": int((t0 + dt * (k + 1)) * 1e9),
                                "received_timestamp": time.time_ns()})
        wait_for(lambda: vib.processed >= 6, what="every chunk taken")
        assert vib.bad_layout_chunks == 1 and fragment in vib.layout_problem
        assert vib.detector.clock.gaps >= 1          # the hole, like a NaN chunk
        level, message, values = vib.status()
        assert level >= 1 and "1 chunk(s) not analysed: " + fragment in message
        assert dict(values)["bad_layout_chunks"] == "1"


def test_a_late_chunk_is_held_and_analysed_in_order_not_a_gap(context, map_file):
    """A chunk published 40 ms late (a DAQ driver or replay that stalled), its sequence
    number unbroken and the chunks after it on time: it was only late.  The node holds it
    until the next chunk shows that, then analyses both as one stream -- no gap, no
    restart of the analysis (it restarted at once before, and a fresh-clone demo once
    missed its final clearing by it).  A chunk late, then one lost before the next
    (sequence number skipped): the loss is the one gap.  A late last chunk is analysed
    once the stream has stopped for HELD_FLUSH_S."""
    with _node_not_spun(context, map_file) as node:
        vib = node.vibration
        x = np.random.default_rng(2).normal(size=1024 * 30).astype(np.float32)
        t0, dt = time.time(), 1024 / 20000.0

        def send(k, late_s=0.0, number=None):
            _give_chunk(vib, x[k * 1024:(k + 1) * 1024], t0 + dt * (k + 1) + late_s,
                        number or k + 1)
        for k in range(20):
            send(k, late_s=0.04 if k == 10 else 0.0)
        wait_for(lambda: vib.processed >= 20, what="every chunk analysed")
        clock = vib.detector.clock
        assert clock.gaps == 0 and vib.detector.gap_log == [] and clock.late == 1
        assert vib.detector.samples_in == 20 * 1024 and len(vib.detector.ring) == 20 * 1024
        # a late chunk held, then one lost on the way (its number skipped) before one on
        # time: the lag is the lost chunk's, so the held one was only late; one gap, the loss
        send(20, late_s=0.04)
        send(22, number=23)                                  # chunk 21 (number 22) lost
        wait_for(lambda: vib.processed >= 22, what="the chunk after the loss")
        (gap,) = vib.detector.gap_log
        assert gap.lost_chunks == 1 and gap.missing_samples == 1024 and clock.late == 2
        assert clock.held == 0 and len(vib.detector.ring) == 1024
        # a late chunk with nothing after it (the stream stops): analysed after HELD_FLUSH_S
        send(23, late_s=0.04)
        wait_for(lambda: vib.processed >= 23, what="the last chunk taken")
        assert clock.held == 1
        wait_for(lambda: clock.held == 0, what="the held chunk flushed", timeout=2.0)
        assert len(vib.detector.ring) == 2 * 1024 and clock.late == 3 and clock.gaps == 1


def test_chunks_are_stamped_when_published_not_when_the_executor_takes_them(context, map_file):
    """Real DDS, the node spun: its executor blocked for 0.4 s while a DAQ publishes on its
    schedule.  The chunks taken after the block are stamped with the publisher's DDS source
    timestamps (its write times), so they are on time -- no late chunk, no gap -- and their
    publication sequence numbers reach the node.  (The callback once had ``info=None`` as a
    default: rclpy then passed no message info at all, every chunk was stamped on taking,
    a busy executor made chunks look late, and a lost one was never counted from its
    sequence number -- the node tests called the callback directly and did not see it.)
    (No chunk is skipped for an analysis that cannot keep up, ``vibration_max_backlog_s``:
    on a machine loaded by other work the chunks queued behind the block waited more than
    the default 0.5 s, and their skip is a gap too.)"""
    h = Harness(context, map_file, vibration_sample_rate_hz=20000.0, vibration_max_backlog_s=60.0)
    try:
        f = Feeder(h)
        f.value(h.pub_speed, 2000.0)
        vib = h.monitor.vibration
        x = np.random.default_rng(4).normal(size=1024 * 24).astype(np.float32)
        period = 1024 / 20000.0
        gate, blocked = threading.Event(), threading.Event()

        def block():
            if not blocked.is_set():         # (once: the timer is cancelled after it ran)
                blocked.set()
                gate.wait(10.0)
        sent = []
        start = time.monotonic()
        for k in range(24):
            while time.monotonic() < start + (k + 1) * period:
                time.sleep(0.0005)
            if k == 8:
                timer = h.tester.create_timer(0.001, block)
                assert blocked.wait(5.0), "the executor never ran the blocking timer"
                timer.cancel()
                unblock_at = time.monotonic() + 0.4
            if k > 8 and time.monotonic() >= unblock_at:
                gate.set()
            f.pub_vib.publish(Float32MultiArray(data=x[k * 1024:(k + 1) * 1024].tolist()))
            sent.append(time.time())
        gate.set()
        wait_for(lambda: vib.processed >= 24, what="every chunk analysed")
        clock = vib.detector.clock
        assert vib.skipped == 0
        assert clock.gaps == 0 and clock.late == 0 and clock.held == 0, vib.detector.gap_log
        assert vib.detector.end_stamp_s == pytest.approx(sent[-1], abs=0.005)
        assert vib._last_sequence == 24                     # this publisher's 24th message
    finally:
        gate.set()
        h.close()


def test_an_analysis_that_cannot_keep_up_skips_chunks_instead_of_falling_behind(context, map_file):
    """Each chunk's analysis made to take 0.1 s, twice the 51 ms the chunk lasts (the
    bundled vibration bag at 23 000 rpm takes 26-46 ms per chunk on this 2-core machine,
    and a decision in the four-bag demo came 3.7 s after its sample): 2 s of signal
    published in real time.  The node skips the chunks that waited more than
    ``vibration_max_backlog_s`` (0.3 s here) for the analysis, reports them as a gap and on
    its status, and the last chunk is analysed within about that of its publication --
    not 2 s later."""
    with _node_not_spun(context, map_file, daq=False, vibration_max_backlog_s=0.3) as node:
        vib = node.vibration
        add_chunk = vib.detector.add_chunk

        def slow(*a, **k):
            time.sleep(0.1)
            return add_chunk(*a, **k)
        vib.detector.add_chunk = slow
        x = np.random.default_rng(5).normal(size=1024 * 40).astype(np.float32)
        dt = 1024 / 20000.0
        start, t0 = time.monotonic(), time.time()
        for k in range(40):
            while time.monotonic() < start + (k + 1) * dt:
                time.sleep(0.0005)
            _give_chunk(vib, x[k * 1024:(k + 1) * 1024], t0 + dt * (k + 1), k + 1)
        last_sent = time.monotonic()
        # the status says how far behind the analysis is while it is (the oldest chunk
        # still waiting: about the backlog bound), not only when it takes a chunk
        waiting = dict(vib.status()[2])["analysis_behind_s"]
        assert 0.05 < float(waiting) < 0.3 + 0.25, waiting
        wait_for(lambda: vib.processed >= 40, what="every chunk taken", timeout=10.0)
        behind = time.monotonic() - last_sent
        assert behind < 0.3 + 0.25, behind                  # unbounded: ~2 s
        wait_for(lambda: dict(vib.status()[2])["analysis_behind_s"] == "0.0", what="nothing waiting",
                 timeout=2.0)
        assert vib.skipped >= 10                            # about half of them
        assert vib.detector.clock.gaps >= 1
        assert all(g.lost_chunks >= 1 for g in vib.detector.gap_log)
        assert sum(g.lost_chunks for g in vib.detector.gap_log) <= vib.skipped
        level, msg, values = vib.status()
        assert level >= 1 and "cannot keep up" in msg, msg
        assert dict(values)["skipped_chunks"] == str(vib.skipped)

        class Log:                     # the node's logger, to read what the notes say
            def __init__(self):
                self.lines = []

            def warning(self, text, **_):
                self.lines.append(text)
            info = error = debug = warning
        node._log = log = Log()
        vib._on_notes()                # (what the executor runs on the analysis's notes)
        assert node.callback_errors == 0
        assert any("cannot keep up with the signal" in line and "chunk(s) skipped" in line
                   for line in log.lines), log.lines


def test_clean_signal_deep_in_a_lobe_is_a_model_mismatch(context, map_file):
    """The forced-vibration bag's clean chunks while the depth sent is 3x the map's limit:
    after vibration_mismatch_time_s the status says model_mismatch and a warning goes out."""
    meta, items = _bag("vibration_forced")
    speed = next(rosbag2.decode_float64(d) for _, t, d in items if t == V.SPEED_TOPIC)
    m = StabilityMap.load(map_file)
    iv = m.intervals_at(speed)
    deep = 3.0 * float(iv[:, 0].min())
    chunks = [decode_multi_array(d) for _, t, d in items if t == V.VIBRATION_TOPIC][:12]
    h = Harness(context, map_file, vibration_sample_rate_hz=20000.0, vibration_mismatch_time_s=0.3,
                vibration_gap_tolerance_s=10.0)
    try:
        f = Feeder(h)
        f.value(h.pub_speed, speed)               # (no depth yet: the speed steers the comb)
        for c in chunks:
            f.chunk(c)
        assert h.monitor.vibration.detector.state.status == "clean"
        first = h.send(depth=deep)
        assert first.verdict == "chatter"                       # the model's: deep in the lobe
        assert first.values["model_mismatch"] == "false"
        time.sleep(0.4)                                         # (the mismatch needs 0.3 s)
        h.send(depth=deep * 1.001)
        st = wait_for(lambda: next((s for s in reversed(h.stability)
                                    if s.values.get("model_mismatch") == "true"), None),
                      what="model_mismatch on ~/status")
        assert st.values["mismatch"] == "clean_signal_inside_predicted_lobe"
        assert st.verdict == "chatter" and st.values["model_verdict"] == "chatter"
        wait_for(lambda: any("model mismatch" in w for w in h.warnings), what="mismatch warning")
    finally:
        h.close()


def test_a_speed_topic_in_rpm_is_told_by_the_signal_not_decided_as_chatter(context, map_file):
    """The chatter bag with its speeds published in rpm to a node reading rad/s, on a map
    without spindle limits (the range check cannot tell: 23 176 "rad/s" is on the map).
    The signal's lines are the harmonics of 2427 rad/s: the stability status is
    invalid_input naming speed_unit, the vibration status says why, and neither the
    cut's tooth-passing lines nor the bag's real chatter become chatter_detected or an
    observed point at the wrong speed."""
    meta, items = _bag("vibration_chatter")
    truth = float(meta["chatter_monitor.ground_truth_onset_s"])
    h = Harness(context, map_file, vibration_sample_rate_hz=20000.0, vibration_gap_tolerance_s=10.0)
    try:
        observed = _observed_points(h)
        f = Feeder(h)
        t0 = items[0][0]
        for t, topic, data in items:
            if (t - t0) / 1e9 > truth + 0.5:          # into the bag's chatter
                break
            if topic == V.VIBRATION_TOPIC:
                f.chunk(decode_multi_array(data))
            elif topic == V.SPEED_TOPIC:
                f.value(h.pub_speed, rosbag2.decode_float64(data) * 60.0 / (2 * np.pi))
            else:
                f.value(h.pub_depth, rosbag2.decode_float64(data))
        st = wait_for(lambda: next((s for s in reversed(h.stability)
                                    if s.verdict == "invalid_input"), None),
                      what="invalid_input on ~/status")
        assert st.level == 2
        true = re.search(r"the vibration signal's lines are the harmonics of (\d+) rad/s", st.message)
        assert true and int(true.group(1)) == pytest.approx(2427, abs=5), st.message
        assert "speed_unit is probably wrong (set to rad_s; the topic looks like rpm)" in st.message
        assert h.stability[-1].verdict == "invalid_input"
        assert not any(s.verdict == "chatter_detected" for s in h.stability)
        vib = wait_for(lambda: [s for s in h.recording if s.name.endswith(": vibration")
                                and s.values.get("state") == "speed_unit_suspect"],
                       what="vibration status")[-1]
        assert vib.level == 2 and float(vib.values["speed_slip_factor"]) == pytest.approx(2 * np.pi / 60)
        assert h.monitor.vibration.detector.events == [] and observed == []
    finally:
        h.close()


def test_a_vibration_publisher_of_another_type_is_named(context, map_file):
    """A DAQ driver publishing Float64MultiArray to a node reading Float32MultiArray: DDS
    never matches them, and the vibration status named no one ("no signal for ever")."""
    h = Harness(context, map_file, vibration_sample_rate_hz=20000.0)
    other = rclpy.Context()                 # another participant: one type per topic in each
    rclpy.init(context=other)
    try:
        daq = rclpy.create_node("daq_driver", context=other)
        daq.create_publisher(Float64MultiArray, "/vibration", 10)
        st = wait_for(lambda: [s for s in h.recording if s.name.endswith(": vibration")
                               and "/daq_driver (" in s.message], timeout=10,
                      what="wrong-type publisher on the vibration status")[-1]
        assert st.values["state"] == "stale"
        assert "/daq_driver (std_msgs/msg/Float64MultiArray)" in st.message
        assert "expected std_msgs/msg/Float32MultiArray" in st.message
        daq.destroy_node()
    finally:
        rclpy.try_shutdown(context=other)
        h.close()


@pytest.mark.parametrize("rate", [1.0, 2e6])
def test_a_vibration_sample_rate_out_of_range_names_the_parameter(context, map_file, rate):
    from chatter_monitor.core.errors import ConfigError
    with pytest.raises(ConfigError, match=r"vibration_sample_rate_hz: must be 0 \(off\) or a number "
                                          r"in \[100, 1e\+06\]|vibration_sample_rate_hz.*1e\+06"):
        Harness(context, map_file, vibration_sample_rate_hz=rate)


def _observation(path, speed, depth):
    from chatter_monitor.monitor.observed import ObservedPoint, append_point
    append_point(path, ObservedPoint(stamp_ns=time.time_ns(), spindle_speed_rad_s=speed,
                                     depth_of_cut_m=depth, chatter_frequency_hz=1400.0,
                                     indicator_db=20.0, model_verdict="stable",
                                     map_limit_depth_m=None, model_mismatch=True))


@pytest.mark.parametrize("width, verdict", [(0.0, "stable"), (0.02, "chatter")])
def test_the_observed_points_file_corrects_the_map_only_when_asked(context, map_file, width, verdict):
    """observed_correction_width > 0: an onset in the file where the map said stable makes
    the map say chatter there from start-up; 0 (the default): the map as computed."""
    from chatter_monitor.monitor.correction import first_unstable_at
    from chatter_monitor.monitor.observed import default_path
    speed = 2427.0
    limit = first_unstable_at(StabilityMap.load(map_file), speed)
    _observation(default_path(map_file), speed, 0.6 * limit)
    h = Harness(context, map_file, vibration_sample_rate_hz=20000.0,
                observed_correction_width=width)
    try:
        st = h.send(speed=speed, depth=0.6 * limit)
        assert st.verdict == verdict
        assert h.send(speed=speed, depth=0.55 * limit).verdict != "chatter"
        vib = wait_for(lambda: [s for s in h.recording if s.name.endswith(": vibration")],
                       what="vibration status")[-1]
        assert vib.values["map_correction"].startswith(
            "off" if width == 0 else "map corrected by 1 of 1 observed chatter onset(s)")
    finally:
        h.close()


def test_a_measured_onset_corrects_the_map_while_running(context, tmp_path):
    """A map 4x too optimistic (every unstable depth x4): the chatter bag's onset is a model
    mismatch; with observed_correction_width the active map then says chatter at the
    observed point, the episode stays a mismatch (judged when decided)."""
    from dataclasses import replace
    from chatter_monitor.monitor.correction import first_unstable_at
    m = StabilityMap.load(BAGS / "stability_map.json.gz")
    optimistic = replace(m, intervals=[np.minimum(4.0 * iv, m.depth_max) for iv in m.intervals])
    map_file = optimistic.save(tmp_path / "optimistic.json.gz")
    meta, items = _bag("vibration_chatter")
    truth = float(meta["chatter_monitor.ground_truth_onset_s"])
    rrd = tmp_path / "corrected.rrd"
    h = Harness(context, map_file, vibration_sample_rate_hz=20000.0, vibration_gap_tolerance_s=10.0,
                observed_correction_width=0.02, rerun_mode="save", rerun_path=str(rrd))
    try:
        f = Feeder(h)
        f.replay(items, until_s=truth + 1.0)
        st = wait_for(lambda: next((s for s in reversed(h.stability)
                                    if s.verdict == "chatter_detected"), None),
                      what="chatter_detected on ~/status")
        assert st.values["mismatch"] == "chatter_measured_where_map_stable"
        rows = wait_for(lambda: read_points(tmp_path / "optimistic.observed.csv"), what="observed point")
        speed, depth = float(rows[0]["spindle_speed_rad_s"]), float(rows[0]["depth_of_cut_m"])
        assert first_unstable_at(optimistic, speed) > 1.2 * depth          # the map said stable
        wait_for(lambda: h.monitor.stability_map is not optimistic, what="the corrected map")
        assert first_unstable_at(h.monitor.stability_map, speed) == depth          # exactly
        assert optimistic.first_unstable_depth.min() == pytest.approx(4 * m.first_unstable_depth.min())
        st = h.send(speed=speed, depth=depth)
        assert st.verdict == "chatter_detected" and st.values["model_verdict"] == "chatter"
        assert st.values["model_mismatch"] == "true"         # the episode's, as decided
        vib = wait_for(lambda: [s for s in h.recording if s.name.endswith(": vibration")
                                and s.values["map_correction"].startswith("map corrected by 1")],
                       what="vibration status with the correction")[-1]
        assert f"{speed:.0f} rad/s" in vib.values["map_correction"]
    finally:
        h.close()
    # the Rerun map view: the onset where it was measured, the corrected band over the map
    from test_rerun_log import rrd_rows
    rows = rrd_rows(rrd)
    assert rows.get(("/map/observed", False), 0) >= 1, rows
    assert rows.get(("/map/corrected", False), 0) == 1, rows


def test_a_period_doubling_through_the_node(context, tmp_path):
    """An 8-tooth cutter at low immersion chattering in a flip lobe (chatter at f_T / 2,
    on a spindle harmonic: test_period_doubling.py) through the node with its sd map and
    a Rerun recording: ``chatter_detected`` with the warning naming the period doubling,
    the vibration status ``heard: period_doubling`` and its rise, the observed point at
    f_T / 2, and the Rerun log written without an error."""
    from chatter_monitor.detection.synthetic import SyntheticCut, synthesise
    from chatter_monitor.model import config
    from chatter_monitor.stability.lobes import compute_map
    from chatter_monitor.stability.receptance import build_structure
    over = ["cutting.entry_angle_deg=160", "cutting.exit_angle_deg=180",
            "map.speed_min_rad_s=560", "map.speed_max_rad_s=960", "map.speed_points=21",
            "map.depth_max_m=0.05"]
    cfg = config.load(ROOT / "config" / "example4_lumped.yaml", over)
    smap = compute_map(cfg)
    map_file = smap.save(tmp_path / "flip_map.json.gz")
    speed, limit = 600.0, 8.43e-3
    cut = SyntheticCut(20000.0, 1.6, [(0.0, speed)],
                       [(0.0, 0.5 * limit), (0.5, 0.5 * limit), (0.5005, 1.3 * limit)],
                       snr_db=20.0, runout=0.1, simulation_s=0.5, seed=5)
    sig = synthesise(cut, build_structure(cfg), cfg.cutting)
    rrd = tmp_path / "flip.rrd"
    h = Harness(context, map_file, vibration_sample_rate_hz=20000.0, vibration_gap_tolerance_s=10.0,
                rerun_mode="save", rerun_path=str(rrd))
    try:
        f = Feeder(h)
        f.value(h.pub_speed, sig.speed_readings[0])
        k = 1
        for i in range(0, sig.x.size, 1024):
            t_end = min(i + 1024, sig.x.size) / 20000.0
            while k < sig.speed_times_s.size and sig.speed_times_s[k] <= t_end:
                f.value(h.pub_speed, sig.speed_readings[k])       # the encoder's noisy readings
                k += 1
            depth = float(np.interp(t_end, [0.0, 0.5, 0.5005, 2.0],
                                    [0.5 * limit, 0.5 * limit, 1.3 * limit, 1.3 * limit]))
            f.value(h.pub_depth, depth)
            f.chunk(sig.x[i:i + 1024])
        st = wait_for(lambda: next((s for s in reversed(h.stability)
                                    if s.verdict == "chatter_detected"), None),
                      what="chatter_detected on ~/status")
        assert "chatter measured: a period doubling at 382 Hz" in st.message, st.message
        assert float(st.values["measured_chatter_frequency_hz"]) == pytest.approx(382.0, abs=2.0)
        vib = wait_for(lambda: [s for s in h.recording if s.name.endswith(": vibration")
                                and s.values.get("state") == "chatter"], what="vibration status")[-1]
        assert vib.values["heard"] == "period_doubling"
        assert float(vib.values["half_tooth_rise_db"]) >= 10.0
        assert "period doubling on a spindle harmonic" in vib.message
        onset = h.monitor.vibration.detector.first_onset()
        assert 0.0 < onset.t_s - sig.onset_s < 0.6
        rows = wait_for(lambda: read_points(map_file.parent / "flip_map.observed.csv"), what="observed")
        assert float(rows[0]["chatter_frequency_hz"]) == pytest.approx(382.0, abs=2.0)
        assert h.monitor.callback_errors == 0
    finally:
        h.close()
    assert rrd.stat().st_size > 0
    # the Rerun event line of an onset decided while the line waited after the step
    # (no line indicator then)
    from chatter_monitor.detection.detector import Event
    from chatter_monitor.ros.vibration import _event_text
    assert _event_text(Event("onset", 0.75, 382.0, None, 600.0, "period_doubling")) == \
        "chatter onset at 382 Hz: a period doubling on a spindle harmonic"
    assert _event_text(Event("onset", 0.75, 1412.0, 21.4, 2600.0)) == "chatter onset at 1412 Hz, 21 dB"
