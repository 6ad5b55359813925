"""Averaged spectrum, the spindle-harmonic comb and the noise floor (no ROS).

Why a spectrum with the harmonics removed (and not once-per-revolution
sampling or a time-synchronous average): both of those need the shaft angle
to a small fraction of a revolution over the whole analysis window.  The
monitor only gets the spindle speed as a ~100 Hz topic with encoder noise and
no once-per-revolution pulse; at the 40th harmonic a 2e-4 speed error over a
100-revolution average is already most of a cycle.  A spectrum tolerates it:
the comb removes, around every multiple k f_spin of the spindle frequency
(runout: every harmonic; tooth passing: every S-th), a band that covers the
speed's uncertainty and its change during the window (k times the spindle
frequency's spread) plus the window's main lobe and as much of its leakage
as stands above the noise floor.  What remains is non-synchronous content:
broadband noise and -- when the cut chatters -- a line near a structural mode
that is not locked to the harmonics.

Units: Hz, s; power spectral density in (signal unit)^2/Hz (one-sided).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
# at import, not on first use: scipy.optimize takes ~0.5 s to import, and a live node paid
# it at its first candidate ripple sideband -- the analysis of the chunk where chatter
# first appeared then took 500 ms instead of 20 (bench_node_chatter.py)
from scipy.optimize import brentq
from scipy.special import jv

from chatter_monitor.core.median import median

#: Kaiser window parameter: power 74 dB down 4 bins from a line, 82 dB at 5 (a forced
#: line 75 dB above the noise floor leaks nothing beyond 5 bins); first null at 3.3 bins
KAISER_BETA = 10.0
#: the largest comb half-width, bins, however strong a harmonic
MAX_LEAKAGE_BINS = 40


def segment_length(sample_rate_hz: float, spindle_hz: float, revolutions: float,
                   min_samples: int = 256) -> int:
    """Samples per spectral segment: ``revolutions`` spindle revolutions (so that
    ``revolutions`` bins lie between two spindle harmonics), at least ``min_samples``."""
    if spindle_hz <= 0:
        return int(min_samples)
    return int(max(min_samples, math.ceil(revolutions * sample_rate_hz / spindle_hz)))


def window_samples(segment: int, segments: int) -> int:
    """Samples spanned by ``segments`` window segments of ``segment`` samples at 50 % overlap."""
    return int(segment + (segments - 1) * (segment // 2))


def segment_psds(x: np.ndarray, sample_rate_hz: float, segment: int, segments: int):
    """One-sided PSD of each of the ``segments`` Kaiser segments (beta
    :data:`KAISER_BETA`, 50 % overlap, mean removed per segment) of the last
    :func:`window_samples` samples of ``x``, oldest first; returns (freqs Hz,
    psds (segments, bins), unit^2/Hz)."""
    freqs, psds, _ = _segment_spectra(x, sample_rate_hz, segment, segments)
    return freqs, psds


def _segment_spectra(x: np.ndarray, sample_rate_hz: float, segment: int, segments: int):
    """:func:`segment_psds` and the segments' complex spectra (windowed rfft)."""
    n = window_samples(segment, segments)
    x = np.asarray(x, dtype=float)[-n:]
    hop = segment // 2
    w = _window(segment)
    starts = np.arange(segments) * hop
    frames = np.stack([x[s:s + segment] for s in starts])
    frames = frames - frames.mean(axis=1, keepdims=True)
    spec = np.fft.rfft(frames * w, axis=1)
    psds = np.abs(spec) ** 2 / (sample_rate_hz * np.sum(w ** 2))
    psds[:, 1:] *= 2.0
    if segment % 2 == 0:
        psds[:, -1] /= 2.0
    freqs = np.fft.rfftfreq(segment, 1.0 / sample_rate_hz)
    return freqs, psds, spec


_WINDOWS: dict[int, np.ndarray] = {}


def _window(segment: int) -> np.ndarray:
    w = _WINDOWS.get(segment)
    if w is None:
        w = np.kaiser(segment, KAISER_BETA)
        if len(_WINDOWS) > 64:
            _WINDOWS.clear()
        _WINDOWS[segment] = w
    return w


def _leakage_table(max_bins: int = MAX_LEAKAGE_BINS, pad: int = 64) -> tuple[np.ndarray, float]:
    """Envelope of the window's power spectrum relative to its peak at d = 0..max_bins
    bins (worst case over the bin offset), and the main-lobe half-width in bins."""
    m = 512
    w = np.kaiser(m, KAISER_BETA)
    spec = np.abs(np.fft.rfft(w, m * pad)) ** 2
    spec /= spec[0]
    d = np.arange(spec.size) / pad
    main = float(d[np.argmax(np.diff(spec) > 0)])      # first null
    env = np.array([spec[(d >= k - 0.5) & (d <= k + 0.5)].max() if k < d[-1] else 0.0
                    for k in range(max_bins + 1)])
    return env, main


_LEAKAGE, MAIN_LOBE_BINS = _leakage_table()
MAIN_LOBE_BINS += 0.5          # plus half a bin: the harmonic sits anywhere inside a bin
#: the window's power envelope relative to its peak, d = 0..MAX_LEAKAGE_BINS bins away
LEAKAGE_ENVELOPE = _LEAKAGE
#: the segments' Kaiser window (cached per length)
kaiser_window = _window


@dataclass
class Comb:
    """Bins claimed by the spindle harmonics.

    ``mask`` (bool, per bin) is True for synchronous (forced) bins;
    ``harmonics_hz`` the nominal harmonic frequencies k f_spin below the top of
    the analysed band.
    """

    mask: np.ndarray
    harmonics_hz: np.ndarray
    coverage: float          # fraction of the analysed band claimed by the comb
    #: main-lobe bin range [first, last] of every harmonic that reaches the spectrum, (H, 2)
    lobes: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=int))
    #: the harmonic number k of each lobe (k f_spin), (H,)
    orders: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))


