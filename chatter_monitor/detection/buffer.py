"""Signal chunks: the sample clock, gaps and dropped chunks (no ROS).

A DAQ driver publishes chunks of consecutive samples at a fixed sample rate.
The chunks carry no sample counter (``std_msgs/Float32MultiArray``), so a lost
chunk can only be seen in time: each chunk's stamp (the publisher's source
time when available, else the arrival time) is compared with the time its
last sample should have, counted from the first chunk of the stream.

- later than that by more than ``tolerance_s``: samples are missing -- a
  **gap** (a dropped chunk, a DAQ overrun, a paused publisher).  It is
  reported with its length and the analysis restarts after it: samples on
  both sides of a gap are never stitched into one spectrum.
- earlier: the first chunk was late (transport delay); the clock moves its
  origin back (it keeps the smallest delay seen).
- chunks known lost (``lost_before``: the node counts them from the gaps in
  the DDS publication sequence numbers of a single publisher): a gap whatever
  the lag, so a lost chunk shorter than ``tolerance_s`` (256 samples at 20 kHz
  are 12.8 ms) is not stitched over either; its length is the lag, or the lost
  chunks at this chunk's size when the lag is within the tolerance.
- a chunk that was only late (a stalled publisher that catches up: the
  chunks after it are on time by the old clock within ``confirm_s``) is then
  counted as ``late`` instead of a gap; the analysis restarted anyway (it
  never waits to find out).
- chunks that keep coming earlier than the declared rate allows (a drift of
  the origin beyond ``rate_tolerance`` of the time, after the first 2 s: a
  late first chunk moves it once) mean the declared sample rate is wrong:
  reported once (too few samples show as gaps).

Units: s, Hz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Gap:
    """Samples missing before a chunk: when (stamp of the chunk after it, s) and how long."""

    at_s: float
    missing_s: float
    sample_rate_hz: float
    lost_chunks: int = 0       # known lost (publication sequence numbers), 0: found in time

    @property
    def missing_samples(self) -> int:
        return int(round(self.missing_s * self.sample_rate_hz))


class ChunkClock:
    """Checks that chunks follow each other without missing samples."""

    def __init__(self, sample_rate_hz: float, tolerance_s: float = 0.02,
                 rate_tolerance: float = 0.01, confirm_s: float = 1.0):
        self.fs = float(sample_rate_hz)
        self.tolerance_s = float(tolerance_s)
        self.rate_tolerance = float(rate_tolerance)
        self.confirm_s = float(confirm_s)
        self.gaps = 0
        self.late = 0              # suspected gaps that turned out to be late deliveries
        self.missing_s = 0.0
        self.rate_warning: str | None = None
        self._pending: list | None = None
        self.reset()

    def reset(self) -> None:
        """Start a new stream (the next chunk opens it)."""
        self._origin: float | None = None
        self._count = 0
        self._first_n = 0
        self._first_stamp = 0.0
        self._shift = 0.0
        self._ref = None

    def check(self, n_samples: int, stamp_s: float, lost_before: int = 0) -> Gap | None:
        """Account for a chunk of ``n_samples`` whose last sample was stamped ``stamp_s``,
        ``lost_before`` chunks known lost just before it; returns the gap before it, if any."""
        if lost_before > 0 and self._origin is not None:
            self._pending = None
            lag = stamp_s - (self._origin + (self._count + n_samples) / self.fs)
            missing = lag if lag > self.tolerance_s else lost_before * n_samples / self.fs
            gap = Gap(at_s=stamp_s, missing_s=missing, sample_rate_hz=self.fs,
                      lost_chunks=int(lost_before))
            self.gaps += 1
            self.missing_s += missing
            self.reset()
            self.check(n_samples, stamp_s)
            return gap
        if self._origin is None:
            self._origin = stamp_s - n_samples / self.fs
            self._first_stamp = stamp_s
            self._first_n = n_samples
            self._count = n_samples
            return None
        self._follow_pending(n_samples, stamp_s)
        expected = self._origin + (self._count + n_samples) / self.fs
        lag = stamp_s - expected
        if lag > self.tolerance_s:
            gap = Gap(at_s=stamp_s, missing_s=lag, sample_rate_hz=self.fs)
            self.gaps += 1
            self.missing_s += lag
            # keep the old clock for a while: if later chunks are on time by it, nothing
            # was lost -- this chunk was late (a stalled publisher catching up)
            self._pending = [self._origin, self._count + n_samples, gap]
            self.reset()
            self.check(n_samples, stamp_s)
            return gap
        if lag < 0:
            self._origin += lag
            self._shift += -lag
        self._count += n_samples
        elapsed = stamp_s - self._first_stamp
        if self.rate_warning is None and elapsed > 2.0:
            # the clock's origin moves back whenever chunks come earlier than the declared
            # rate allows: once for a late first chunk, steadily for a wrong rate -- so only
            # the drift after the first 2 s counts
            if self._ref is None:
                self._ref = (stamp_s, self._shift, self._count)
            t_ref, shift_ref, count_ref = self._ref
            span = stamp_s - t_ref
            drift = self._shift - shift_ref
            if span > 3.0 and drift > self.rate_tolerance * span + self.tolerance_s:
                rate = (self._count - count_ref) / span
                self.rate_warning = (f"samples arrive faster than vibration_sample_rate_hz "
                                     f"{self.fs:g} Hz (about {rate:.0f} Hz measured): check the rate")
        return None


    def _follow_pending(self, n_samples: int, stamp_s: float) -> None:
        p = self._pending
        if p is None:
            return
        origin, count, gap = p
        count += n_samples
        p[1] = count
        lag_old = stamp_s - (origin + count / self.fs)
        if lag_old <= self.tolerance_s:          # on time by the old clock: a late chunk
            self.gaps -= 1
            self.late += 1
            self.missing_s -= gap.missing_s
            self._pending = None
        elif stamp_s - gap.at_s > self.confirm_s:   # still late after a while: samples lost
            self._pending = None


class SampleRing:
    """The most recent samples of one contiguous stream (float64 ring buffer)."""

    def __init__(self, capacity: int):
        self.capacity = int(capacity)
        self._buf = np.zeros(self.capacity)
        self._n = 0            # samples stored (<= capacity)
        self.total = 0         # samples appended since the last clear

    def clear(self) -> None:
        self._n = 0
        self.total = 0

    def __len__(self) -> int:
        return self._n

    def append(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=float).ravel()
        if x.size >= self.capacity:
            self._buf[:] = x[-self.capacity:]
            self._n = self.capacity
        else:
            keep = min(self._n, self.capacity - x.size)
            self._buf[:keep] = self._buf[self._n - keep:self._n]
            self._buf[keep:keep + x.size] = x
            self._n = keep + x.size
        self.total += x.size

    def last(self, n: int) -> np.ndarray:
        """The last ``n`` samples (a copy-free view; n <= len)."""
        return self._buf[self._n - n:self._n]

    def resize(self, capacity: int) -> None:
        if capacity == self.capacity:
            return
        keep = self.last(min(self._n, capacity)).copy()
        self.capacity = int(capacity)
        self._buf = np.zeros(self.capacity)
        self._buf[:keep.size] = keep
        self._n = keep.size


__all__ = ["Gap", "ChunkClock", "SampleRing"]
