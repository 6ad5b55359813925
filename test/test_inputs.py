"""InputState: the staleness rule shared by the node and evaluate-bag."""

from chatter_monitor.monitor.inputs import DEPTH, SPEED, InputState


def test_waiting_then_fresh_then_stale():
    s = InputState(stale_timeout_s=1.0)
    assert s.staleness(0) == "waiting for spindle_speed and depth_of_cut"
    s.update(SPEED, 100.0, 0)
    assert s.staleness(0) == "waiting for depth_of_cut"
    assert s.expiry_ns() is None
    s.update(DEPTH, 1e-4, 500_000_000)
    assert s.complete and s.staleness(900_000_000) is None
    assert s.expiry_ns() == 1_000_000_000                  # the older input decides
    assert s.staleness(1_000_000_000) is None              # exactly at the timeout: not yet
    why = s.staleness(1_300_000_000)
    assert why == "no spindle_speed for 1.3 s (stale_timeout_s 1)"
    s.update(SPEED, 110.0, 1_300_000_000)
    assert s.staleness(1_300_000_000) is None


def test_problems_are_named_and_no_timeout():
    s = InputState(stale_timeout_s=None)
    assert "incompatible" in s.staleness(0, {DEPTH: "incompatible QoS"})
    s.update(SPEED, 1.0, 0)
    s.update(DEPTH, 1.0, 0)
    assert s.staleness(10**15) is None and s.expiry_ns() is None


def test_a_late_input_is_paired_with_the_other_as_it_was_when_it_was_published():
    s = InputState(stale_timeout_s=5.0)
    s.update(DEPTH, 1e-4, 0, source_s=100.00)
    s.update(SPEED, 500.0, 0, source_s=100.01)
    s.update(DEPTH, 2e-4, 0, source_s=100.30)
    # taken now, published 0.29 s before the newest depth: the depth of 100.00 s
    s.update(SPEED, 510.0, 0, source_s=100.01)
    values, apart, _ = s.pairing(SPEED, window_s=0.05)
    assert values == {SPEED: 510.0, DEPTH: 1e-4} and abs(apart - 0.01) < 1e-9
    assert s.values == {SPEED: 510.0, DEPTH: 2e-4}            # the newest are untouched
    # a depth published 30 ms after the speed did not exist when the speed was published
    # either (the pairing of an offline evaluation in publication order)
    s.update(SPEED, 520.0, 0, source_s=100.27)
    values, apart, _ = s.pairing(SPEED, 0.05)
    assert values == {SPEED: 520.0, DEPTH: 1e-4} and abs(apart - 0.27) < 1e-9
    # the other published earlier: the newest (its age is the distance)
    s.update(SPEED, 530.0, 0, source_s=100.50)
    values, apart, _ = s.pairing(SPEED, 0.05)
    assert values[DEPTH] == 2e-4 and abs(apart - 0.20) < 1e-9
    # a depth trigger likewise looks back in the speed history
    s.update(DEPTH, 3e-4, 0, source_s=100.28)
    values, apart, sources = s.pairing(DEPTH, 0.05)
    assert values == {SPEED: 520.0, DEPTH: 3e-4} and abs(apart - 0.01) < 1e-9
    assert sources == {SPEED: 100.27, DEPTH: 100.28}           # the speed's as it was then


def test_pairing_without_source_times_or_with_clocks_apart_is_the_newest_of_each():
    s = InputState(stale_timeout_s=5.0)
    s.update(DEPTH, 1e-4, 0, source_s=100.0)
    s.update(SPEED, 500.0, 0)                                  # no source time
    assert s.pairing(SPEED, 0.05)[:2] == ({SPEED: 500.0, DEPTH: 1e-4}, None)
    s.update(SPEED, 510.0, 0, source_s=100.0 - 3600.0)        # another host, an hour behind
    assert s.pairing(SPEED, 0.05)[:2] == ({SPEED: 510.0, DEPTH: 1e-4}, None)
    s.update(SPEED, 520.0, 0, source_s=99.0)                   # older than any depth kept
    s.update(DEPTH, 2e-4, 0, source_s=101.0)
    assert s.pairing(SPEED, 0.05) == ({SPEED: 520.0, DEPTH: 2e-4}, 2.0, {SPEED: 99.0, DEPTH: 101.0})
