"""Issue 13, node side without ROS: keep-latest under overload (monitor/overload.py) and
the recording status counting what a failed MCAP recorder misses (ros/recorders.py)."""

from __future__ import annotations

from chatter_monitor.monitor.overload import KeepLatest
from chatter_monitor.monitor.settings import DEFAULTS

MS = 1_000_000


def test_fresh_inputs_are_all_evaluated():
    k = KeepLatest(max_lag_s=0.02, min_interval_s=0.05)
    for i in range(1000):                       # 1 kHz, each handled 0.5 ms after arrival
        now = i * MS
        assert k.on_input(now - MS // 2, now)
        k.evaluated(now)
    assert k.skipped == 0 and not k.due()


def test_a_backlog_is_skipped_but_counted_and_the_newest_is_left_pending():
    k = KeepLatest(max_lag_s=0.02, min_interval_s=0.05)
    k.evaluated(0)
    # 10 kHz burst arriving in 0.1 s, worked through from t = 0.2 s at 50 us per message
    evaluated = []
    for i in range(1000):
        received, now = i * MS // 10, 200 * MS + i * MS // 20
        if k.on_input(received, now):
            evaluated.append(i)
            k.evaluated(now)
    # the first lagging input is evaluated (0.2 s since the last evaluation), then one per
    # 50 ms of callback time: the 1000 callbacks take 50 ms, so input 0 and input 1000 * 50/50
    assert evaluated == [0], evaluated
    assert k.skipped == 999
    assert k.due()                               # the newest is evaluated by the timer
    k.evaluated(300 * MS)
    assert not k.due()


def test_unknown_reception_time_is_evaluated():
    k = KeepLatest()
    assert k.on_input(None, 10**12) and k.skipped == 0


def _settings(tmp_path):
    s = dict(DEFAULTS)
    s.update(mcap_dir=str(tmp_path / "rec"), rerun_mode="off", cutter_config="")
    return s


def test_mcap_dropped_counts_after_recording_fails(tmp_path):
    from chatter_monitor.ros.recorders import Recorders
    from synthetic_maps import make_map
    rec = Recorders(_settings(tmp_path), make_map(), qos_profiles={}, chunk_size=4096,
                    say=lambda text, level: None)
    try:
        rec.record("/spindle_speed", "std_msgs/msg/Float64", {"data": 1.0}, 1)
        healthy = rec.status()
        assert healthy["level"] == 0 and "mcap_dropped" not in healthy["values"], healthy

        def broken(*args, **kwargs):
            raise OSError(28, "No space left on device")
        rec.mcap.write = broken                   # the recorder crashes on the next write
        for i in range(5):
            rec.record("/spindle_speed", "std_msgs/msg/Float64", {"data": 1.0}, 2 + i)
        status = rec.status()
        assert status["level"] == 2 and "No space left on device" in status["message"], status
        assert status["values"]["mcap_dropped"] == "5", status        # was 0 before issue 13
    finally:
        rec.close()
