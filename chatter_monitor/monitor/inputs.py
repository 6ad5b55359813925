"""The monitor's two inputs and their staleness (no ROS).

Shared by the live node (receipt times from a monotonic clock) and the
offline bag evaluator (recorded log times), so both decide "stale" by the same
rule: stale while either input has never arrived, or is older than the
timeout.  Values are kept as received (topic units); times in ns.
"""

from __future__ import annotations

SPEED, DEPTH = "spindle_speed", "depth_of_cut"


class InputState:
    """Latest spindle speed and depth of cut with their receipt times."""

    def __init__(self, stale_timeout_s: float | None = 1.0):
        self.values: dict[str, float | None] = {SPEED: None, DEPTH: None}
        self.seen_ns: dict[str, int | None] = {SPEED: None, DEPTH: None}
        self.set_timeout(stale_timeout_s)

    def set_timeout(self, stale_timeout_s: float | None) -> None:
        self.timeout_s = stale_timeout_s
        self.timeout_ns = None if stale_timeout_s is None else int(round(stale_timeout_s * 1e9))

    def update(self, name: str, value: float, t_ns: int) -> None:
        self.values[name] = value
        self.seen_ns[name] = t_ns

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