def lobe_sums(values: np.ndarray, lobes: np.ndarray) -> np.ndarray:
    """``values`` (per bin, e.g. a PSD or its noise floor) summed over each lobe's bins
    [first, last] (``Comb.lobes``, (H, 2)); (H,)."""
    cum = np.concatenate([[0.0], np.cumsum(values)])
    return cum[lobes[:, 1] + 1] - cum[lobes[:, 0]]


def harmonic_peaks(psd: np.ndarray, lobes: np.ndarray) -> np.ndarray:
    """The bin of each harmonic's maximum inside its main lobe (``Comb.lobes``)."""
    if lobes.size == 0:
        return np.zeros(0, dtype=int)
    a, b = lobes[:, 0], lobes[:, 1] + 1
    width = int((b - a).max())
    idx = np.minimum(a[:, None] + np.arange(width)[None, :], (b - 1)[:, None])
    return idx[np.arange(idx.shape[0]), np.argmax(psd[idx], axis=1)]


def range_mask(first: np.ndarray, last: np.ndarray, n: int) -> np.ndarray:
    """Bool mask of n bins, True in every range [first, last] (bin indices, inclusive; an
    empty range, first > last, marks nothing)."""
    keep = first <= last
    diff = np.zeros(n + 1, dtype=int)
    np.add.at(diff, first[keep], 1)
    np.add.at(diff, last[keep] + 1, -1)
    return np.cumsum(diff[:n]) > 0


def harmonic_comb(freqs: np.ndarray, psd: np.ndarray, spindle_hz_lo: float, spindle_hz_hi: float,
                  *, f_min_hz: float, f_max_hz: float, floor_level: float | None = None) -> Comb:
    """The comb for a spindle frequency between ``spindle_hz_lo`` and ``spindle_hz_hi``.

    Around harmonic k the comb covers [k f_lo, k f_hi] widened by the window's
    main lobe and by the leakage of that harmonic's own peak down to half the noise
    floor ``floor_level`` (default: the median of the band).  Bins below
    ``f_min_hz`` (DC, very low frequency) and above ``f_max_hz`` (the
    anti-alias filter's roll-off) are claimed too.
    """
    df = float(freqs[1] - freqs[0])
    n = freqs.size
    mask = (freqs < f_min_hz) | (freqs > f_max_hz)
    band = ~mask
    if floor_level is None:
        floor_level = float(median(psd[band])) if band.any() else float(median(psd))
    floor_level = max(floor_level, 1e-300)
    k_max = int(math.floor((f_max_hz + MAX_LEAKAGE_BINS * df) / spindle_hz_lo)) if spindle_hz_lo > 0 else 0
    ks = np.arange(1, k_max + 1)
    lo_c = ks * spindle_hz_lo
    hi_c = ks * spindle_hz_hi
    i0 = np.maximum(0, np.floor(lo_c / df - MAIN_LOBE_BINS)).astype(int)
    i1 = np.minimum(n - 1, np.ceil(hi_c / df + MAIN_LOBE_BINS)).astype(int)
    keep = i0 <= n - 1
    i0, i1, lo_c, hi_c = i0[keep], i1[keep], lo_c[keep], hi_c[keep]
    lobes, orders = np.stack([i0, i1], axis=1), ks[keep]
    if i0.size:
        peak = psd[harmonic_peaks(psd, lobes)]                         # each harmonic's peak
        # leakage distance: the last d where peak x envelope stands above half the floor
        # (a weak harmonic claims only its main lobe above the floor, at least 1.5 bins)
        over = (peak / floor_level)[:, None] * _LEAKAGE[None, :] > 0.5
        last = np.where(over.any(axis=1),
                        over.shape[1] - 1 - np.argmax(over[:, ::-1], axis=1), -1)
        extra = np.maximum(1.5, last + 1.0)
        j0 = np.maximum(0, np.floor(lo_c / df - extra)).astype(int)
        j1 = np.minimum(n - 1, np.ceil(hi_c / df + extra)).astype(int)
        # a harmonic whose widened main lobe reaches the band only from above Nyquist may
        # claim nothing here (j0 > j1, e.g. short segments at 5 kHz): drop it
        mask |= range_mask(j0, j1, n)
    # DC leakage (mean removed per segment, but a drifting offset still leaks)
    dc_ratio = float(psd[0]) / floor_level
    over = np.nonzero(dc_ratio * _LEAKAGE > 0.5)[0]
    if over.size:
        mask[:int(over[-1]) + 2] = True
    harm = ks[ks * spindle_hz_lo <= f_max_hz] * spindle_hz_lo
    coverage = float(mask[band].mean()) if band.any() else 1.0
    return Comb(mask=mask, harmonics_hz=harm, coverage=coverage, lobes=lobes, orders=orders)


#: forced lines at least this far over the floor (dB per bin) are watched for steps:
#: weaker ones leak less than the threshold even when they step
STRONG_LINE_DB = 40.0


def strong_harmonics(psd: np.ndarray, lobes: np.ndarray, floor: np.ndarray,
                     strong_db: float = STRONG_LINE_DB) -> np.ndarray:
    """Which harmonics of a :class:`Comb` (its ``lobes``) peak at least ``strong_db``
    over the local noise ``floor`` (bool per lobe)."""
    if lobes.size == 0:
        return np.zeros(0, dtype=bool)
    centre = (lobes[:, 0] + lobes[:, 1]) // 2
    return psd[harmonic_peaks(psd, lobes)] >= 10 ** (strong_db / 10) * floor[centre]


