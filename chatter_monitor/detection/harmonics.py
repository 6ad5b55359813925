"""Removing the spindle harmonics from a segment of the signal (no ROS).

The comb of :mod:`.spectrum` *masks* the bins around every spindle harmonic: a
Kaiser window (beta 10) keeps a 75 dB forced line's leakage within 5 bins, but
its main lobe is 3.3 bins wide on either side, so a chatter line closer than
about four bins to any multiple of the spindle frequency -- a strong line or an
absent one, the comb cannot tell -- is masked with it; only the fine analysis
(4x longer segments: 4x the data) hears it.  Subtracting the harmonics first
leaves the chatter where it is:

1. the spindle frequency is refined from the segment itself
   (:func:`spindle_frequency_hz`: the strongest harmonics' frequencies by Newton
   steps on the windowed DTFT's power, power-weighted, / k).  The speed topic
   gives it to ~1e-4; the projection needs ~1e-6 at the 40th harmonic of a
   16-revolution segment (the residual of a line whose frequency is off by e
   cycles over the segment is (pi e)^2 / 3 of its power);
2. every harmonic k f (k = 1..K) is fitted by least squares over the segment
   (rectangular weight, so a chatter line 1.8 bins from a harmonic leaks only
   sinc^2 = -20 dB of its power into that harmonic's fit) and subtracted
   (:func:`remove_harmonics`: the harmonics' DTFTs by one chirp-z transform, the
   normal equations' Gram matrix in closed form).

What is left is the non-synchronous part: noise, chatter, a speed ripple's
sidebands (not at k f), and whatever of each harmonic the speed's change within
the segment did not let the fit take.  The detector measures that last part
(``ChatterDetector._line``) and widens the comb by it.

Units: Hz, s; samples in any unit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_toeplitz

from chatter_monitor.core.median import median
from chatter_monitor.detection.spectrum import (LEAKAGE_ENVELOPE, kaiser_window, noise_floor,
                                                range_mask, window_samples)

#: harmonics used to refine the spindle frequency (the strongest ones)
REFINE_HARMONICS = 4
REFINE_STEPS = 2
#: harmonics' estimates of the spindle frequency that agree within this (relative)
AGREE = 3e-6


def spindle_frequency_hz(frame: np.ndarray, sample_rate_hz: float, f0_hz: float,
                         tolerance: float, k_max: int) -> float:
    """The spindle frequency (Hz) within ``f0_hz`` x (1 +- ``tolerance``) that the
    segment ``frame`` (mean removed) shows: the ``REFINE_HARMONICS`` strongest harmonics
    (k <= ``k_max``) in its Kaiser spectrum, each line's frequency by Newton steps on the
    windowed DTFT's power |X(f)|^2 (started at k f0, steps at most half a bin), the
    power-weighted mean of the f_k / k that agree with their median (none agreeing: the
    nearest to it, both middle ones of an even number).  ``f0_hz`` when no harmonic
    shows."""
    n = frame.size
    if n < 16 or f0_hz <= 0 or k_max < 1:
        return float(f0_hz)
    xw = frame * kaiser_window(n)
    spec = np.abs(np.fft.rfft(xw)) ** 2
    df = sample_rate_hz / n
    ks = np.arange(1, k_max + 1)
    idx = np.round(ks * f0_hz / df).astype(int)
    inside = idx < spec.size - 1
    ks, idx = ks[inside], idx[inside]
    if ks.size == 0:
        return float(f0_hz)
    power = spec[idx]
    strongest = np.argsort(power)[::-1][:REFINE_HARMONICS]
    k = ks[strongest].astype(float)
    weight = power[strongest]
    wt = 2.0 * np.pi * np.arange(n) / sample_rate_hz
    f = k * f0_hz
    live = np.ones(k.size, dtype=bool)
    for _ in range(REFINE_STEPS):              # Newton on |X(f)|^2, all lines at once
        e = xw[None, :] * phasors(2.0 * np.pi * f / sample_rate_hz, n)
        et = e * wt
        a = e.sum(axis=1)
        da = -1j * et.sum(axis=1)                       # d/df of sum x w e^(-i 2 pi f t)
        d2a = -(et * wt).sum(axis=1)
        grad = 2.0 * np.real(np.conj(a) * da)
        curv = 2.0 * (np.abs(da) ** 2 + np.real(np.conj(a) * d2a))
        live &= curv < 0                # (not on a peak's crest: keep the last estimate)
        step = np.where(live, -grad / np.where(curv < 0, curv, -1.0), 0.0)
        f = f + np.clip(step, -0.5 * df, 0.5 * df)
    # (a line that walked out of the speed's uncertainty is no harmonic: chatter growing
    # 1.9 bins beside an absent one pulled the estimate 2e-5 off)
    keep = np.abs(f - k * f0_hz) <= k * f0_hz * tolerance + 0.5 * df
    if not keep.any():
        return float(f0_hz)
    est, weight = f[keep] / k[keep], weight[keep]
    # the estimates that agree with their median (one pulled line is left out); when none
    # do, the nearest to it -- of an even number, the two middle ones, which lie at the
    # same distance from their mean (taking one of them by the rounding of that distance
    # moved the estimate by up to the whole tolerance between a CPU's AVX2 and AVX-512
    # arithmetic, 2e-3 under a 0.3 % speed ripple)
    med = float(median(est))
    off = np.abs(est - med)
    agree = off <= max(AGREE * med, float(off.min()) + 1e-12 * med)
    total = np.sum(weight[agree])
    if not total > 0:                 # no power at any harmonic (a silent stretch)
        return float(f0_hz)
    f_hat = float(np.sum(est[agree] * weight[agree]) / total)
    return float(np.clip(f_hat, f0_hz * (1 - tolerance), f0_hz * (1 + tolerance)))


def phasors(omega: np.ndarray, n: int) -> np.ndarray:
    """exp(-i omega_l m) for m = 0..n-1, (L, n), ``omega`` (L,) in rad per sample.

    By two tables of ~sqrt(n) exponentials a row, exp(-i omega (q B + r)) = exp(-i omega q B)
    exp(-i omega r), and one product each: numpy's complex exponential of an imaginary
    argument is a scalar cos and sin per element (~30 ns); by the tables a 1395-sample
    segment's spindle-frequency refinement took 180 instead of 613 us and its harmonic
    fit 286 instead of 476 us.  The product is within a few units in the last place of
    the phase (``test_phasors_are_the_exponentials``), as the direct exponential is."""
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    if n <= 0:
        return np.ones((omega.size, 0), dtype=complex)
    b = max(1, int(math.ceil(math.sqrt(n))))
    q = -(-n // b)
    low = np.exp(-1j * np.outer(omega, np.arange(b)))               # (L, B)
    high = np.exp(-1j * np.outer(omega, b * np.arange(q)))          # (L, Q)
    return (high[:, :, None] * low[:, None, :]).reshape(omega.size, q * b)[:, :n]


def _chirp(theta: float, size: int) -> np.ndarray:
    """W^(j^2 / 2) = exp(-i theta j^2 / 2), j = 0..size-1 (Bluestein's chirp)."""
    j = np.arange(size, dtype=float)
    return np.exp(-0.5j * theta * j * j)


def _chirp_sum(values: np.ndarray, theta: float, p: int, q: int, m_out: int,
               chirp: np.ndarray | None = None) -> np.ndarray:
    """sum_j values[j] W^((j + p)(m + q)) for m = 0..m_out-1, W = e^(-i theta): Bluestein's
    chirp-z (j m = (j^2 + m^2 - (m - j)^2) / 2: one convolution, three FFTs).  ``chirp``:
    :func:`_chirp` of (theta, max(len(values), m_out)) when the caller has it."""
    v = np.asarray(values, dtype=complex)
    n = v.size
    size = 1 << int(math.ceil(math.log2(n + m_out)))
    if chirp is None:
        chirp = _chirp(theta, max(n, m_out))                     # W^(j^2 / 2)
    a = np.zeros(size, dtype=complex)
    a[:n] = v * chirp[:n]
    if q:
        a[:n] *= phasors(theta * q, n)[0]                        # u_j = v_j W^(j q)
    b = np.zeros(size, dtype=complex)
    b[:m_out] = np.conj(chirp[:m_out])                       # W^(-(m - j)^2 / 2), m - j >= 0
    b[size - n + 1:] = np.conj(chirp[1:n][::-1])             # ... and m - j < 0
    conv = np.fft.ifft(np.fft.fft(a) * np.fft.fft(b))[:m_out]
    out = conv * chirp[:m_out]
    if p:
        out *= np.exp(-1j * theta * p * q) * phasors(theta * p, m_out)[0]   # W^(p (m + q))
    return out


def harmonic_dtft(frame: np.ndarray, sample_rate_hz: float, f_hz: float, k_max: int,
                  chirp: np.ndarray | None = None) -> np.ndarray:
    """sum_n frame[n] exp(-2 pi i k f n / fs) for k = 1..k_max, (K,) (a chirp-z transform)."""
    return _chirp_sum(frame, 2.0 * np.pi * f_hz / sample_rate_hz, 0, 1, k_max, chirp)


def harmonic_synthesis(amplitudes: np.ndarray, sample_rate_hz: float, f_hz: float,
                       n: int, chirp: np.ndarray | None = None) -> np.ndarray:
    """Re sum_k amplitudes[k-1] exp(2 pi i k f t_n), t_n = n / fs, n = 0..n-1 (a chirp-z
    transform the other way)."""
    theta = 2.0 * np.pi * f_hz / sample_rate_hz
    return np.real(np.conj(_chirp_sum(np.conj(amplitudes), theta, 1, 0, n, chirp)))


def remove_harmonics(frame: np.ndarray, sample_rate_hz: float, f_hz: float,
                     k_max: int) -> tuple[np.ndarray, np.ndarray]:
    """(residual, complex amplitudes a_k (K,)) of ``frame`` after its
    least-squares fit by the harmonics k f, k = 1..``k_max``, and a constant
    (rectangular weight; the model a_0 + sum_k Re(a_k exp(2 pi i k f t))) is subtracted.

    The normal equations in the exponentials e^(i k w_1 n), k = -K..K: their Gram matrix
    is the Dirichlet kernel D((j - m) w_1) (closed form, 4K + 1 values) -- a Hermitian
    Toeplitz matrix, solved by Levinson recursion (``scipy.linalg.solve_toeplitz``,
    O(K^2), no BLAS: a dense solve took 0.5 ms single-threaded and 1.7-7.5 ms when
    OpenBLAS spread it over the cores that the node's own threads were using) --, the
    right-hand side the frame's DTFT at the harmonics (:func:`harmonic_dtft`).  A segment
    that is not a whole number of revolutions (the 40 ms minimum: 29.8 revolutions at
    4681 rad/s) couples the harmonics; the exact solve takes that coupling, a DTFT alone
    (orthogonal harmonics) left a 75 dB line 15 dB over the noise."""
    n = frame.size
    r = np.asarray(frame, dtype=float).copy()
    if k_max < 1 or f_hz <= 0:
        return r, np.zeros(max(k_max, 0), dtype=complex)
    w1 = 2.0 * np.pi * f_hz / sample_rate_hz
    half = 0.5 * w1 * np.arange(-2 * k_max, 2 * k_max + 1)
    sin_half = np.sin(half)
    small = np.abs(sin_half) < 1e-12
    kernel = np.where(small, float(n), np.sin(n * half) / np.where(small, 1.0, sin_half)) \
        * np.exp(1j * half * (n - 1))                          # D(d) = sum_n e^(i d w1 n)
    chirp = _chirp(w1, max(n, k_max))              # (the same for the DTFT and the synthesis)
    b = harmonic_dtft(r, sample_rate_hz, f_hz, k_max, chirp)  # <x, e^(i k w1 n)>, k > 0
    rhs = np.concatenate([np.conj(b[::-1]), [r.sum()], b])     # k = -K..K
    # G c = rhs, G[m, j] = <e^(i k_j w1 n), e^(i k_m w1 n)> = D(k_j - k_m): first column
    # D(-m), first row D(j)
    c = solve_toeplitz((kernel[2 * k_max::-1], kernel[2 * k_max:]), rhs, check_finite=False)
    amps = 2.0 * c[k_max + 1:]
    r -= harmonic_synthesis(amps, sample_rate_hz, f_hz, n, chirp) + float(np.real(c[k_max]))
    return r, amps


#: a harmonic's claim in the residual spectrum, at least (bins either side of k f, plus
#: k times the spread of the segments' spindle frequencies)
MIN_CLAIM_BINS = 1.0
#: segments a residual_spectrum cache keeps (the short and the fine windows' latest), and
#: how far (a fraction of its length) a cached segment may end from the one asked for
CACHE_SEGMENTS = 16
CACHE_SLIP = 1e-3
#: the strong lines' median leftover share at which a window's fit has failed
FAILED_SHARE = 1e-2
#: harmonics this far (dB per bin) over the floor measure how much of a line the fit leaves
MEASURED_LINE_DB = 30.0
#: a residual peak 1-2 bins from k f is the harmonic's leftover when its mirror image
#: about k f stands within this (dB) of it (an amplitude change's shoulders)
MIRROR_DB = 6.0


@dataclass
class Residual:
    """The window's spectrum after :func:`remove_harmonics` (per segment), with its own
    comb: ``psd`` (unit^2/Hz, Welch mean over the segments), ``mask`` (bins still claimed
    by a harmonic: k f +- the reach of what the fit left of it, at least
    ``MIN_CLAIM_BINS``) and ``floor`` (:func:`.spectrum.noise_floor` of the free bins)."""

    psd: np.ndarray
    mask: np.ndarray
    floor: np.ndarray
    #: each harmonic's fitted line as a peak of this spectrum would stand (unit^2/Hz), (K,)
    line_psd: np.ndarray
    #: k f / bin width, (K,)
    centre_bins: np.ndarray
    #: False: the fit left the strong lines' median share at FAILED_SHARE or more
    ok: bool = True

    def with_lines(self) -> np.ndarray:
        """The residual with every harmonic put back as a one-bin line of its fitted power:
        a speed ripple's sidebands stand clear of their carriers' main lobes here, and the
        carriers' power is there to test them against (:func:`.spectrum.modulation_offset`)."""
        out = self.psd.copy()
        i = np.round(self.centre_bins).astype(int)
        ok = (i >= 0) & (i < out.size)
        np.maximum.at(out, i[ok], self.line_psd[ok])
        return out


def residual_spectrum(x: np.ndarray, sample_rate_hz: float, segment: int, segments: int,
                      f0_hz: float, tolerance: float, f_min_hz: float, f_max_hz: float,
                      cache: dict | None = None, end=None, spread_hz: float = 0.0) -> Residual:
    """The harmonics-removed spectrum of the last :func:`.spectrum.window_samples` of
    ``x`` (``segments`` Kaiser segments, 50 % overlap, as :func:`.spectrum.segment_psds`).

    Each segment's spindle frequency is refined (:func:`spindle_frequency_hz`, within
    ``f0_hz`` x (1 +- ``tolerance``)) and its harmonics up to Nyquist removed.  What the
    fit left of each harmonic is bounded from the strong ones (``MEASURED_LINE_DB`` or more
    over the floor): the residual's peak within a bin of k f (or 1-2 bins off when its
    mirror image about k f stands within ``MIRROR_DB``: an amplitude change's shoulders)
    over the line's own power (from its fitted amplitude, not the lobe's maximum -- a
    chatter line beside an absent harmonic would claim itself); 4 x the median such share over k^2 (a frequency error
    and a speed ripple both leave a share growing as k^2) applies to every harmonic, a
    strong one's own leftover where it is larger; the
    comb then claims, around k f, as far as that leftover's leakage stands over half the
    floor, at least ``MIN_CLAIM_BINS``, plus k times the frequency spread (the segments'
    estimates', or ``spread_hz``, the speed readings' half range, if larger).

    ``cache`` (a dict the caller keeps) and ``end`` ((stream, samples so far): the window's
    last sample) let consecutive windows share their segments' work: at a hop of a quarter
    segment every segment is the newest of one window and the oldest of the next but one.
    (A segment's refined frequency does not depend on the reading it started from, within
    the tolerance; the cache keeps at most ``CACHE_SEGMENTS`` segments.)"""
    fs = float(sample_rate_hz)
    n = window_samples(segment, segments)
    x = np.asarray(x, dtype=float)[-n:]
    hop = segment // 2
    w = kaiser_window(segment)
    norm = 2.0 / (fs * np.sum(w ** 2))
    line_gain = np.sum(w) ** 2 / (2.0 * fs * np.sum(w ** 2))   # psd peak of a unit cosine
    f_top = 0.5 * fs
    k_max = max(1, int(math.floor((f_top - fs / segment) / (f0_hz * (1 + tolerance)))))
    psd = np.zeros(segment // 2 + 1)
    line = np.zeros(k_max)
    f_hat = np.zeros(segments)
    for s in range(segments):
        key = None if cache is None or end is None else \
            (end[0], end[1] - (segments - 1 - s) * hop, segment, k_max)
        hit = _cached(cache, key) if key is not None else None
        if hit is None:
            frame = x[s * hop:s * hop + segment]
            frame = frame - frame.mean()
            f_s = spindle_frequency_hz(frame, fs, f0_hz, tolerance, k_max)
            r, amps = remove_harmonics(frame, fs, f_s, k_max)
            hit = (np.abs(np.fft.rfft(r * w)) ** 2 * norm, np.abs(amps) ** 2 * line_gain, f_s)
            if key is not None:
                cache[key] = hit
                while len(cache) > CACHE_SEGMENTS:
                    cache.pop(next(iter(cache)))
        psd += hit[0]
        line += hit[1]
        f_hat[s] = hit[2]
    psd /= segments
    line /= segments
    psd[0] /= 2.0
    if segment % 2 == 0:
        psd[-1] /= 2.0
    freqs = np.fft.rfftfreq(segment, 1.0 / fs)
    df = fs / segment
    f_mean = float(f_hat.mean())
    spread = max(0.5 * float(f_hat.max() - f_hat.min()), float(spread_hz)) + 1e-6 * f_mean
    ks = np.arange(1, k_max + 1)
    centre = ks * f_mean / df
    half = MIN_CLAIM_BINS + ks * spread / df
    out = (freqs < f_min_hz) | (freqs > f_max_hz)
    # a first floor, every harmonic claimed by its minimum
    mask = out | _claims(centre, half, psd.size)
    floor = noise_floor(psd, ~mask)
    # what the fit left of each harmonic: the residual's peak within 2 bins of k f, when
    # that peak lies within a bin of k f (a leftover of the harmonic sits where it was) or
    # when its mirror image about k f stands as high (a line whose amplitude changed
    # inside a segment -- switched on, stepped -- leaves the fit's mean and a pair of
    # shoulders 1-2 bins either side, symmetric as a real envelope's spectrum is: a
    # half-tooth line switched on mid-segment was heard at its +1.5-bin shoulder as
    # chatter at 409 Hz before its period doubling).  Any other peak is something beside
    # the harmonic, one-sided, and says nothing of the fit -- chatter 1.9 bins from
    # harmonic 6 at 1442 rad/s stood 55 dB over the floor there, and claiming by it
    # masked the chatter itself
    inside = np.nonzero(centre < psd.size - 3)[0]
    c = np.round(centre[inside]).astype(int)
    near = np.clip(c[:, None] + np.arange(-2, 3)[None, :], 0, psd.size - 1)
    at = near[np.arange(c.size), np.argmax(psd[near], axis=1)]
    own_floor = floor[c]
    off = at - centre[inside]
    mirror = np.interp(centre[inside] - off, np.arange(psd.size), psd)
    leftover_here = (np.abs(off) <= 1.0) | (mirror >= psd[at] * 10 ** (-MIRROR_DB / 10))
    excess = np.where(leftover_here, np.maximum(psd[at] - 2.0 * own_floor, 0.0), 0.0)
    own = np.zeros(k_max)
    own[inside] = excess
    strong = line[inside] >= own_floor * 10 ** (MEASURED_LINE_DB / 10)
    leftover = own.copy()
    ok = True
    if strong.any():
        frac = excess[strong] / line[inside][strong]
        # the typical share left (k^2-scaled, x4 for its scatter) bounds every harmonic's;
        # a harmonic's own leftover counts where it is larger
        left = 4.0 * float(median(frac / ks[inside][strong] ** 2))
        leftover = np.maximum(line * np.minimum(left * ks ** 2, 1.0), own)
        # the fit failed for this window (the strong lines left 1 % or more: a wrong
        # spindle frequency, a line stepping inside a segment): listen in the masked
        # spectrum instead
        ok = float(median(frac)) < FAILED_SHARE
    over = (leftover / np.maximum(np.interp(centre, np.arange(psd.size), floor), 1e-300))[:, None] \
        * LEAKAGE_ENVELOPE[None, :] > 0.5
    reach = np.where(over.any(axis=1), over.shape[1] - over[:, ::-1].argmax(axis=1), 0.0)
    mask = out | _claims(centre, np.maximum(MIN_CLAIM_BINS, reach) + ks * spread / df, psd.size)
    floor = noise_floor(psd, ~mask)
    return Residual(psd=psd, mask=mask, floor=floor, line_psd=line, centre_bins=centre, ok=ok)


def _cached(cache: dict, key):
    """The cached segment at ``key`` or one ending at most ``CACHE_SLIP`` of its length
    away (the window's segments lie seg // 2 apart, the analyses seg // 4: an odd
    segment length puts a window's oldest segment a sample off the newest of the window
    two analyses before)."""
    hit = cache.get(key)
    if hit is not None:
        return hit
    stream, last, segment, k_max = key
    slip = max(2, int(CACHE_SLIP * segment))
    for k, v in cache.items():
        if k[0] == stream and k[2] == segment and k[3] == k_max \
                and abs(k[1] - last) <= slip:
            return v
    return None


def _claims(centre: np.ndarray, half: np.ndarray, n: int) -> np.ndarray:
    """Bins within ``half`` of each ``centre`` (bins), as a bool mask of n bins."""
    return range_mask(np.clip(np.ceil(centre - half).astype(int), 0, n),
                      np.clip(np.floor(centre + half).astype(int), -1, n - 1), n)
