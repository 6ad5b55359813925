"""The two separate inputs merged in the order the middleware received them
(monitor/merge.py, no ROS).

Readers are deques of (value, info) as rclpy's take gives them (``info`` with the
publisher's ``source_timestamp`` and the reader's ``received_timestamp``, ns);
``handle`` records what the node would evaluate, in order."""

from __future__ import annotations

import collections

import pytest

from chatter_monitor.monitor.merge import ReceptionOrder


def info(received_s, source_s=None):
    """Message info; the source time defaults to the reception time (one host)."""
    source_s = received_s if source_s is None else source_s
    return {"received_timestamp": None if received_s is None else int(received_s * 1e9),
            "source_timestamp": None if source_s is None else int(source_s * 1e9)}


def received_ns(i):
    return i["received_timestamp"]


def source_s(i):
    ts = i["source_timestamp"]
    return None if ts is None else ts / 1e9


def executor(merge, readers):
    """The executor: one message of each ready topic per wait, until the readers are empty."""
    while any(readers.values()):
        for name, q in readers.items():
            if q:
                merge.arrived(name, *q.popleft())


def make(readers, **kw):
    handed = []
    merge = ReceptionOrder(
        {name: (lambda q=q: q.popleft() if q else None) for name, q in readers.items()},
        lambda name, msg, i: handed.append((name, msg)), received_ns, source_s, **kw)
    return merge, handed


def test_a_fresh_input_beside_a_backlog_goes_after_what_was_received_before_it():
    """The replay flake: a depth delivered while 5 older speeds still wait in the speed
    reader is handed on after the speeds received before it, and before the later ones."""
    speeds = collections.deque((f"s{t:.1f}", info(t)) for t in (0.1, 0.2, 0.3, 0.4, 0.5))
    merge, handed = make({"speed": speeds, "depth": collections.deque()})
    merge.arrived("depth", "d0.35", info(0.35))
    assert handed == [("speed", "s0.1"), ("speed", "s0.2"), ("speed", "s0.3"),
                      ("depth", "d0.35"), ("speed", "s0.4")]    # (s0.4: compared with d)
    assert merge.pending == 0 and merge.taken == 4
    executor(merge, {"speed": speeds})        # the executor delivers the rest
    assert handed[-1] == ("speed", "s0.5") and merge.pending == 0


def test_two_backlogs_are_interleaved_by_reception_time():
    """Both readers behind (the executor blocked): whatever the executor delivers first,
    everything comes out in the order it was received."""
    speeds = collections.deque((f"s{t}", info(t)) for t in (0.2, 0.3, 0.5, 0.6, 0.8))
    depths = collections.deque((f"d{t}", info(t)) for t in (0.25, 0.4, 0.7))
    merge, handed = make({"speed": speeds, "depth": depths})
    merge.arrived("speed", "s0.1", info(0.1))        # the executor's take of the speed
    assert [m for _, m in handed] == ["s0.1", "s0.2", "d0.25", "s0.3", "d0.4", "s0.5",
                                      "s0.6", "d0.7", "s0.8"]


def test_a_backlog_older_than_the_skew_limit_and_clocks_apart_keep_the_reception_order():
    """Reception times are the node's own clock: a backlog 1.6 s long (the queue holds
    1000 inputs, ~1 s at 1 kHz) and publishers whose clocks are 100 s apart change
    nothing (by source time with a skew limit of 1 s, the depth would go first in both)."""
    for offset in (0.0, 100.0):                      # the speed publisher's clock ahead
        speeds = collections.deque((f"s{k}", info(10.0 + 0.4 * k, 10.0 + 0.4 * k + offset))
                                   for k in range(5))
        merge, handed = make({"speed": speeds, "depth": collections.deque()}, max_skew_s=1.0)
        merge.arrived("depth", "d", info(11.3))
        assert [m for _, m in handed] == ["s0", "s1", "s2", "s3", "d", "s4"]


def test_without_reception_times_the_source_times_then_the_order_queued():
    def run(t_speed, skew):
        speeds = collections.deque([("s", {"received_timestamp": None,
                                           "source_timestamp": int(t_speed * 1e9)})])
        merge, handed = make({"speed": speeds, "depth": collections.deque()}, max_skew_s=skew)
        merge.arrived("depth", "d", {"received_timestamp": None, "source_timestamp": int(5e8)})
        return [m for _, m in handed]
    assert run(0.1, 1.0) == ["s", "d"]             # published before the depth
    assert run(0.9, 1.0) == ["d", "s"]             # after it
    assert run(100.0, 1.0) == ["d", "s"]           # clocks apart: as queued (depth first)
    assert run(0.1, None) == ["s", "d"]


def test_the_budget_returns_to_the_executor_and_the_rest_keeps_its_order():
    speeds = collections.deque((f"s{k}", info(0.001 * k)) for k in range(1, 11))
    merge, handed = make({"speed": speeds, "depth": collections.deque()}, budget=4)
    merge.arrived("depth", "d", info(0.0055))
    assert [m for _, m in handed] == ["s1", "s2", "s3", "s4"]
    # the executor delivers the next depth before the rest is drained: it queues behind
    merge.arrived("depth", "d2", info(0.0095))
    assert [m for _, m in handed] == ["s1", "s2", "s3", "s4", "s5", "d", "s6", "s7"]
    while merge.drain():                       # the housekeeping timer: what waits here
        pass
    executor(merge, {"speed": speeds})         # the rest of the backlog, delivered
    assert [m for _, m in handed][8:] == ["s8", "s9", "d2", "s10"]
    assert merge.pending == 0


def test_clear_drops_what_waits_here_and_nothing_is_handed_on_twice():
    speeds = collections.deque((f"s{k}", info(0.001 * k)) for k in range(1, 11))
    merge, handed = make({"speed": speeds, "depth": collections.deque()}, budget=4)
    merge.arrived("depth", "d", info(0.0055))
    assert merge.pending == 1                  # d (s5 and later wait in the reader)
    assert merge.clear() == 1 and merge.pending == 0
    assert merge.drain() == 0                  # the rest is the executor's to deliver
    executor(merge, {"speed": speeds})
    assert [m for _, m in handed] == [f"s{k}" for k in range(1, 11)]


def test_a_handler_that_calls_back_in_does_not_reorder():
    speeds = collections.deque([("s2", info(0.2))])
    handed = []
    merge = None

    def handle(name, msg, i):
        handed.append(msg)
        assert merge.drain() == 0          # re-entered: does nothing
    merge = ReceptionOrder({"speed": lambda: speeds.popleft() if speeds else None,
                            "depth": lambda: None}, handle, received_ns, source_s)
    merge.arrived("depth", "d1", info(0.1))
    assert handed == ["d1", "s2"]


@pytest.mark.parametrize("order", [0, 1])
def test_equal_reception_times_go_in_the_order_queued(order):
    a, b = ("speed", "depth") if order == 0 else ("depth", "speed")
    readers = {"speed": collections.deque(), "depth": collections.deque()}
    readers[b].append(("second", info(0.3)))
    merge, handed = make(readers)
    merge.arrived(a, "first", info(0.3))
    assert [m for _, m in handed] == ["first", "second"]
