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
