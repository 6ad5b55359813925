"""Keep-latest evaluation under overload (no ROS).

The node's input queue (KEEP_LAST 1000) absorbs short stalls without losing a
sample, but under a sustained burst (3-10 kHz) the executor falls behind and a
plain "evaluate every message" works through a backlog of old samples: the
verdict on /diagnostics then describes where the spindle WAS, seconds ago.

:class:`KeepLatest` decides per received input whether to evaluate now.  An
input whose lag (callback time minus the middleware's reception time) is at
most ``max_lag_s`` is evaluated at once.  A lagging input is part of a backlog:
its value is still taken (the inputs always hold the newest value received),
but it is evaluated only if ``min_interval_s`` has passed since the last
evaluation; otherwise it is *skipped* (counted in :attr:`skipped`) and the
evaluation is left *pending*.  A pending evaluation is done by the node's timer
(:meth:`due`) as soon as the callbacks stop, so the newest sample is always
evaluated and nothing older than ``min_interval_s`` is ever worked through.
Times are ns on one clock (the node uses the system clock, as rmw's reception
timestamps do).
"""

from __future__ import annotations


class KeepLatest:
    """Whether to evaluate an input now, and how many were skipped (see module docstring)."""

    def __init__(self, max_lag_s: float = 0.02, min_interval_s: float = 0.05):
        self.max_lag_ns = int(max_lag_s * 1e9)
        self.min_interval_ns = int(min_interval_s * 1e9)
        self.skipped = 0            # inputs taken but never evaluated on their own
        self.pending = False        # the newest input has not been evaluated yet
        self._last_eval_ns: int | None = None

    def on_input(self, received_ns: int | None, now_ns: int) -> bool:
        """True: evaluate this input now; False: skipped (a newer one is queued behind it)."""
        lagging = received_ns is not None and now_ns - received_ns > self.max_lag_ns
        if not lagging or self._last_eval_ns is None \
                or now_ns - self._last_eval_ns >= self.min_interval_ns:
            return True
        self.skipped += 1
        self.pending = True
        return False

    def evaluated(self, now_ns: int) -> None:
        """Record that the current inputs were just evaluated."""
        self._last_eval_ns = now_ns
        self.pending = False

    def due(self) -> bool:
        """True when a skipped input still waits for its evaluation (call from a timer)."""
        return self.pending
