"""Keep-latest evaluation under overload (no ROS).

The node's input queue (KEEP_LAST 1000) absorbs short stalls without losing a
sample, but under a sustained burst (3-10 kHz) the executor falls behind, and a
plain "evaluate every message" works through a backlog of old samples: the
verdict on /diagnostics then describes where the spindle WAS, seconds ago,
and nothing says that inputs were never judged.

:class:`KeepLatest` decides per received input whether to evaluate it now.  An
input that reached the middleware *before the last evaluation finished* and
has waited in the queue longer than ``max_queue_wait_s`` was queued behind
it: the node is behind.  50 ms, measured: with no tolerance (a burst of 4
alone) the node skipped 12-17 % of a steady 1 kHz stream on a quiet 2-core
machine; with 20 ms it still skipped 0.1-2 % in the latency benchmark, whose
driver shares the two cores: there the queue wait of a steady 1 kHz stream
wandered up to 26 ms while no callback took over 6 ms (a random walk near
saturation, not a backlog; test/benchmarks/bench_node_latency.py).  A real
overload (a 3-10 kHz burst) builds a wait of hundreds of ms within a second
and is still caught.  Inputs behind are still evaluated one by one until
the node has been behind for ``sustain_s`` (100 ms) and for more than
``burst`` inputs in a row: a transient stall is worked off (measured in the
benchmark: the main thread idle 24 ms with inputs pending and nothing in a
callback or the garbage collector -- the 2-core virtual machine took the CPU
away -- and queue waits of 60-70 ms that drain within ~30 ms at 1 kHz), an
arrival rate above what the node can evaluate is not.  The price: under
such an overload the verdict runs up to ~150 ms behind the newest sample
(50 ms of tolerated wait + 100 ms; simulated at 5-10 kHz against 0.4 ms per
evaluation: 72-85 ms on average, at most 100-125 ms), against ~20 ms with
the old rule -- nothing a spindle does in 150 ms changes a stability
verdict, and a steady 1 kHz stream is no longer thinned.  After that an
input's value is still taken (the inputs
always hold the newest value received), but it is evaluated only if
``min_interval_s`` has passed since the last evaluation; otherwise it is
*skipped* (counted in :attr:`skipped`, shown on the recording status as
``inputs_skipped``) and the evaluation is left *pending*.  The node's
housekeeping timer (20 Hz) does a pending evaluation (:meth:`due`) once the
callbacks stop, so the newest sample is always evaluated, nothing older than
``min_interval_s`` of backlog is ever worked through, and at ordinary rates
(an input arriving after the previous evaluation) every input is evaluated.
Inputs that never reach the node (the KEEP_LAST queue overflowed under the
burst, or the publisher's own history dropped them) are counted from the gaps
in the publication sequence numbers (:meth:`sequence`, ``inputs_lost``).
Times are ns of the system clock (rmw's reception timestamps use it).
"""

from __future__ import annotations


def sequence_gap(last: int | None, number: int) -> int:
    """Messages lost between two consecutive messages of one publisher, from their DDS
    publication sequence numbers ``last`` (None: the first) and ``number``; 0 when none or
    when the numbers went back (a restarted publisher starts again at 1)."""
    return 0 if last is None or number <= last + 1 else number - last - 1


class KeepLatest:
    """Whether to evaluate an input now, and how many were skipped (see module docstring)."""

    def __init__(self, min_interval_s: float = 0.05, burst: int = 4, max_queue_wait_s: float = 0.05,
                 sustain_s: float = 0.1):
        self.min_interval_ns = int(min_interval_s * 1e9)
        self.max_queue_wait_ns = int(max_queue_wait_s * 1e9)   # jitter, not a backlog
        self.burst = burst          # queued inputs in a row still evaluated one by one
        self.sustain_ns = int(sustain_s * 1e9)                # ... and for this long
        self._behind_run = 0
        self._behind_since: int | None = None
        self.lost = 0               # inputs the middleware never delivered (sequence gaps)
        self._sequence: dict[str, int] = {}
        self.skipped = 0            # inputs taken but never evaluated on their own
        self.pending = False        # the newest input has not been evaluated yet
        self._last_eval_ns: int | None = None

    def on_input(self, received_ns: int | None, now_ns: int) -> bool:
        """True: evaluate this input now; False: skipped (it was queued behind the last
        evaluation, which is less than ``min_interval_s`` old)."""
        last = self._last_eval_ns
        # queued behind the last evaluation AND waiting longer than ordinary executor jitter
        # (a GC pause, an MCAP chunk being compressed): at 1 kHz a few inputs queue for a
        # few ms without the node being behind; a 3-10 kHz burst builds a wait of tens of ms
        behind = (received_ns is not None and last is not None and received_ns < last
                  and now_ns - received_ns > self.max_queue_wait_ns)
        if behind:
            self._behind_run += 1
            if self._behind_since is None:
                self._behind_since = now_ns
        else:
            self._behind_run, self._behind_since = 0, None
        if self._behind_run <= self.burst or now_ns - self._behind_since < self.sustain_ns \
                or now_ns - last >= self.min_interval_ns:
            return True
        self.skipped += 1
        self.pending = True
        return False

    def sequence(self, topic: str, number: int | None, single_publisher: bool = True) -> None:
        """Count inputs lost before they reached the node (the reader queue overflowed, the
        publisher's history was overwritten) from the gaps in the publication sequence
        number of ``topic``.  Exact for one publisher per topic; with several publishers
        (``single_publisher`` False) their numbers interleave and nothing is counted."""
        if not number or number < 0:
            return
        last = self._sequence.get(topic)
        self._sequence[topic] = number
        if single_publisher:
            self.lost += sequence_gap(last, number)

    def evaluated(self, now_ns: int) -> None:
        """Record that the current inputs were just evaluated (call after the outputs)."""
        self._last_eval_ns = now_ns
        self.pending = False

    def due(self) -> bool:
        """True when a skipped input still waits for its evaluation (call from a timer)."""
        return self.pending
