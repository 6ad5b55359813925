"""Issue 13, node side without ROS: keep-latest under overload (monitor/overload.py) and
the recording status counting what a failed MCAP recorder misses (recording/sinks.py)."""

from __future__ import annotations

from chatter_monitor.monitor.overload import KeepLatest
from chatter_monitor.monitor.settings import DEFAULTS

MS = 1_000_000


def test_inputs_arriving_after_the_last_evaluation_are_all_evaluated():
    k = KeepLatest(min_interval_s=0.05)
    for i in range(1000):            # 1 kHz; each handled 0.5 ms after arrival, 0.2 ms of work
        received = i * MS
        assert k.on_input(received, received + MS // 2)
        k.evaluated(received + MS // 2 + MS // 5)
    assert k.skipped == 0 and not k.due()


def test_a_late_input_that_is_not_behind_is_still_evaluated():
    # send, wait for the status, send: even a 30 ms delay in the executor is no backlog
    k = KeepLatest(min_interval_s=0.05)
    k.evaluated(100 * MS)
    assert k.on_input(101 * MS, 131 * MS) and k.skipped == 0


def test_a_backlog_is_skipped_but_counted_and_the_newest_is_left_pending():
    # the shedding mechanics with the tolerances at (nearly) zero; the shipped defaults
    # are test_an_input_rate_above_the_evaluation_rate_is_shed_after_100_ms
    k = KeepLatest(min_interval_s=0.05, max_queue_wait_s=0.02, sustain_s=0.0)
    # a 10 kHz burst (1000 inputs in 0.1 s) worked through at 200 us per callback
    evaluated, waits, now = [], [], 0
    for i in range(1000):
        received = i * MS // 10
        now = max(now, received) + MS // 5
        if k.on_input(received, now):
            evaluated.append(i)
            waits.append(now - received)
            k.evaluated(now)
    # the queue wait grows by 0.1 ms per input: inputs are evaluated one by one until
    # they have waited 20 ms (the first ~200), after that a run of at most burst + 1
    # every 50 ms
    first_skipped = next(i for i in range(1000) if i not in evaluated)
    assert 195 <= first_skipped <= 206, first_skipped
    late = [w for i, w in zip(evaluated, waits) if i > first_skipped]
    assert len(late) <= (now / (50 * MS) + 1) * (k.burst + 1), late
    assert k.skipped == 1000 - len(evaluated) > 700
    assert k.due()                               # the newest is evaluated by the timer
    k.evaluated(now + 10 * MS)
    assert not k.due()


def test_a_queue_wait_wandering_near_saturation_is_no_backlog():
    """The latency benchmark's 1 kHz stream on two shared cores: now and then the node is
    slowed for a while (here 25 inputs at 1.9 ms each, every 700), the queue wait climbs
    (measured there: up to 26 ms) and recovers; nothing is skipped."""
    k = KeepLatest()
    now, worst = 0, 0
    for i in range(5000):
        received = i * MS
        start = max(now, received)
        worst = max(worst, start - received)
        assert k.on_input(received, start), (i, (start - received) / MS)
        now = start + (19 * MS // 10 if i % 700 < 25 else 4 * MS // 10)
        k.evaluated(now)
    assert 20 * MS < worst < 50 * MS, worst / MS       # the case the 50 ms tolerance is for
    assert k.skipped == 0


def test_a_transient_stall_is_worked_off_input_by_input():
    """The benchmark's 2-core VM: the node gets no CPU for 70 ms now and then (inputs pile
    up, waiting up to 70 ms), then works through them at 0.3 ms each: nothing skipped."""
    k = KeepLatest()
    now, worst = 0, 0
    for i in range(5000):
        received = i * MS
        start = max(now, received)
        if i % 1000 == 500:
            start += 70 * MS
        worst = max(worst, start - received)
        assert k.on_input(received, start), (i, (start - received) / MS)
        now = start + 3 * MS // 10
        k.evaluated(now)
    assert worst >= 70 * MS and k.skipped == 0


def test_an_input_rate_above_the_evaluation_rate_is_shed_after_100_ms():
    """A 5 kHz burst at 0.4 ms per evaluation (defaults): one by one until the node has been
    behind (wait > 50 ms) for 100 ms, then skipped; the queue wait stays bounded."""
    k = KeepLatest()
    now, first_skip, waits = 0, None, []
    for i in range(10000):                       # 2 s at 5 kHz
        received = i * MS // 5
        start = max(now, received)
        if k.on_input(received, start):
            waits.append(start - received)
            now = start + 4 * MS // 10
            k.evaluated(now)
        else:
            now = start + MS // 100              # taking the value only
            first_skip = i if first_skip is None else first_skip
    # the backlog grows 0.2 ms per input: a 50 ms wait after ~250 inputs, then 100 ms of
    # evaluations (~250 more) before the first skip
    assert first_skip is not None and 300 < first_skip < 800, first_skip
    # it cycles: shed until the wait is under 50 ms, one by one again; the verdict is never
    # more than ~150 ms (50 ms tolerated + 100 ms sustained) behind the newest input
    assert k.skipped > 3000 and max(waits) <= 150 * MS, (k.skipped, max(waits) / MS)


def test_jitter_at_1_khz_is_no_backlog():
    """A steady 1 kHz stream whose callbacks are held up now and then (a 5 ms stall every
    100 inputs: garbage collection, an MCAP chunk) is evaluated input by input."""
    k = KeepLatest()
    now = 0
    for i in range(2000):
        received = i * MS
        now = max(now, received) + (5 * MS if i % 100 == 0 else 0) + MS // 5
        assert k.on_input(received, now), i
        k.evaluated(now)
    assert k.skipped == 0


def test_a_speed_and_a_depth_published_together_are_both_evaluated():
    k = KeepLatest()
    k.evaluated(0)
    assert k.on_input(10 * MS, 10 * MS + 100)          # speed
    k.evaluated(10 * MS + 300)
    assert k.on_input(10 * MS + 50, 10 * MS + 400)     # depth, queued behind the speed
    assert k.skipped == 0


def test_unknown_reception_time_is_evaluated():
    k = KeepLatest()
    k.evaluated(10**12)
    assert k.on_input(None, 10**12 + 1) and k.skipped == 0


def _settings(tmp_path):
    s = dict(DEFAULTS)
    s.update(mcap_dir=str(tmp_path / "rec"), rerun_mode="off", cutter_config="")
    return s


def test_mcap_dropped_counts_after_recording_fails(tmp_path):
    from chatter_monitor.recording.sinks import Recorders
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


def test_sequence_gaps_count_lost_inputs_for_one_publisher():
    k = KeepLatest()
    for n in (1, 2, 3, 7, 8, 20):
        k.sequence("/spindle_speed", n)
    assert k.lost == 3 + 11
    k.sequence("/spindle_speed", 5)              # a restarted publisher: new baseline, no count
    k.sequence("/spindle_speed", 6)
    k.sequence("/depth_of_cut", 1)
    k.sequence("/depth_of_cut", 4)
    assert k.lost == 14 + 2
    k.sequence("/spindle_speed", 100, single_publisher=False)   # several publishers: not counted
    assert k.lost == 16
    k.sequence("/spindle_speed", None)           # no sequence number from the middleware
    assert k.lost == 16
