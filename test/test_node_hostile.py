"""Issue 13, node side (real rclpy, real Fast DDS, isolated ROS_DOMAIN_ID): keep-latest
under an input burst with the skipped inputs counted on the status, a unit setting that
is probably wrong named on the status, a second node of the same name warned about,
a 1 MB hardware_id refused.  Every wait polls a condition with a timeout."""

from __future__ import annotations

import time

import pytest

rclpy = pytest.importorskip("rclpy")

from std_msgs.msg import Float64  # noqa: E402

from chatter_monitor.core.errors import ConfigError  # noqa: E402

from ros_harness import MM, wait_for  # noqa: E402
from test_node import context, harness_factory, map_file  # noqa: E402,F401  (the same fixtures)

pytestmark = pytest.mark.ros


def test_burst_is_evaluated_keep_latest_and_skipped_inputs_are_counted(harness_factory):
    from chatter_monitor.ros.monitor_node import SPEED
    # depth_of_cut is sent once, before the burst: on two cores loaded by the rest of the
    # suite, publishing and draining the burst took over the harness's 5 s, and the node
    # rightly went STALE on depth (reproduced at stale_timeout_s 1.5 under four busy loops:
    # the newest speed taken after 3.2 s, then "stale: ... no depth_of_cut for ...").  The
    # test is about keep-latest, not staleness
    h = harness_factory(stale_timeout_s=600.0)
    h.send(speed=500.0, depth=2 * MM)
    before = len(h.stability)
    first = h.monitor.keep_latest._sequence[SPEED]     # the publication number of that speed
    n = 20_000
    for i in range(n):                            # as fast as Python publishes: far above 1 kHz
        h.pub_speed.publish(Float64(data=200.0 + (i % 500)))
    h.pub_speed.publish(Float64(data=1100.0))    # the newest: stable in the pocket
    newest = first + n + 1

    def evaluated():
        return h.monitor.evaluation.spindle_speed_rad_s == 1100.0
    # the newest sample is evaluated (by a callback or the 20 Hz timer), whatever was skipped
    try:
        wait_for(evaluated, timeout=10, what="the newest input evaluated")
    except AssertionError:
        # Fast DDS can leave the last samples of a reliable KEEP_LAST write burst undelivered
        # (eProsima/Fast-DDS#5280; here 2 of 5 runs once waited 60 s).  What the node never
        # got it cannot evaluate -- but had it taken the newest, that would be its fault
        if h.monitor.keep_latest._sequence[SPEED] >= newest:
            # taken (perhaps just now, the backlog drained slowly): the 20 Hz timer must
            # evaluate it at once
            ev = h.monitor.evaluation
            wait_for(evaluated, timeout=2, what="the newest input, taken, evaluated "
                                                f"(still {ev.verdict}: {ev.message})")
        else:
            # a sensor keeps publishing: the same newest value again, until it arrives
            deadline = time.monotonic() + 30
            while not evaluated() and time.monotonic() < deadline:
                h.pub_speed.publish(Float64(data=1100.0))
                time.sleep(0.2)
            assert evaluated(), "the newest input, sent again, never evaluated"
    assert h.monitor.evaluation.verdict == "stable"
    skipped = h.monitor.keep_latest.skipped
    received = h.monitor.input_count
    assert skipped > 0, "the burst produced no backlog"
    assert len(h.stability) - before < received          # not every input of the backlog evaluated
    status = wait_for(lambda: next((s for s in reversed(h.recording)
                                    if int(s.values.get("inputs_skipped", "0")) > 0), None),
                      timeout=10, what="inputs_skipped on the recording status")
    assert int(status.values["inputs_skipped"]) <= skipped
    # what never reached the node is counted from the publication sequence numbers
    assert int(status.values["inputs_lost"]) <= h.monitor.keep_latest.lost
    assert received + h.monitor.keep_latest.lost >= n + 1


def test_depth_in_m_to_a_mm_node_names_the_setting(harness_factory):
    h = harness_factory(depth_unit="mm")
    s = h.send(speed=1100.0, depth=2 * MM)       # metres sent to a node that expects mm
    assert s.verdict == "invalid_input" and s.level == 2
    assert "depth_unit is probably wrong (set to mm; the topic looks like m)" in s.message


def test_second_node_with_the_same_name_is_warned_about(context, harness_factory):
    first = harness_factory()
    second = harness_factory()        # same node name /chatter_monitor, same graph
    conflict = wait_for(lambda: first.monitor.name_conflict or second.monitor.name_conflict,
                        timeout=15, what="duplicate node name noticed")
    assert "/chatter_monitor" in conflict and "already" in conflict


def test_huge_hardware_id_is_refused(harness_factory):
    with pytest.raises(ConfigError, match="hardware_id: longer than 256 characters"):
        harness_factory(hardware_id="x" * 1_000_000)
