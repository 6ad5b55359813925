"""The monitor's two inputs and their staleness (no ROS).

Shared by the live node (receipt times from a monotonic clock) and the
offline bag evaluator (recorded log times), so both decide "stale" by the same
rule: stale while either input has never arrived, or is older than the
timeout.  Values are kept as received (topic units); times in ns.

Pairing.  The live node also keeps each input's recent values by the
publisher's source time (:class:`SourceHistory`).  Its executor takes the two
topics in turn, one message each, so when it falls behind on one of them (its
reader queue holds a backlog) that topic's messages arrive late *together with*
the other topic's fresh ones, and the newest-of-each pairing would evaluate a
speed with a depth published later -- in a replay under load, a depth 0.5 s
later.  :meth:`InputState.pairing` evaluates such a late input with the other
input as it was when the late one was published.  The opposite case -- a
fresh input beside a backlog on the other topic, whose matching values have not
been taken yet -- is the node's ordered merge of the two topics
(:mod:`.merge`), which hands the backlog on first.
"""

from __future__ import annotations

import collections

SPEED, DEPTH = "spindle_speed", "depth_of_cut"
OTHER = {SPEED: DEPTH, DEPTH: SPEED}


class SourceHistory:
    """The recent values of one input by their publisher's source time (s, the
    publisher's system clock), in arrival order, at most ``maxlen``."""

    def __init__(self, maxlen: int = 4096):
        self._items: collections.deque = collections.deque(maxlen=maxlen)

    def add(self, source_s: float, value: float) -> None:
        self._items.append((float(source_s), value))

    def at(self, source_s: float) -> tuple[float, float] | None:
        """(source time, value) of the newest input published at or before
        ``source_s``; None when none that old is kept."""
        for t, v in reversed(self._items):
            if t <= source_s:
                return t, v
        return None


class InputState:
    """Latest spindle speed and depth of cut with their receipt times."""

    def __init__(self, stale_timeout_s: float | None = 1.0):
        self.values: dict[str, float | None] = {SPEED: None, DEPTH: None}
        self.seen_ns: dict[str, int | None] = {SPEED: None, DEPTH: None}
        self.source_s: dict[str, float | None] = {SPEED: None, DEPTH: None}
        # 4096: a backlog of 4 s at 1 kHz (the scan goes back only as far as the backlog)
        self.history = {SPEED: SourceHistory(4096), DEPTH: SourceHistory(4096)}
        self.set_timeout(stale_timeout_s)

    def set_timeout(self, stale_timeout_s: float | None) -> None:
        self.timeout_s = stale_timeout_s
        self.timeout_ns = None if stale_timeout_s is None else int(round(stale_timeout_s * 1e9))

    def update(self, name: str, value: float, t_ns: int, source_s: float | None = None) -> None:
        """The newest ``value`` of input ``name``, taken at ``t_ns``; ``source_s`` its
        publisher's source time (s) when known."""
        self.values[name] = value
        self.seen_ns[name] = t_ns
        self.source_s[name] = source_s
        if source_s is not None:
            self.history[name].add(source_s, value)

    def pairing(self, trigger: str, window_s: float
                ) -> tuple[dict[str, float | None], float | None, dict[str, float | None]]:
        """(the values to evaluate input ``trigger`` with, the source-time distance (s)
        between the two -- None when a source time is unknown --, and their source times
        (s, None where unknown)).  The trigger with the other input as it was when the
        trigger was published: the other's newest if it is older, else (the trigger came
        out of a backlog, or the two were taken out of their publication order) the
        other's newest published at or before the trigger, if one is kept -- the pairing
        an offline evaluation of the messages in publication order makes
        (``window_s`` only says whether the two count as paired).  Source
        times further apart than the stale timeout are two publishers' clocks that
        disagree (different hosts): then the newest of each, distance None."""
        other = OTHER[trigger]
        t, t_other = self.source_s[trigger], self.source_s[other]
        if t is None or t_other is None or (self.timeout_s is not None
                                            and abs(t - t_other) > self.timeout_s):
            return self.values, None, dict(self.source_s)
        if t_other > t:
            then = self.history[other].at(t)
            if then is not None:
                return ({trigger: self.values[trigger], other: then[1]}, t - then[0],
                        {trigger: t, other: then[0]})
        return self.values, abs(t - t_other), dict(self.source_s)

    @property
    def complete(self) -> bool:
        return None not in self.values.values()

    def expiry_ns(self) -> int | None:
        """When the older input goes stale (None: an input is missing or no timeout)."""
        if self.timeout_ns is None or not self.complete:
            return None
        return min(self.seen_ns.values()) + self.timeout_ns

    def staleness(self, now_ns: int, problems: dict[str, str] | None = None) -> str | None:
        """Why the inputs are stale at ``now_ns``, or None; ``problems`` (per input,
        e.g. an incompatible-QoS publisher) are appended for the inputs concerned."""
        problems = problems or {}
        missing = [n for n, v in self.values.items() if v is None]
        if missing:
            extra = [problems[n] for n in missing if n in problems]
            return "waiting for " + " and ".join(missing) + ("; " + "; ".join(extra) if extra else "")
        if self.timeout_ns is None:
            return None
        old = [(n, now_ns - t) for n, t in self.seen_ns.items() if now_ns - t > self.timeout_ns]
        if not old:
            return None
        extra = [problems[n] for n, _ in old if n in problems]
        return (", ".join(f"no {n} for {age / 1e9:.1f} s" for n, age in old)
                + f" (stale_timeout_s {self.timeout_s:g})"
                + ("; " + "; ".join(extra) if extra else ""))
