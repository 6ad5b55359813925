"""The monitor node in-process: real rclpy, real Fast DDS, an isolated ROS_DOMAIN_ID.

A test node publishes speed/depth sequences and listens to ``/diagnostics``,
``~/warning``, ``~/stability_margin`` and ``~/recommended_spindle_speed``;
one executor thread spins both nodes.  Every wait polls with a timeout.

Map (by hand, as in test_evaluator): speeds 100-2000 rad/s, depth_max 5 mm,
threshold 1800 rad/s, unstable [1, 5] mm except the 1000-1200 rad/s pocket
[3, 5] mm, 1500 rad/s [0.85, 3.1] mm and 1800+ rad/s [0, 0.5] + [1, 5] mm.
"""

from __future__ import annotations

import math
import time
import os
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from conftest import isolated_domain_id  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from chatter_monitor.core.errors import ConfigError, MapFileError  # noqa: E402
from chatter_monitor.monitor.outputs import DIAGNOSTIC_KEYS  # noqa: E402

from ros_harness import MM, RECORDING, STABILITY, Harness, wait_for  # noqa: E402
from synthetic_maps import make_map  # noqa: E402

pytestmark = pytest.mark.ros


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def context():
    os.environ["ROS_DOMAIN_ID"] = str(isolated_domain_id(11))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope="module")
def map_file(tmp_path_factory) -> Path:
    return make_map().save(tmp_path_factory.mktemp("map") / "map.json")


@pytest.fixture
def harness_factory(context, map_file):
    made = []

    def make(**params):
        h = Harness(context, map_file, **params)
        made.append(h)
        return h
    yield make
    for h in made:
        h.close()


@pytest.fixture
def harness(harness_factory):
    return harness_factory()


# --------------------------------------------------------------------------- verdicts
def test_waiting_for_inputs_is_stale(harness):
    first = wait_for(lambda: harness.diagnostics, what="first diagnostics")[0]   # (1 Hz heartbeat)
    assert first.level == 3 and first.verdict == "stale"
    assert "waiting for spindle_speed and depth_of_cut" in first.message
    assert first.hardware_id == "chatter_monitor"      # the node's name (root namespace)
    s = harness.send(speed=500.0)
    assert s.verdict == "stale" and s.message == "stale: waiting for depth_of_cut"


def test_every_verdict_on_diagnostics(harness):
    cases = [
        (500.0, 0.3 * MM, "stable", 0),
        (500.0, 0.9 * MM, "near_limit", 1),
        (500.0, 2.0 * MM, "chatter", 2),
        (1650.0, 0.3 * MM, "near_threshold", 1),
        (1900.0, 0.3 * MM, "above_threshold", 2),
        (math.nan, 0.3 * MM, "invalid_input", 2),
    ]
    harness.send(speed=500.0, depth=0.3 * MM)
    for speed, depth, verdict, level in cases:
        harness.send(speed=speed)
        s = harness.send(depth=depth)
        assert (s.verdict, s.level) == (verdict, level), (speed, depth, s)
        assert s.name == STABILITY and "\n" not in s.message
        from chatter_monitor.ros.monitor_node import extra_keys
        from chatter_monitor.core.units import DisplayUnits
        from chatter_monitor.monitor.outputs import display_keys
        assert tuple(s.values) == DIAGNOSTIC_KEYS + display_keys(DisplayUnits("rad_s", "mm")) + extra_keys()
        assert s.number("instability_threshold_rad_s") == 1800.0


def test_values_and_side_topics(harness):
    s = harness.send(speed=1500.0, depth=1.2 * MM)
    assert s.verdict == "chatter"
    assert s.number("spindle_speed_rad_s") == 1500.0
    assert s.number("depth_of_cut_m") == pytest.approx(1.2 * MM)
    assert s.number("limit_depth_m") == pytest.approx(0.85 * MM)
    assert s.number("depth_margin") == pytest.approx((0.85 - 1.2) / 0.85)
    assert s.number("threshold_margin") == pytest.approx(300 / 1800)
    assert s.number("recommended_spindle_speed_rad_s") == 1100.0      # centre of the pocket
    assert s.message.startswith("chatter: depth 1.20 mm is inside the unstable band 0.850-3.10 mm")
    wait_for(lambda: harness.recommended and harness.recommended[-1] == 1100.0, what="recommended")
    wait_for(lambda: harness.margins and harness.margins[-1] == pytest.approx((0.85 - 1.2) / 0.85),
             what="stability margin")
    s = harness.send(speed=500.0, depth=0.3 * MM)
    wait_for(lambda: harness.margins and harness.margins[-1] == pytest.approx(0.7), what="margin")


