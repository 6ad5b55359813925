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
- a late chunk is **held**, not analysed, until the chunks after it tell:
  one on time by the stream's clock means nothing was lost (a publisher or
  transport that stalled and caught up): the held chunks are handed on as
  contiguous and counted ``late`` (each stamped when it would have come on
  time).  One as late as the one before (the lag
  stays: samples are missing) means a gap before the first held chunk.  A
  burst catching up (each chunk less late by at least half its length) is
  held up to ``hold_s`` of stamps.  So a late chunk costs the analysis the
  wait for the next chunk instead of a restart (a whole analysis window of
  signal before the next decision), and a real gap is reported one chunk later than it would be
  without the hold.  A chunk known lost after held ones (``lost_before``)
  leaves the lag it explains: the held ones were only late, and the loss is
  a gap of its own.  With nothing after them (the stream stopped or paused),
  the caller releases the held chunks (:meth:`ChunkClock.release_held`).
  Stamps that are the sample times themselves (``exact``: a file, a bag's
  log times) have no delivery delay: a lag is a gap at once.
- a gap that later chunks show was a stall longer than the hold (on time by
  the old clock within ``confirm_s``) is taken back and counted ``late``; the
  analysis restarted anyway.
- chunks that keep coming earlier than the declared rate allows (a drift of
  the origin beyond ``rate_tolerance`` of the time, after the first 2 s: a
  late first chunk moves it once) mean the declared sample rate is wrong:
  reported once (too few samples show as gaps).

Units: s, Hz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

