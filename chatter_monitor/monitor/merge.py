"""The two separate inputs handed on in the order the middleware received them (no ROS).

The node's executor takes ``spindle_speed`` and ``depth_of_cut`` in turn, one
message of each per wait.  When it falls behind on one topic, that topic's
reader queue holds a backlog while the other topic's messages are fresh.  A
fresh depth was then evaluated with the newest speed *taken*, which was
published long before it -- in the replay test under the full suite's load, a
depth at bag time 3.505 s with a speed from 2.940 s, 28 speeds still queued.
Looking back in the other input's history (:meth:`.inputs.InputState.pairing`)
cannot help there: the speeds that belong to the depth have not been taken yet.

:class:`ReceptionOrder` is an ordered merge of the two topics (what
message_filters' TimeSequencer does, without its delay).  Every message the
executor delivers is queued here; before one is handed on, the other topic's
reader is asked, without blocking, for what it holds (``take``), and of the
two queue heads the one the middleware received first goes first.  So the
depth above is handed on after the 28 speeds, and -- with the pairing by
source time -- each input is evaluated with the other as it was when it was
published: the evaluation of the messages in their publication order.

The order is by the reader's reception timestamp (rmw's ``received_timestamp``:
the node's own clock, the same for both topics, whatever the publishers'
clocks; one host's publication and reception orders differ by the transport's
tens of microseconds).  Without one, by the publishers' source times when
both heads have one and they are at most ``max_skew_s`` apart (more is two
hosts whose clocks disagree); else in the order they were queued here.

What it cannot order: a message that has not reached the reader yet (still in
transit) is not waited for.  A wait would delay every evaluation beside a topic
that is published rarely or only on change, and the look-back pairing already
covers the message that arrives late.  At most ``budget`` (32) inputs are
handed on per call, so a backlog is worked off in turns with the executor's
other work (the vibration chunks, the timers), as the executor itself takes
its ready subscriptions in turn: 32 inputs are ~20 ms at the node's ~0.6 ms of
CPU per input (``bench_node_latency.py``: 62-74 % CPU at 1 kHz).  What is left
waits here (at most one message taken per topic, and what the executor
delivered meanwhile) and in the readers, which the executor delivers next; the
node's housekeeping timer drains too, and :meth:`clear` drops it (a node that
is deactivated evaluates nothing).
"""

from __future__ import annotations

import collections
import itertools
from typing import Any, Callable, Mapping


class ReceptionOrder:
    """An ordered merge of input topics by reception time (see the module docstring).

    ``take[name]()`` -- the next message of topic ``name`` from its reader as
    ``(msg, info)``, or None when the reader holds none (never blocks);
    ``handle(name, msg, info)`` -- what the node does with one input;
    ``received_ns(info)`` -- the middleware's reception time (ns) or None;
    ``source_s(info)`` -- the publisher's source time (s) or None."""

    def __init__(self, take: Mapping[str, Callable[[], tuple[Any, Any] | None]],
                 handle: Callable[[str, Any, Any], None],
                 received_ns: Callable[[Any], int | None],
                 source_s: Callable[[Any], float | None],
                 max_skew_s: float | None = 1.0, budget: int = 32):
        self._take = dict(take)
        self._handle = handle
        self._received_ns = received_ns
        self._source_s = source_s
        self.max_skew_s = max_skew_s
        self.budget = budget
        self._queues: dict[str, collections.deque] = {n: collections.deque() for n in self._take}
        self._order = itertools.count()      # the order queued here
        self._busy = False
        self.taken = 0          # messages taken from a reader here (not by the executor)

    def arrived(self, name: str, msg, info) -> None:
        """A message the executor delivered on topic ``name``: queue it, hand on what can go."""
        self._queue(name, msg, info)
        self.drain()

    def _queue(self, name: str, msg, info) -> None:
        self._queues[name].append((next(self._order), self._received_ns(info),
                                   self._source_s(info), msg, info))

    @property
    def pending(self) -> int:
        """Inputs received and not handed on yet."""
        return sum(len(q) for q in self._queues.values())

    def clear(self) -> int:
        """Drop what waits here (not what the readers hold); the number dropped."""
        dropped = self.pending
        for queue in self._queues.values():
            queue.clear()
        return dropped

    def drain(self) -> int:
        """Hand on, in reception order, what waits here and what the readers hold that was
        received before it (at most ``budget``); the number handed on.  A single input
        costs one take of the other reader (~3 us)."""
        if self._busy:                      # a handler that (indirectly) calls back in
            return 0
        self._busy = True
        handed = 0
        try:
            while handed < self.budget and any(self._queues.values()):
                # (nothing waits here: what the readers hold, the executor delivers next)
                for name, queue in self._queues.items():
                    if not queue:           # what the other reader holds, before choosing
                        got = self._take[name]()
                        if got is not None:
                            self.taken += 1
                            self._queue(name, *got)
                heads = [(q[0], name) for name, q in self._queues.items() if q]
                if not heads:
                    break
                name = self._first(heads)
                msg, info = self._queues[name].popleft()[3:]
                handed += 1
                self._handle(name, msg, info)
        finally:
            self._busy = False
        return handed

    def _first(self, heads: list[tuple[tuple, str]]) -> str:
        """The topic whose head goes first (see the module docstring for the keys)."""
        if len(heads) == 1:
            return heads[0][1]
        received = [head[1] for head, _ in heads]
        if None not in received:
            return min(heads, key=lambda h: (h[0][1], h[0][0]))[1]
        sources = [head[2] for head, _ in heads]
        if None not in sources and (self.max_skew_s is None
                                    or max(sources) - min(sources) <= self.max_skew_s):
            return min(heads, key=lambda h: (h[0][2], h[0][0]))[1]
        return min(heads, key=lambda h: h[0][0])[1]