@pytest.mark.parametrize("speed,depth,fragment", [
    (math.inf, 0.3 * MM, "spindle speed inf rad/s is not a finite number"),
    (-500.0, 0.3 * MM, "spindle speed -500 rad/s is negative"),
    (500.0, -1 * MM, "depth of cut -1.00 mm is negative"),
    (500.0, -math.inf, "depth of cut -inf m"),
    (1e308, 0.3 * MM, "above the map's highest speed"),
    (500.0, 1e9, "beyond the map's maximum depth"),
])
def test_bad_inputs_are_invalid_input_and_the_node_survives(harness, speed, depth, fragment):
    s = harness.send(speed=speed, depth=depth)
    assert (s.verdict, s.level) == ("invalid_input", 2)
    assert fragment in s.message
    assert s.values["limit_depth_m"] == "none"
    wait_for(lambda: harness.margins and math.isnan(harness.margins[-1]), what="NaN margin")
    s = harness.send(speed=500.0, depth=0.3 * MM)      # and it goes on
    assert s.verdict == "stable"
    assert harness.monitor.callback_errors == 0


def test_warnings_on_transitions_only(harness):
    harness.send(speed=500.0, depth=0.3 * MM)
    assert harness.warnings == []
    harness.send(depth=0.9 * MM)                        # -> near_limit
    harness.send(depth=0.92 * MM)                       # still near_limit: no new warning
    harness.send(depth=2.0 * MM)                        # -> chatter
    harness.send(depth=2.5 * MM)
    harness.send(depth=0.3 * MM)                        # -> stable: no warning
    harness.send(speed=1900.0)                          # -> above_threshold
    # the node's own count (every send() waited for that input's status): exactly three
    # published; the listener cannot receive more than were published, so no sleep-and-count
    assert harness.monitor.warning_count == 3
    wait_for(lambda: len(harness.warnings) >= 3, what="three warnings")
    assert len(harness.warnings) == 3, harness.warnings
    near, chatter, above = harness.warnings
    assert near.startswith("near limit: depth 0.900 mm") and "move to 1100 rad/s" in near
    assert chatter.startswith("chatter: depth 2.00 mm") and "reduce depth below" in chatter
    assert above.startswith("above threshold: spindle speed 1900 rad/s") and "reduce speed" in above


def test_hysteresis_through_the_node(harness):
    harness.send(speed=500.0, depth=0.3 * MM)
    assert harness.send(depth=0.81 * MM).verdict == "near_limit"      # margin 0.19
    assert harness.send(depth=0.79 * MM).verdict == "near_limit"      # 0.21: in the band
    assert harness.send(depth=0.785 * MM).verdict == "near_limit"
    assert harness.send(depth=0.77 * MM).verdict == "stable"          # 0.23: cleared
    assert harness.send(depth=0.79 * MM).verdict == "stable"
    assert harness.send(speed=1625.0).verdict == "near_threshold"
    assert harness.send(speed=1600.0).verdict == "near_threshold"     # in the band
    harness.send(depth=0.3 * MM)
    assert harness.send(speed=1590.0).verdict == "near_threshold"     # still above 0.88 x 1800
    assert harness.send(speed=1580.0).verdict == "stable"             # cleared
    # an ERROR is never delayed by the band
    assert harness.send(depth=0.9 * MM).verdict == "chatter"
    assert len(harness.warnings) >= 3


def test_units_rpm_and_mm(harness_factory):
    h = harness_factory(speed_unit="rpm", depth_unit="mm")
    rpm = 500.0 * 60.0 / (2.0 * math.pi)
    s = h.send(speed=rpm, depth=0.3)
    assert s.verdict == "stable"
    assert s.number("spindle_speed_rad_s") == pytest.approx(500.0)
    assert s.number("depth_of_cut_m") == pytest.approx(0.3 * MM)
    assert s.number("limit_depth_m") == pytest.approx(1.0 * MM)