#: a step of a line's amplitude by the fraction d leaks about d^2 / (pi x)^2 of its power
#: into the bin x bins away; LEAK_BINS: where the comb ends beside a strong line
LEAK_BINS = 5.0
#: a window whose lines' own steps predict this much leakage (dB over the floor) holds a step
LEAK_DB = 10.0
#: a median-level step within this many standard deviations of what the noise moves it
#: by is not one (forced_step_db with a floor)
STEP_NOISE_SIGMAS = 4.0
#: forced_step_db follows the lines' complex amplitudes over up to this many blocks
#: before the window (with ``history``): a change that recurs is a modulation, not a step
HISTORY_BLOCKS = 6


def chatter_family_hz(chatter_hz: float, tooth_hz: float, f_max_hz: float) -> np.ndarray:
    """The lines regenerative chatter at ``chatter_hz`` brings (Hz, up to ``f_max_hz``):
    f_c + j f_T for every integer j, folded to positive frequencies -- the tooth passing
    modulates the chatter vibration, so every line of the family lies as far from a
    spindle harmonic as f_c does (or mirrored)."""
    if not (chatter_hz > 0 and tooth_hz > 0 and f_max_hz > 0):
        return np.zeros(0)
    # the two ladders: r + n f_T (the lines f_c + j f_T) and (f_T - r) + n f_T (their
    # mirrors j f_T - f_c), r = f_c mod f_T
    r = math.fmod(chatter_hz, tooth_hz)
    n = np.arange(int(f_max_hz // tooth_hz) + 2) * tooth_hz
    f = np.concatenate([r + n, (tooth_hz - r) + n])
    return np.unique(f[(f > 0) & (f <= f_max_hz)])


def forced_step_db(x: np.ndarray, sample_rate_hz: float, segment: int, segments: int,
                   lo_hz: np.ndarray, hi_hz: np.ndarray,
                   floor: tuple[np.ndarray, np.ndarray] | None = None,
                   avoid_hz: np.ndarray | None = None, history: np.ndarray | None = None
                   ) -> tuple[float, int] | tuple[float, int, float, float] | None:
    """How abruptly the forced (synchronous) vibration changed inside the analysis
    window: (dB, samples before the window's end by which the largest jump had
    happened at the latest); None without a strong harmonic.

    The window of ``segments`` ``segment``-sample segments is cut into half-segment
    blocks at 50 % overlap; in each block, the power of every strong harmonic (between
    ``lo_hz`` and ``hi_hz``: k f_spin at the window's lowest and highest speed) inside
    the block's main lobe, in dB; the median over the harmonics of each block's
    level gives the window's forced-level history L_j, and the result is the largest
    |L_(j+1) - 2 L_j + L_(j-1)|: a step in the depth jumps it, a ramp (a straight or
    gently bent history) does not.

    Why it matters: a step scales every forced line at once, and the step's spectrum
    falls off only as 1/frequency, so inside one window it spreads a strong line's
    power over the whole band, far outside any comb -- a hard 20 % depth step with
    lines 75 dB over the noise raised the indicator to 16-20 dB at four of the eight
    benchmark speeds, a 100 ms ramp of 9x nowhere over 11 dB.  A chatter line growing
    next to one harmonic moves that harmonic's level only, which the median ignores.

    With ``floor`` ((Hz, noise floor density) of the window) a third and a fourth value:
    the largest leakage (dB over the floor) that one line's own step predicts
    ``LEAK_BINS`` from it, and the same for a change in the newest hop that may be a
    step under way (whether the line's evolution comes back is seen a hop later),
    10 log10(P / floor) + 20 log10(d) - 20 log10(pi LEAK_BINS) for a line of power
    density P at its nominal frequency whose complex amplitude changed by the fraction d.  An
    engagement step changes the lines by different amounts, and a tooth-passing line on
    a mode can stand 40 dB over all the others: a 0.6 dB change of that one line (an arc
    of 90 -> 60 deg at 1112 rad/s) moves no median, yet its leakage was decided as
    chatter 65 Hz beside it, 26-30 dB over the noise.

    ``avoid_hz`` (a candidate chatter line's family, :func:`chatter_family_hz`): harmonics
    whose lobe (widened by a main lobe) holds one of these lines do not enter the median
    level, unless that would leave none.  A chatter line grows into its neighbours'
    lobes, and its family sits beside a whole residue class of harmonics at once
    (k = +-3 mod 8 for 338 Hz at 800 rad/s, 44 Hz from harmonics 3, 11, 27): with 3 of
    6 strong lines growing by 7-37 dB, the median moved 2.3 dB and the chatter itself
    read as a step, holding a 40 dB line at 'waiting' for 150 ms.  The leakage check
    keeps every line (a step's leakage can pose as a candidate beside the one line that
    stepped).  With three teeth or fewer a family line lies beside almost every
    harmonic (each excludes both neighbours), so the median falls back to all lines.

    ``history`` (the signal before and through the window, ending where ``x`` ends):
    the complex amplitudes also over up to ``HISTORY_BLOCKS`` blocks before the
    window.  A step changes a line's evolution once; a change that recurs three or
    more hops away, half as large or more, is a modulation (a speed ripple's phase
    wobble: 0.1 % at 40 Hz changes the evolution of the 5960 Hz tooth-passing line at
    4681 rad/s by ~10 % at every hop, whose "leakage" read as a step at every analysis
    and kept the detector waiting, deaf, through the whole chatter), and neither it
    nor a newest-hop change like it is a step.  The modulation's real sidebands are
    :func:`modulation_offset`'s.
    """
    if lo_hz.size == 0:
        return None
    block = max(16, segment // 2)
    span = window_samples(segment, segments)
    blocks = max(3, 1 + (span - block) // (block // 2))
    if window_samples(block, blocks) > np.asarray(x).size:
        return None
    # (with a floor and a longer ``history``: the same blocks and up to HISTORY_BLOCKS
    # before them in one pass -- the window's are the last ``blocks``, as from x alone)
    hop_b = block // 2
    src, nb = x, blocks
    if floor is not None and history is not None \
            and np.asarray(history).size > window_samples(block, blocks):
        src = np.asarray(history, dtype=float)
        nb = max(blocks, min(1 + (src.size - block) // hop_b, blocks + HISTORY_BLOCKS))
    freqs, psds, spec_all = _segment_spectra(src, sample_rate_hz, block, nb)
    off = nb - blocks                           # blocks before the window's
    psds, spec = psds[off:], spec_all[off:]
    df = float(freqs[1] - freqs[0])
    n = freqs.size
    a = np.clip(np.floor(lo_hz / df - MAIN_LOBE_BINS + 0.5), 0, n - 1).astype(int)
    b = np.clip(np.ceil(hi_hz / df + MAIN_LOBE_BINS - 0.5), 0, n - 1).astype(int) + 1
    cum = np.concatenate([np.zeros((blocks, 1)), np.cumsum(psds, axis=1)], axis=1)
    power = cum[:, b] - cum[:, a]                                   # (blocks, harmonics)
    lines = 10 * np.log10(np.maximum(power, 1e-300) / np.maximum(power[:1], 1e-300))
    use = np.ones(lo_hz.size, dtype=bool)
    if avoid_hz is not None and np.size(avoid_hz):
        v = np.sort(np.asarray(avoid_hz, dtype=float)) / df
        # (the first family line at or beyond each widened lobe's start lies inside it)
        m = np.searchsorted(v, a - MAIN_LOBE_BINS)
        inside = (m < v.size) & (v[np.minimum(m, v.size - 1)] <= b - 1 + MAIN_LOBE_BINS)
        if not inside.all():
            use = ~inside
    level = median(lines[:, use])
    # the largest jump, between blocks i and i + 1 (half-blocks of ``hop`` samples: block
    # i spans [i, i + 2) hop), is largest for a step between their centres, (i + 1) and
    # (i + 2) hop; bound it late by one hop more (the windows' tails)
    jump = np.abs(np.diff(level))
    step = float(np.max(np.abs(np.diff(level, 2))))
    leak = None
    if floor is not None:
        # what the noise alone moves that history by: a line of power P in its lobe with
        # noise N per bin scatters by 10 log10(e) sqrt(2 c N / P) dB per block (c: the
        # window's sum(w^4) n / sum(w^2)^2, 2.54 for this Kaiser), the lines' median by
        # 1.25 / sqrt(M) of that, a second difference by up to sqrt(6) more -- a lone line
        # 35 dB over the floor density scatters by 0.4 dB there, and 0.5 dB read as a step
        # in one window of three while it was the only strong one (a whole chatter)
        w = _window(block)
        c = float(np.sum(w ** 4) * block / np.sum(w ** 2) ** 2)
        nbins = np.maximum(b - a, 1)
        noise = np.array([np.sum(np.interp(freqs[i:j], floor[0], floor[1]))
                          for i, j in zip(a[use], b[use])])
        line = np.maximum(np.mean(power[:, use], axis=0) - noise, 1e-300)
        sigma = 10 * math.log10(math.e) * math.sqrt(float(np.mean(2 * c * noise / nbins[use]
                                                                  / line)))
        sigma *= (1.2533 / math.sqrt(line.size)) if line.size >= 3 else 1.0
        if step <= STEP_NOISE_SIGMAS * math.sqrt(6.0) * min(sigma, 1e3):
            step = 0.0
        # each line's complex amplitude per block at its nominal frequency: the change of
        # its evolution from one hop to the next, |(z3 / z2) / (z2 / z1) - 1|, is the
        # fraction by which a step changed it -- in level or in phase (an engagement step
        # moves one tooth's force pulse: the lines' phases jump) -- while a constant
        # frequency error (the speed reading's) rotates every hop alike
        # (at the bin nearest each line: an offset of up to half a bin rotates every
        # hop alike, as a speed error does)
        mid = 0.5 * (lo_hz + hi_hz)
        bins = np.clip(np.rint(mid / df).astype(int), 0, n - 1)
        ze = spec_all[:, bins]                      # the history's blocks, then the window's
        ze = np.where(np.abs(ze) > 0, ze, 1e-300)
        z = ze[off:]
        re = ze[1:] / ze[:-1]
        change = np.zeros(re.shape)                 # the evolution's change at each hop
        change[1:] = np.abs(re[1:] / re[:-1] - 1.0)
        r = re[off:]                                                # (blocks - 1, harmonics)
        # a step changes the evolution over one or two hops and leaves it as it was
        # (r after ~ r before); a chatter line growing in the lobe changes it for good; a
        # modulation changes it again and again
        nr = r.shape[0]
        frac = np.zeros((max(nr - 2, 1), r.shape[1]))
        for i in range(1, nr - 1):
            j = i + off
            size = change[j]
            back = np.abs(r[i + 1] / r[i - 1] - 1.0)
            if i + 2 < nr:
                back = np.minimum(back, np.abs(r[i + 2] / r[i - 1] - 1.0))
            far = np.concatenate([change[1:max(j - 1, 1)], change[j + 3:]])
            again = far.max(axis=0) if far.shape[0] else np.zeros(r.shape[1])
            frac[i - 1] = np.where((back <= 0.5 * size) & (again < 0.5 * size), size, 0.0)
        # each line's power density at its nominal frequency over the floor's (the
        # same normalisation as segment_psds: a line off its nominal frequency -- not a
        # harmonic -- counts only with what reaches the nominal one)
        dens = np.maximum(np.interp(mid, floor[0], floor[1]), 1e-300)
        over = 2 * np.abs(z) ** 2 / (sample_rate_hz * np.sum(w ** 2)) / dens
        # (a line without power in a block, or without change, predicts 1e-300: not a log of
        # 0, which an underflow of the product gave)
        pred = 10 * np.log10(np.maximum(over[1:1 + frac.shape[0]] * np.maximum(frac, 1e-30) ** 2,
                                        1e-300) / (math.pi * LEAK_BINS) ** 2)
        leak = float(pred.max())
        # the newest hop cannot show yet whether the evolution comes back: its change
        # alone, as a step that may be under way
        newest = change[-1] if nr >= 2 else np.zeros(r.shape[1])
        earlier = change[1:max(change.shape[0] - 3, 1)]
        if earlier.shape[0]:            # (a change like it three or more hops back: a wobble)
            newest = np.where(earlier.max(axis=0) < 0.5 * newest, newest, 0.0)
        pending = float(np.max(10 * np.log10(np.maximum(over[-1] * np.maximum(newest, 1e-30) ** 2,
                                                        1e-300) / (math.pi * LEAK_BINS) ** 2)))
        if leak >= LEAK_DB:              # timed by the line that leaks most
            jump = np.abs(np.diff(np.log(np.abs(z[:, int(np.argmax(pred.max(axis=0)))]))))
    i = int(np.argmax(jump))
    hop = block // 2
    ago = max(0, window_samples(block, blocks) - (i + 3) * hop)
    return (step, ago) if leak is None else (step, ago, leak, pending)


#: a line at least this far under its nearest harmonic may be that harmonic's modulation
#: sideband (dB); its mirror within MIRROR_DB of it; the pairs the k^2 law predicts at the
#: other harmonics, where they stand VISIBLE_DB or more over the floor, within SCALING_DB
MODULATION_BELOW_DB = 10.0
MIRROR_DB = 6.0
VISIBLE_DB = 15.0
SCALING_DB = 6.0
#: only harmonics at most this far under the carrier are checked (dB)
PEER_DB = 10.0
#: one line of a lopsided second pair (a mode's flank) may stand this far (dB) over the
#: force's own sideband that its first pair predicts (``_second_sideband_of``)
LOPSIDED_DB = 12.0


@dataclass(frozen=True)
class Modulation:
    """A modulation of the spindle harmonics found by :func:`modulation_offset`: the
    sideband offset (bins) of the line found, its power over its carrier's (``ratio``)
    at harmonic ``order``; at harmonic k the ratio scales as (k/order)^exponent (2 for
    first sidebands, 2q for q-th ones: the line may be a second or third sideband whose
    first hides in the comb), and the multiples of the offset as its powers."""

    offset_bins: float
    ratio: float
    order: int
    exponent: int = 2         # the ratio scales as (k / order)^exponent


def modulation_offset(psd: np.ndarray, floor: np.ndarray, comb: Comb, i: int) -> Modulation | None:
    """If the line at bin ``i`` is a sideband of a modulation of the spindle harmonics,
    the :class:`Modulation`, else None.

    A ripple of the true spindle speed at f_r (a drive's speed loop) phase-modulates
    every harmonic k f_spin with index beta_k = k f_spin a / f_r: sideband pairs at
    k f_spin +- f_r, equal in power, J1(beta_k)^2 / J0(beta_k)^2 ~ beta_k^2 / 4 of the
    harmonic, so growing as k^2.  Beside a forced line 75 dB over the noise they stand
    out of the noise far from the comb (0.03 % at 40 Hz: ~29 dB) and look like chatter.
    The test: the line stands ``MODULATION_BELOW_DB`` or more under its nearest
    harmonic, its mirror about that harmonic is within ``MIRROR_DB``, and at the other
    harmonics at most ``PEER_DB`` under that one where the k^2 law (k^4, k^6 for a second,
    third sideband) puts the pair ``VISIBLE_DB`` over the floor, both lines
    of the pair are there within ``SCALING_DB`` of the prediction -- at least half of
    them (when there are none, e.g. a sideband of the highest strong harmonic, the
    mirror decides).  A strong ripple breaks that law's small-index form: a second
    sideband whose peers it puts under the noise, or one whose mirror a mode's flank
    weakened, is told by the first pairs (:func:`_second_sideband_of`, the Bessel law of one
    index).  Regenerative chatter has lines f_c + j f_T: one-sided
    about most harmonics, and where it does make a symmetric pair (about a multiple of
    f_T / 2, e.g. f_c and its -1 sideband about f_T / 2) the same offset about the
    tooth-passing harmonics holds nothing, so it fails the last test.
    """
    peaks = harmonic_peaks(psd, comb.lobes)
    if peaks.size < 2:
        return None
    n = psd.size
    # the line's own peak: the bin may be the skirt of a sideband half inside the comb
    i0 = i
    for _ in range(8):
        up = i + 1 if i + 1 < n and psd[i + 1] > psd[i] else i
        down = i - 1 if i > 0 and psd[i - 1] > psd[i] else i
        step = up if psd[up] >= psd[down] else down
        if step == i:
            break
        i = step
    # the climb reached a harmonic itself (its peak near its own frequency, not a line
    # that is merely the maximum of a weak harmonic's widened lobe): the line is no peak
    # of its own but a shoulder of that harmonic's skirt -- a second sideband whose first
    # lies inside the main lobe (0.3 % at 80 Hz, 3487 rad/s: 4280 Hz, 6.4 bins under the
    # 4440 Hz tooth-passing line, 15 dB over the floor on its rising flank): the bin
    # itself is tested
    centre = 0.5 * (comb.lobes[:, 0] + comb.lobes[:, 1])
    own = 0.5 * (comb.lobes[:, 1] - comb.lobes[:, 0]) - MAIN_LOBE_BINS + 1.5
    if np.any((peaks == i) & (np.abs(peaks - centre) <= own)):
        i = i0
    # the carrier: either harmonic beside the line (a ripple faster than half the
    # spindle frequency puts a sideband nearer to the next harmonic than to its own).
    # Not a harmonic whose "peak" is the line itself: a weak harmonic's lobe, widened
    # for the speed's spread, can reach a strong neighbour's sideband, which is then
    # the maximum inside it (0.3 % at 80 Hz, 800 rad/s: the -80 Hz sideband of h24 at
    # 2976 Hz was h23's peak, h24 went untested and the sideband was decided as chatter)
    below = np.nonzero(peaks < i)[0]
    above = np.nonzero(peaks > i)[0]
    nearest = ([int(below[np.argmax(peaks[below])])] if below.size else []) \
        + ([int(above[np.argmin(peaks[above])])] if above.size else [])
    for j in nearest:
        mod = _sideband_of(psd, floor, comb, peaks, i, j)
        if mod is not None:
            return mod
    return None


def _sideband_of(psd, floor, comb: Comb, peaks: np.ndarray, i: int, j: int) -> Modulation | None:
    """:func:`modulation_offset`'s test of the line at bin i as a sideband of harmonic j."""
    n = psd.size
    off = int(i - peaks[j])
    p_line = float(psd[i])
    carrier = float(psd[peaks[j]])
    if off == 0 or carrier < p_line * 10 ** (MODULATION_BELOW_DB / 10):
        return None

    def side(c: int, o: int) -> float | None:
        q = c + o
        return None if q < 1 or q > n - 2 else float(psd[q - 1:q + 2].max())

    mirror = side(int(peaks[j]), -off)
    if mirror is None or abs(10 * math.log10(max(mirror, 1e-300) / p_line)) > MIRROR_DB:
        # (a line on a mode's flank: the structure weighs the force's sidebands by its
        # response at each, and a pair is lopsided -- 0.3 % at 40 Hz, 1442 rad/s: the second
        # pair about the 3671 Hz tooth-passing line 31 and 41 dB under it)
        return _second_sideband_of(psd, floor, comb, peaks, i, j, p_line / carrier,
                                   lopsided=True)
    r0 = 0.5 * (p_line + mirror) / carrier
    k0 = float(comb.orders[j])
    # the law at the peers: the q-th sidebands' power ratio scales as (k/k0)^(2q); the line
    # may be a first, second or third sideband (q unknown: the first may hide in the comb)
    any_visible = False
    for q in (1, 2, 3):
        visible = matched = 0
        for m in range(peaks.size):
            if m == j:
                continue
            c = int(peaks[m])
            if psd[c] < carrier * 10 ** (-PEER_DB / 10):
                continue            # a much weaker harmonic: its pair is drowned by the others'
            ratio = r0 * (float(comb.orders[m]) / k0) ** (2 * q)
            pred = float(psd[c]) * ratio
            if ratio > 0.25 or pred < floor[c] * 10 ** (VISIBLE_DB / 10):
                continue            # beyond the small-index law, or under the noise
            lo, hi = side(c, -off), side(c, off)
            if lo is None or hi is None:
                continue
            visible += 1
            if all(abs(10 * math.log10(max(v, 1e-300) / pred)) <= SCALING_DB for v in (lo, hi)):
                matched += 1
        if visible and matched >= (visible + 1) // 2:
            break
        any_visible = any_visible or visible > 0
    else:
        if any_visible:
            # a second sideband whose peers the k^4 law puts under the noise: its own first
            # sideband pair about the same carrier tells (the peers a first-sideband reading
            # sees are other lines)
            return _second_sideband_of(psd, floor, comb, peaks, i, j, r0)
        q = 1                       # no peer to check: the mirror decides
    return Modulation(offset_bins=float(abs(off)), ratio=min(r0, 1.0), order=int(comb.orders[j]),
                      exponent=2 * q)


#: the largest phase-modulation index the sideband tests take (J0 has its first zero at 2.4)
MAX_INDEX = 2.0


def _sideband_ratio(q: int, beta: float) -> float:
    """(J_q(beta) / J_0(beta))^2: the q-th sidebands' power over the carrier's for a phase
    modulation of index beta."""
    return float((jv(q, beta) / jv(0, beta)) ** 2)


def _bessel_index(ratio: float) -> float | None:
    """The phase-modulation index beta whose first sidebands stand ``ratio`` (power) over
    the carrier, ``_sideband_ratio(1, beta) = ratio``, for beta in (0, ``MAX_INDEX``):
    None beyond."""
    if not 0.0 < ratio < _sideband_ratio(1, MAX_INDEX):
        return None
    return float(brentq(lambda b: _sideband_ratio(1, b) - ratio, 1e-9, MAX_INDEX))


def _second_sideband_of(psd, floor, comb: Comb, peaks: np.ndarray, i: int, j: int,
                        r0: float, lopsided: bool = False) -> Modulation | None:
    """The line at bin i, ``r0`` (its pair's mean power) over harmonic j, as the second
    sideband of a speed ripple -- one index beta_k = k beta_1 at every harmonic k
    (Bessel: the first pair (J1(beta) / J0(beta))^2, the second (J2 / J0)^2 over the
    line) -- or None.  A strong ripple breaks the k^4 law's small-index form (0.3 % at
    40 Hz: beta 0.51 at harmonic 40 of 1074 rad/s) and puts the second pairs of the
    other harmonics under the noise, so the evidence is the first pairs at half the
    offset: about harmonic j, its two lines within ``MIRROR_DB``, ``VISIBLE_DB`` over the
    floor, outside the carrier's main lobe, their beta putting the second pair within
    ``SCALING_DB`` of r0; and about the other harmonics standing at most ``PEER_DB`` under
    it, where beta_k (under 2) puts the first pair ``VISIBLE_DB`` over the floor, both
    lines within ``SCALING_DB`` of (J1(beta_k) / J0(beta_k))^2 -- at least one, and half
    of them.  (A step leaves symmetric shoulders about one line, and a depth step about
    every line alike, not growing with k: one at harmonic 1 of 1935 rad/s passed the
    first two tests.)  Not a third sideband: chatter's pairs about a tooth-passing harmonic
    (+-f_T / 2, +-3 f_T / 2) are in that ratio.  ``lopsided``: the line's mirror is not
    there as strong (the structure weighs each sideband of the force by its response,
    and a line on a mode's flank has lopsided pairs): the line alone, r0 its own power
    over the carrier, stands from ``SCALING_DB`` under to ``LOPSIDED_DB`` over the second
    sideband the first pair predicts, at twice the first pair's offset (+-1 bin) -- a
    chatter line in that slot is heard once it stands higher.  Returns the first sidebands'
    :class:`Modulation`."""
    n = psd.size
    c = int(peaks[j])
    off = int(i - c)
    half = int(round(0.5 * abs(off)))
    if half < 3:            # (inside the main lobe, 3.3 bins: the first pair is not measured)
        return None

    def pair(centre: int) -> list[tuple[float, int]] | None:
        """(power, bin) of the largest bin within 1 of centre -+ half, none nearer to
        centre than 3 bins (its main lobe)."""
        got = []
        for o in (-half, half):
            lo = max(centre + o - 1, centre + 3) if o > 0 else centre + o - 1
            hi = centre + o + 1 if o > 0 else min(centre + o + 1, centre - 3)
            if lo < 1 or hi > n - 2 or lo > hi:
                return None
            b = lo + int(np.argmax(psd[lo:hi + 1]))
            got.append((float(psd[b]), b))
        return got
    first = pair(c)
    if first is None:
        return None
    carrier = float(psd[c])
    (lo, b_lo), (hi, b_hi) = first
    if abs(10 * math.log10(max(lo, 1e-300) / max(hi, 1e-300))) > MIRROR_DB \
            or min(lo, hi) < float(floor[c]) * 10 ** (VISIBLE_DB / 10):
        return None
    r1 = 0.5 * (lo + hi) / carrier
    beta = _bessel_index(r1)
    if beta is None:
        return None
    r2 = _sideband_ratio(2, beta)
    excess = 10 * math.log10(max(r0, 1e-300) / max(r2, 1e-300))
    if lopsided:
        # one line of a lopsided pair: at least the force's own sideband, at most
        # LOPSIDED_DB over it (a mode's flank), at twice the first pair's offset (+-1 bin)
        if not -SCALING_DB <= excess <= LOPSIDED_DB or abs(abs(off) - (b_hi - b_lo)) > 1:
            return None
    elif abs(excess) > SCALING_DB:
        return None
    k0 = float(comb.orders[j])
    visible = matched = 0
    for m in range(peaks.size):
        cm = int(peaks[m])
        if m == j or psd[cm] < carrier * 10 ** (-PEER_DB / 10):
            continue
        b = beta * float(comb.orders[m]) / k0
        if b >= MAX_INDEX:
            continue
        pred = float(psd[cm]) * _sideband_ratio(1, b)
        got = pair(cm)
        if got is None or pred < float(floor[cm]) * 10 ** (VISIBLE_DB / 10):
            continue
        visible += 1
        if all(abs(10 * math.log10(max(v, 1e-300) / pred)) <= SCALING_DB for v, _ in got):
            matched += 1
    if not visible or matched < (visible + 1) // 2:
        return None
    return Modulation(offset_bins=0.5 * abs(off), ratio=min(r1, 1.0), order=int(comb.orders[j]),
                      exponent=2)


def modulation_mask(psd: np.ndarray, floor: np.ndarray, comb: Comb, mod: Modulation,
                    orders: int = 4, half_width: float = MAIN_LOBE_BINS) -> np.ndarray:
    """Bins of the modulation's sidebands (bool per bin): +-q x offset about every
    harmonic peak, q = 1..``orders``, each +-``half_width`` bins, where the sideband's
    predicted power (the harmonic's x (ratio (k/order)^exponent)^q) reaches half the floor."""
    n = psd.size
    mask = np.zeros(n, dtype=bool)
    peaks = harmonic_peaks(psd, comb.lobes)
    h = int(math.ceil(half_width))
    ratio = np.minimum(mod.ratio * (comb.orders / float(mod.order)) ** mod.exponent, 1.0)
    for q in range(1, orders + 1):
        show = psd[peaks] * ratio ** q >= 0.5 * floor[peaks]
        for sign in (-1, 1):
            centre = peaks[show] + sign * int(round(q * mod.offset_bins))
            for d in range(-h, h + 1):
                idx = centre + d
                mask[idx[(idx >= 0) & (idx < n)]] = True
    return mask


@dataclass(frozen=True)
class HalfToothLevels:
    """The spindle harmonics at odd multiples of half the tooth-passing frequency
    (orders k = (S/2)(2m + 1), S even) found by :func:`half_tooth_levels`: ``orders``
    (k), ``power`` (the PSD summed over each one's main lobe, unit^2 / Hz x bins),
    ``noise`` (the noise floor summed over the same bins) and ``peak_bins``; and every
    other harmonic in the band (``other_orders``, ``other_power``, ``other_noise``), the
    references (:meth:`neighbours`, :meth:`reference`)."""

    orders: np.ndarray
    power: np.ndarray
    noise: np.ndarray
    peak_bins: np.ndarray
    other_orders: np.ndarray
    other_power: np.ndarray
    other_noise: np.ndarray

    def neighbours(self, k: int, line_db: float) -> tuple[int, ...]:
        """The orders of the nearest other harmonics below and above k (one each side,
        where there is one) standing ``line_db`` or more over the noise in their lobes."""
        strong = self.other_power >= self.other_noise * 10 ** (line_db / 10)
        below = self.other_orders[strong & (self.other_orders < k)]
        above = self.other_orders[strong & (self.other_orders > k)]
        return tuple(int(v) for v in ((below.max(),) if below.size else ())
                     + ((above.min(),) if above.size else ()))

    def reference(self, orders: tuple[int, ...], line_db: float = 0.0) -> float | None:
        """The summed power of the harmonics ``orders``, less the noise in their lobes;
        0 when one of them stands less than ``line_db`` over that noise (a spectrum
        drowned by a step's leakage), None when one is not in this spectrum."""
        idx = [np.nonzero(self.other_orders == k)[0] for k in orders]
        if not orders or any(i.size == 0 for i in idx):
            return None
        i = np.concatenate(idx)
        p, n = self.other_power[i], self.other_noise[i]
        if np.any(p < n * 10 ** (line_db / 10)):
            return 0.0
        return float(np.sum(p - n))


def forced_shape(levels: HalfToothLevels, line_db: float) -> dict[int, float]:
    """The shape of the forced spectrum without the half-tooth harmonics: order -> level
    (dB, power over their total) of every other harmonic standing ``line_db`` over the
    noise in its lobe.  A depth step scales it as a whole, a flip chatter does not touch
    it (it adds only to the half-tooth harmonics), an engagement change reshapes it."""
    ok = levels.other_power >= levels.other_noise * 10 ** (line_db / 10)
    p = levels.other_power[ok]
    if not p.size:
        return {}
    return dict(zip(levels.other_orders[ok].tolist(), (10 * np.log10(p / p.sum())).tolist()))


def shape_moves(a: dict[int, float], b: dict[int, float]) -> dict[int, float]:
    """Per harmonic in both shapes (:func:`forced_shape`), its level change from ``b`` to
    ``a`` less the median change (dB; a change of the whole scale, or of which weak lines
    count, is no reshaping); empty with fewer than 3 in common."""
    common = [k for k in a if k in b]
    if len(common) < 3:
        return {}
    d = np.array([a[k] - b[k] for k in common])
    return dict(zip(common, (d - median(d)).tolist()))


def shape_change_db(a: dict[int, float], b: dict[int, float]) -> float | None:
    """RMS (dB) of :func:`shape_moves` from shape ``b`` to ``a``; None with fewer than 3
    harmonics in common."""
    d = np.array(list(shape_moves(a, b).values()))
    return float(np.sqrt(np.mean(d ** 2))) if d.size else None


def half_tooth_levels(psd: np.ndarray, floor: np.ndarray, comb: Comb, teeth: int,
                      use: np.ndarray | None = None) -> HalfToothLevels | None:
    """Where a period-doubling (flip) chatter of an even-toothed cutter shows: its
    lines f_T / 2 + j f_T are the spindle harmonics k = (S/2)(2m + 1), inside the comb.

    For each such harmonic in the band: its power over its main lobe (``Comb.lobes``)
    and the noise's in the same bins; the same for every other harmonic in the band
    (tooth passing and runout), whose power scales with the depth and the feed exactly
    as the forced part of a half-tooth harmonic does.  ``use`` (bool per bin, e.g. the
    listening bands) restricts the half-tooth harmonics to those whose peak lies in it.
    None for an odd S (their f_T / 2 lies between two harmonics, where the comb leaves
    it to the line indicator) or without a half-tooth harmonic or another harmonic in
    the band."""
    if teeth % 2 or comb.lobes.size == 0:
        return None
    half = teeth // 2
    lobes, orders = comb.lobes, comb.orders
    power, noise = lobe_sums(psd, lobes), lobe_sums(floor, lobes)
    peaks = harmonic_peaks(psd, lobes)
    band = orders <= comb.harmonics_hz.size          # k f_spin inside the analysed band
    flip = band & ((orders % teeth) == half)
    if use is not None:
        flip &= use[peaks]
    other = band & ((orders % teeth) != half)
    if not flip.any() or not other.any():
        return None
    return HalfToothLevels(orders=orders[flip], power=power[flip], noise=noise[flip],
                           peak_bins=peaks[flip], other_orders=orders[other],
                           other_power=power[other], other_noise=noise[other])


def noise_floor(psd: np.ndarray, free: np.ndarray, block_bins: int = 48) -> np.ndarray:
    """Local noise floor per bin: the median of the non-comb bins (``free``) in
    blocks of about ``block_bins`` free bins, interpolated between block centres.

    The median ignores a few strong lines (chatter itself) and follows a
    coloured floor (sensor transfer function, structural resonances excited by
    process noise).
    """
    idx = np.nonzero(free)[0]
    n = psd.size
    if idx.size == 0:
        return np.full(n, np.inf)
    nblocks = max(1, idx.size // block_bins)
    size = idx.size // nblocks
    use = idx[: nblocks * size].reshape(nblocks, size)     # (the few last free bins: last block's level)
    centres = use.mean(axis=1)
    levels = median(psd[use])
    floor = np.interp(np.arange(n), centres, levels)
    return np.maximum(floor, 1e-300)


def peak_frequency(freqs: np.ndarray, psd: np.ndarray, i: int) -> float:
    """Frequency of the peak at bin ``i`` by parabolic interpolation of log power (Hz)."""
    if 0 < i < psd.size - 1:
        a, b, c = np.log(np.maximum(psd[i - 1:i + 2], 1e-300))
        den = a - 2 * b + c
        if den < 0:
            delta = 0.5 * (a - c) / den
            return float(freqs[i] + np.clip(delta, -0.5, 0.5) * (freqs[1] - freqs[0]))
    return float(freqs[i])


__all__ = ["segment_length", "window_samples", "segment_psds", "Comb", "harmonic_comb",
           "LEAKAGE_ENVELOPE", "kaiser_window", "range_mask",
           "strong_harmonics", "forced_step_db", "LEAK_DB", "noise_floor", "peak_frequency",
           "harmonic_peaks", "Modulation", "modulation_offset", "modulation_mask",
           "MAIN_LOBE_BINS", "STRONG_LINE_DB", "HalfToothLevels", "half_tooth_levels", "lobe_sums",
           "forced_shape", "shape_moves", "shape_change_db"]