HOLD_S = 0.25     # s of stamps a burst of late chunks catching up is held at most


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
    """Checks that chunks follow each other without missing samples, and decides what to
    hand on: :meth:`admit` returns the chunks ready for analysis, each with the gap
    before it; a late chunk is held until the chunks after it tell whether samples were
    lost."""

    def __init__(self, sample_rate_hz: float, tolerance_s: float = 0.02,
                 rate_tolerance: float = 0.01, confirm_s: float = 1.0,
                 hold_s: float = HOLD_S):
        self.fs = float(sample_rate_hz)
        self.tolerance_s = float(tolerance_s)
        self.rate_tolerance = float(rate_tolerance)
        self.confirm_s = float(confirm_s)
        self.hold_s = float(hold_s)
        self.gaps = 0
        self.late = 0              # late chunks with nothing lost (held, or a gap taken back)
        self.missing_s = 0.0
        self.rate_warning: str | None = None
        self._pending: list | None = None
        self._held: list[_Held] = []
        self.reset()

    def reset(self) -> None:
        """Start a new stream (the next chunk opens it)."""
        self._origin: float | None = None
        self._count = 0
        self._first_stamp = 0.0
        self._shift = 0.0
        self._ref = None

    @property
    def held(self) -> int:
        """Late chunks held, waiting for the next to tell whether samples were lost."""
        return len(self._held)

    def admit(self, chunk, n_samples: int, stamp_s: float, lost_before: int = 0,
              exact: bool = False) -> list[tuple[object, Gap | None, float]]:
        """Account for ``chunk`` (any object: it is handed back) of ``n_samples`` whose
        last sample was stamped ``stamp_s`` (s), ``lost_before`` chunks known lost just
        before it.  ``exact``: the stamp is the sample time itself (a file, a bag's
        log times), so a lag is samples missing, at once.

        Returns the chunks to analyse now, in order, each with the gap before it (None:
        contiguous with the one before) and its stamp (s): ``[]`` while a late chunk is
        held, several when the held ones are released -- each then with the stamp it
        would have had on time (counted back from the chunk that showed them late), so
        a decision inside one is dated when its samples were taken."""
        self._follow_pending(n_samples, stamp_s)
        return self._admit(_Held(chunk, int(n_samples), float(stamp_s), 0.0),
                           int(lost_before), exact)

    # ------------------------------------------------------------------ internals
    def _lag(self, n_samples: int, stamp_s: float) -> float:
        """How much later than the stream's clock a chunk ending ``n_samples`` after the
        samples counted so far was stamped (s)."""
        return stamp_s - (self._origin + (self._count + n_samples) / self.fs)

    def _admit(self, c: "_Held", lost_before: int, exact: bool) -> list:
        if self._held:
            return self._after_held(c, lost_before, exact)
        if self._origin is None:
            # chunks known lost (or skipped) before the first of a stream: reported too
            gap = self._gap(c.stamp, self._known_loss(0.0, lost_before, c.n),
                            lost_chunks=lost_before) if lost_before > 0 else None
            self._open(c)
            return [(c.chunk, gap, c.stamp)]
        if lost_before > 0:
            lag = self._lag(c.n, c.stamp)
            gap = self._gap(c.stamp, self._known_loss(lag, lost_before, c.n),
                            lost_chunks=lost_before)
            self._pending = None
            self.reset()
            self._open(c)
            return [(c.chunk, gap, c.stamp)]
        lag = self._lag(c.n, c.stamp)
        if lag > self.tolerance_s:
            if exact:
                gap = self._gap(c.stamp, lag)
                self._restart(gap, c.n)
                self._open(c)
                return [(c.chunk, gap, c.stamp)]
            self._held = [_Held(c.chunk, c.n, c.stamp, lag)]
            return []
        self._advance(c.n, c.stamp, lag)
        return [(c.chunk, None, c.stamp)]

    def _known_loss(self, lag: float, lost_before: int, n_samples: int) -> float:
        """The length (s) of ``lost_before`` chunks known lost: the lag when it shows
        them, else that many chunks of ``n_samples``."""
        return lag if lag > self.tolerance_s else lost_before * n_samples / self.fs

    def _after_held(self, c: "_Held", lost_before: int, exact: bool) -> list:
        """A chunk after held late ones: on time by the stream's clock, they were only
        late (released, nothing lost); still late, catching up (each chunk less late by
        at least half its length) and within ``hold_s``: held too; else samples were
        lost before the first held chunk -- a gap there, and the rest admitted anew.
        (At most ``confirm_s`` of signal is held.)"""
        held_n = sum(h.n for h in self._held)
        lag = self._lag(held_n + c.n, c.stamp)
        if lost_before == 0 and not exact and lag <= self.tolerance_s:
            out = self._release(c.stamp - c.n / self.fs)
            self._advance(c.n, c.stamp, lag)
            return out + [(c.chunk, None, c.stamp)]
        if lost_before > 0 and not exact:
            # chunks lost just before this one: the held ones were only late when the lag
            # is the lost chunks' (the loss gets its own gap, below)
            lost_s = lost_before * c.n / self.fs
            if lag - lost_s <= self.tolerance_s:
                out = self._release(c.stamp - c.n / self.fs - self._known_loss(lag, lost_before, c.n))
                return out + self._admit(c, lost_before, exact)
        first = self._held[0]
        catching_up = lag < self._held[-1].lag - 0.5 * c.n / self.fs
        if lost_before == 0 and not exact and catching_up \
                and c.stamp - first.stamp <= self.hold_s and held_n + c.n <= self.confirm_s * self.fs:
            self._held.append(_Held(c.chunk, c.n, c.stamp, lag))
            return []
        held, self._held = self._held, []
        lags = [h.lag for h in held] + ([lag] if lost_before == 0 else [])
        gap = self._gap(first.stamp, max(min(lags), self.tolerance_s))
        self._restart(gap, held_n + c.n)
        self._open(first)
        out = [(first.chunk, gap, first.stamp)]
        for h in held[1:]:
            out += self._admit(h, 0, exact)
        return out + self._admit(c, lost_before, exact)

    def release_held(self) -> list[tuple[object, None, float]]:
        """The held chunks, handed on as contiguous with the stream (nothing came after
        them to tell: the stream stopped or paused; their DDS sequence showed no loss),
        each stamped on the stream's clock; counted ``late``."""
        if not self._held:
            return []
        held_n = sum(h.n for h in self._held)
        return self._release(self._origin + (self._count + held_n) / self.fs)

    def _release(self, end_s: float) -> list[tuple[object, None, float]]:
        """Hand on the held chunks as contiguous, the last ending at ``end_s`` (s): each
        stamped that far back from it; counted ``late``, one per chunk."""
        held, self._held = self._held, []
        self.late += len(held)
        self._count += sum(h.n for h in held)
        out, after = [], 0
        for h in reversed(held):
            out.append((h.chunk, None, end_s - after / self.fs))
            after += h.n
        return out[::-1]

    def _gap(self, at_s: float, missing_s: float, lost_chunks: int = 0) -> Gap:
        self.gaps += 1
        self.missing_s += missing_s
        return Gap(at_s=at_s, missing_s=missing_s, sample_rate_hz=self.fs,
                   lost_chunks=int(lost_chunks))

    def _restart(self, gap: Gap, n_through: int) -> None:
        """A new stream after ``gap``; the old clock is kept for ``confirm_s`` (the
        ``n_through`` samples since counted on it): if later chunks are on time by it,
        nothing was lost -- the gap was a stall longer than the hold, and is taken back."""
        self._pending = [self._origin, self._count + n_through, gap]
        self.reset()

    def _open(self, c: "_Held") -> None:
        self._origin = c.stamp - c.n / self.fs
        self._first_stamp = c.stamp
        self._count = c.n

    def _advance(self, n_samples: int, stamp_s: float, lag: float) -> None:
        """A chunk on time (``lag`` <= tolerance): counted; an early one moves the origin."""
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


@dataclass(frozen=True)
class _Held:
    chunk: object
    n: int
    stamp: float
    lag: float        # s later than the stream's clock when it came


class SampleRing:
    """The most recent samples of one contiguous stream (float64 ring buffer)."""

    def __init__(self, capacity: int):
        self.capacity = int(capacity)
        self._buf = np.zeros(self.capacity)
        self._n = 0            # samples stored (<= capacity)
        self.total = 0         # samples appended since the last clear
        self.epoch = 0         # clears so far (with ``total``, names a sample for good)

    def clear(self) -> None:
        self._n = 0
        self.total = 0
        self.epoch += 1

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