def test_stale_and_idle_heartbeat(harness_factory):
    h = harness_factory(stale_timeout_s=0.3)
    s = h.send(speed=500.0, depth=0.3 * MM)
    assert s.verdict == "stable"
    stale = wait_for(lambda: next((x for x in h.stability if x.verdict == "stale"
                                   and x.stamp_ns > s.stamp_ns), None), timeout=3.0, what="stale")
    # never early (the node's stamps, not this test's clock); late only by the 20 Hz check
    # and the machine's load, bounded by the wait above
    assert (stale.stamp_ns - s.stamp_ns) / 1e9 >= 0.3 - 0.01
    assert stale.level == 3 and "no spindle_speed for" in stale.message \
        and "no depth_of_cut for" in stale.message
    n = len(h.diagnostics)
    wait_for(lambda: len(h.diagnostics) >= n + 2, timeout=3.5, what="two idle heartbeats")
    beats = h.diagnostics[n:]
    assert all(b.verdict == "stale" for b in beats)
    # one beat per diagnostics_period_s (1 s): never faster; later only by scheduling
    # (generous upper bound for 2 shared cores: a missing period would double it)
    spacing = (beats[1].stamp_ns - beats[0].stamp_ns) / 1e9
    assert 0.95 <= spacing < 1.9, spacing
    assert h.send(speed=500.0).verdict == "stale"          # depth still old
    assert h.send(depth=0.3 * MM).verdict == "stable"      # both fresh again


def test_recording_status_without_recording(harness):
    st = wait_for(lambda: harness.recording, what="recording status")[-1]
    assert st.level == 0 and "MCAP off" in st.message and "Rerun off" in st.message


def test_the_recording_status_keeps_its_period_while_inputs_flow(harness):
    """Inputs every 0.1 s for 5 s: each is answered by a stability status, and the
    recording status still goes out every diagnostics_period_s (1 s) -- before, only the
    idle heartbeat sent it, which inputs every evaluation pre-empted: 3 in 12 s, and an
    aggregator's 5 s timeout called the recorder stale."""
    h = harness
    h.send(speed=500.0, depth=0.3 * MM)
    time.sleep(0.2)
    start = time.monotonic()
    with h._lock:
        n = len(h.recording)
    while time.monotonic() - start < 5.0:
        h.send(speed=500.0, depth=0.3 * MM)
        time.sleep(0.1)
    with h._lock:
        beats = [s for s in h.recording[n:] if s.name.endswith(": recording")]
    assert len(beats) >= 4, [b.stamp_ns for b in beats]
    gaps = np.diff([b.stamp_ns for b in beats]) / 1e9
    assert gaps.max() < 1.9, gaps


