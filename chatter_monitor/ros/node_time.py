"""The monitor's clocks and its /diagnostics schedule.

:class:`NodeTime`
    Stamps (statuses, recordings) are the node's ROS time, so with
    ``use_sim_time:=true`` they follow ``/clock``.  Input ages and the
    diagnostics period are measured on the ROS clock under sim time and on the
    steady clock otherwise (wall-clock jumps never make inputs stale).  Under
    sim time the clock itself is judged: none received yet, or not advanced
    for ``stale_timeout_s`` of steady time, is a reason for STALE.
    ``use_sim_time`` is cached (the 1 kHz path asks several times per input)
    and refreshed by the node's 20 Hz timer.
:class:`DiagnosticsSchedule`
    diagnostic_updater's rule: publish every period, and at once on a change
    of level or verdict; a sim clock that does not advance keeps the steady
    heartbeat (whose status then says STALE).
:func:`received_ns`
    A message's reception time, which orders the two inputs
    (:mod:`.monitor.merge`).
:func:`source_time_s`
    A message's publisher source time, which pairs the inputs
    (:meth:`.monitor.inputs.InputState.pairing`) and dates the depth at a chatter
    decision (:mod:`.vibration`).
"""

from __future__ import annotations

import time


def source_time_s(info) -> float | None:
    """The publisher's source timestamp (s, its system clock) of a message from its
    message info (rclpy's dict, or an object with ``source_timestamp``), None if unknown."""
    if info is None:
        return None
    ts = info.get("source_timestamp") if isinstance(info, dict) else getattr(
        info, "source_timestamp", None)
    return ts / 1e9 if ts else None


def received_ns(info) -> int | None:
    """The middleware's reception timestamp (ns, this host's system clock) of a message
    from its message info (rclpy's dict), None if unknown."""
    ts = info.get("received_timestamp") if isinstance(info, dict) else None
    return ts or None


class NodeTime:
    """Time as the monitor uses it (see the module docstring)."""

    def __init__(self, node):
        self._node = node
        self._clock = node.get_clock()          # the object never changes; its source may
        self._sim: bool | None = None
        self._last = (None, 0)                  # (ROS time, steady time it was first seen)

    def refresh(self) -> None:
        """Forget the cached use_sim_time (call at a few Hz)."""
        self._sim = None

    def stamp_ns(self) -> int:
        """ROS time (sim time under use_sim_time)."""
        return self._clock.now().nanoseconds

    def sim(self) -> bool:
        sim = self._sim
        if sim is None:
            sim = self._sim = bool(getattr(self._clock, "ros_time_is_active", False))
        return sim

    def age_now_ns(self) -> int:
        """The clock input ages and the diagnostics period are measured on."""
        return self._clock.now().nanoseconds if self.sim() else time.monotonic_ns()

    def problem(self, stale_timeout_s: float) -> str | None:
        """Under sim time: why the ROS clock cannot be trusted (none yet, or stopped)."""
        if not self.sim():
            return None
        now = self.stamp_ns()
        steady = time.monotonic_ns()
        last, since = self._last
        if now != last:
            self._last = (now, steady)
            since = steady
        if now == 0:
            return "use_sim_time is true but no /clock has been received"
        stopped_s = (steady - since) / 1e9
        if stopped_s > stale_timeout_s:
            return f"use_sim_time is true and /clock has not advanced for {stopped_s:.1f} s"
        return None


class DiagnosticsSchedule:
    """When the next /diagnostics is due (see the module docstring)."""

    def __init__(self, clock: NodeTime, period_s: float, stale_timeout_s: float):
        self.clock = clock
        self.set(period_s, stale_timeout_s)
        self.last = (None, None)                # (level, verdict) last published
        self.last_ns: int | None = None         # its time on clock.age_now_ns()
        self.last_steady_ns = 0

    def set(self, period_s: float, stale_timeout_s: float) -> None:
        self.period_ns = int(period_s * 1e9)
        self.stale_timeout_s = stale_timeout_s

    def due(self, level: int, verdict: str) -> bool:
        """A change of level or verdict, or the period elapsed."""
        return (level, verdict) != self.last or self.period_elapsed()

    def period_elapsed(self) -> bool:
        if self.last_ns is None:
            return True
        if self.clock.age_now_ns() - self.last_ns >= self.period_ns:
            return True
        return (self.clock.sim()
                and time.monotonic_ns() - self.last_steady_ns >= self.period_ns
                and self.clock.problem(self.stale_timeout_s) is not None)

    def published(self, level: int, verdict: str) -> None:
        self.last = (level, verdict)
        self.last_ns = self.clock.age_now_ns()
        self.last_steady_ns = time.monotonic_ns()


__all__ = ["NodeTime", "DiagnosticsSchedule"]