def test_unwritable_mcap_dir_is_an_error_and_monitoring_goes_on(harness_factory, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    h = harness_factory(mcap_dir=str(blocker / "mcap"))
    st = wait_for(lambda: h.recording, what="recording status")[-1]
    assert st.level == 2 and "MCAP" in st.message and st.values["mcap_error"]
    s = h.send(speed=500.0, depth=2.0 * MM)
    assert s.verdict == "chatter"
    assert h.warnings and h.warnings[-1].startswith("chatter")


def test_mcap_recording_in_process(harness_factory, tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    h = harness_factory(mcap_dir=str(tmp_path / "rec"), hardware_id="bar7")
    h.send(speed=500.0, depth=0.3 * MM)
    h.send(depth=2.0 * MM)
    h.send(speed=math.nan)
    wait_for(lambda: len(h.warnings) >= 2, what="warnings")
    path = h.monitor.recorders.mcap.current_path
    h.close()
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 0
        by_topic: dict[str, list] = {}
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append((message, decoded))
        attachments = {a.name for a in reader.iter_attachments()}
    assert "stability_map.json" in attachments
    assert [m.data for _, m in by_topic["/spindle_speed"]][:1] == [500.0]
    assert math.isnan(by_topic["/spindle_speed"][-1][1].data)
    assert [m.data for _, m in by_topic["/depth_of_cut"]] == [pytest.approx(0.3 * MM),
                                                              pytest.approx(2.0 * MM)]
    assert [m.data for _, m in by_topic["/chatter_monitor/warning"]][0].startswith("chatter")
    stab = [m.status[0] for _, m in by_topic["/diagnostics"]
            if m.status[0].name == STABILITY]
    verdicts = [dict((kv.key, kv.value) for kv in st.values)["verdict"] for st in stab]
    assert verdicts[-3:] == ["stable", "chatter", "invalid_input"]
    assert all(st.hardware_id == "bar7" for st in stab)
    # the margin on every evaluation, the recommended speed on its changes only
    assert len(by_topic["/chatter_monitor/stability_margin"]) >= 4
    recs = [m.data for _, m in by_topic["/chatter_monitor/recommended_spindle_speed"]]
    assert recs and all(repr(a) != repr(b) for a, b in zip(recs, recs[1:])), recs
    assert len(recs) < len(by_topic["/chatter_monitor/stability_margin"])
    assert any(m.status[0].name == RECORDING for _, m in by_topic["/diagnostics"])


def test_callback_never_raises(harness, monkeypatch):
    harness.send(speed=500.0, depth=0.3 * MM)

    def broken(*args, **kwargs):
        raise RuntimeError("boom")
    monkeypatch.setattr(harness.monitor.evaluator, "evaluate", broken)
    harness.pub_depth.publish(Float64(data=0.5 * MM))
    wait_for(lambda: harness.monitor.callback_errors >= 1, what="callback error counted")
    monkeypatch.undo()
    assert harness.send(depth=0.3 * MM).verdict == "stable"


# --------------------------------------------------------------------------- parameters
def test_runtime_parameter_changes(harness):
    mon = harness.monitor
    harness.send(speed=500.0, depth=0.75 * MM)                     # margin 0.25: stable
    result = mon.set_parameters([Parameter("warn_margin", value=0.3)])[0]
    assert result.successful, result.reason
    assert mon.evaluator.warn_margin == 0.3
    assert harness.send(depth=0.75 * MM).verdict == "near_limit"
    # integers for float parameters are accepted
    assert mon.set_parameters([Parameter("stale_timeout_s", value=2)])[0].successful
    assert mon.get_parameter("stale_timeout_s").value == 2.0
    # rejected, with the reason naming the parameter
    bad = mon.set_parameters([Parameter("warn_margin", value=1.5)])[0]
    assert not bad.successful and "warn_margin" in bad.reason
    bad = mon.set_parameters([Parameter("warn_margin", value="lots")])[0]
    assert not bad.successful and bad.reason
    bad = mon.set_parameters([Parameter("hysteresis", value=0.5)])[0]
    assert not bad.successful and "hysteresis" in bad.reason
    bad = mon.set_parameters([Parameter("speed_unit", value="rpm")])[0]
    assert not bad.successful and "read-only" in bad.reason
    assert mon.evaluator.warn_margin == 0.3
    desc = mon.describe_parameter("warn_margin")
    assert desc.description and desc.floating_point_range[0].to_value == 0.9


@pytest.mark.parametrize("params,exc,fragment", [
    ({"speed_unit": "furlongs"}, ConfigError, "speed_unit: 'furlongs' is not one of rad_s, rpm"),
    ({"depth_unit": "inch"}, ConfigError, "depth_unit"),
    ({"warn_margin": 2.0}, ConfigError, "warn_margin: must be in [0, 0.9], got 2"),
    ({"hardware_id": 5}, ConfigError, "hardware_id: expected a string"),
    ({"rerun_mode": True}, ConfigError, "rerun_mode: got the boolean true"),
    ({"rerun_mode": "record"}, ConfigError, "rerun_mode: 'record' is not one of"),
    ({"rerun_mode": "save"}, ConfigError, "rerun_path: required when rerun_mode is save"),
    ({"stability_map": "/nonexistent/map.json"}, MapFileError, "no such stability map file"),
    ({"stability_map": ""}, ConfigError, "no stability map given"),
])
def test_startup_errors(context, map_file, params, exc, fragment):
    from chatter_monitor.ros.monitor_node import MonitorNode
    values = {"stability_map": str(map_file), **params}
    with pytest.raises(exc) as info:
        node = MonitorNode(context=context,
                           parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])
        node.destroy_node()
    assert fragment in str(info.value)
    assert "\n" not in str(info.value)


def test_corrupt_map_file(context, tmp_path):
    from chatter_monitor.ros.monitor_node import MonitorNode
    bad = tmp_path / "map.json"
    bad.write_text('{"format": "chatter_monitor.stability_map", "version": 1}')
    with pytest.raises(MapFileError, match="refused"):
        MonitorNode(context=context, parameter_overrides=[Parameter("stability_map", value=str(bad))])


def test_startup_accepts_ros_yaml_spellings(harness_factory):
    h = harness_factory(rerun_mode=False, stale_timeout_s=3)   # rerun_mode:=off, YAML int
    assert h.monitor.settings["rerun_mode"] == "off"
    assert h.monitor.settings["stale_timeout_s"] == 3.0


# --------------------------------------------------------------------------- Rerun
def test_rerun_save_through_the_node(harness_factory, tmp_path):
    path = tmp_path / "run.rrd"
    h = harness_factory(rerun_mode="save", rerun_path=str(path))
    h.send(speed=500.0, depth=0.3 * MM)
    h.send(depth=2.0 * MM)
    st = wait_for(lambda: [s for s in h.recording if "Rerun" in s.message], timeout=3,
                  what="recording status")[-1]
    assert st.level == 0 and "Rerun save" in st.message
    h.close()
    assert path.exists() and path.stat().st_size > 0


def test_unreachable_rerun_viewer_is_a_warning_and_monitoring_goes_on(harness_factory):
    import socket
    with socket.socket() as s:                     # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    h = harness_factory(rerun_mode="connect", rerun_url=f"rerun+http://127.0.0.1:{port}/proxy")
    st = wait_for(lambda: [s for s in h.recording if s.level == 1], timeout=5,
                  what="WARN recording status")[-1]
    assert "Rerun" in st.message or "rerun" in st.message
    assert h.send(speed=500.0, depth=0.3 * MM).verdict == "stable"
    assert h.send(depth=2.0 * MM).verdict == "chatter"


def test_bad_rerun_url_is_a_startup_error(context, map_file):
    from chatter_monitor.ros.monitor_node import MonitorNode
    with pytest.raises(ConfigError, match="rerun_url"):
        MonitorNode(context=context, parameter_overrides=[
            Parameter("stability_map", value=str(map_file)),
            Parameter("rerun_mode", value="connect"), Parameter("rerun_url", value="ftp://x")])


def test_map_computed_from_cutter_config_and_cached(context, tmp_path, monkeypatch, config_dir):
    from chatter_monitor.monitor import mapcache
    from chatter_monitor.ros.monitor_node import MonitorNode
    calls = []

    def compute(cfg, progress):
        calls.append(cfg.name)
        progress(0.5, "halfway")
        m = make_map()
        m.config_hash = cfg.hash()
        return m
    monkeypatch.setattr(mapcache, "_compute", compute)
    cached = tmp_path / "maps" / "lumped.json.gz"
    params = [Parameter("stability_map", value=str(cached)),
              Parameter("cutter_config", value=str(config_dir / "example4_lumped.yaml"))]
    for _ in range(2):                      # computed once, then reused from the cache
        node = MonitorNode(context=context, parameter_overrides=params)
        assert node.stability_map.system_threshold == 1800.0
        node.destroy_node()
    assert calls == ["example4-lumped"] and cached.exists()


# --------------------------------------------------------------------------- input QoS
def test_best_effort_publisher_is_reported(harness, context):
    from rclpy.qos import qos_profile_sensor_data
    sensor = harness.tester.create_publisher(Float64, "spindle_speed", qos_profile_sensor_data)
    wait_for(lambda: "spindle_speed" in harness.monitor._problems, what="incompatible QoS")
    sensor.publish(Float64(data=500.0))
    harness.pub_depth.publish(Float64(data=0.3 * MM))
    st = wait_for(lambda: [s for s in harness.stability if "input_reliability:=best_effort"
                           in s.message], timeout=3, what="hint on diagnostics")[-1]
    assert st.verdict == "stale" and "waiting for spindle_speed" in st.message
    harness.tester.destroy_publisher(sensor)


def test_best_effort_inputs_match_sensor_publishers(harness_factory):
    from rclpy.qos import qos_profile_sensor_data
    h = harness_factory(input_reliability="best_effort")
    h.pub_speed = h.tester.create_publisher(Float64, "spindle_speed", qos_profile_sensor_data)
    wait_for(lambda: h.pub_speed.get_subscription_count() >= 1, what="match")
    assert h.send(speed=500.0, depth=0.3 * MM).verdict == "stable"
