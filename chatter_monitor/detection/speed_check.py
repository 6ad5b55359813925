"""Was a signal cut at the spindle speed it was given, or is the speed in the wrong unit?

A spindle speed typed in rpm where rad/s is read (or the other way round) moves every
spindle harmonic by the factor 60 / 2 pi = 9.55.  The detector then takes the cut's own
tooth-passing lines for lines that are not synchronous with the spindle -- chatter --
and says so with confidence: a 2427 rad/s cut given as 23180 "rad/s" is "CHATTER at
3090 Hz", the tooth-passing frequency.  The node catches such a unit against the
spindle's range (:mod:`chatter_monitor.monitor.plausibility`); an offline signal comes
with no range, but with its own evidence: a cut forces lines at every harmonic of the
spindle frequency (the tooth passing, and runout at the others), so the strong lines of
its spectrum lie on the harmonics of the true speed.

:func:`unit_slip` compares the given speed with the same number read in the other unit:
the share of the signal's strongest lines on each one's harmonics.  Only a clear
reversal is reported -- the other unit explains most of the lines and the given one
few -- because chatter adds strong lines of its own (the chatter frequency and its
tooth-passing sidebands), which lie on neither.
"""

from __future__ import annotations

import math

import numpy as np

from chatter_monitor.core.units import RAD_S_PER_RPM

#: resolution of the spectrum the lines are found in, Hz (finer than any spindle
#: frequency a cut runs at; a few Hz of the speed ripple still fall in a line's bins)
RESOLUTION_HZ = 5.0
#: a line: a local maximum this far over the spectrum's median, dB
LINE_DB = 15.0
#: the strongest lines compared
MAX_LINES = 12
#: no judgement from fewer lines
MIN_LINES = 4
#: a line is on a harmonic of f within max(2 bins, this fraction of its frequency)
#: (the speed's ripple and the reading's error)
RELATIVE_TOLERANCE = 1e-3
#: :func:`unit_slip`'s rule (shares of the lines)
OTHER_AT_LEAST = 0.6
OVER_CHANCE = 0.4
GIVEN_OVER_CHANCE = 0.15


def strong_lines_hz(x: np.ndarray, sample_rate_hz: float) -> np.ndarray:
    """Frequencies (Hz) of the signal's strongest spectral lines, strongest first: local
    maxima ``LINE_DB`` or more over the median of a Welch spectrum (Hann, median of the
    segments' periodograms, ~``RESOLUTION_HZ`` bins) below 0.45 ``sample_rate_hz``."""
    from scipy.signal import find_peaks, welch

    x = np.asarray(x, dtype=float)
    n = int(2 ** math.ceil(math.log2(sample_rate_hz / RESOLUTION_HZ)))
    n = min(n, x.size)
    if n < 64:
        return np.empty(0)
    f, p = welch(x, fs=sample_rate_hz, window="hann", nperseg=n, detrend="constant",
                 average="median")
    band = (f > 0) & (f < 0.45 * sample_rate_hz)
    f, p = f[band], p[band]
    floor = float(np.median(p))
    if not (floor > 0 and np.isfinite(floor)):
        return np.empty(0)
    level = 10.0 * np.log10(np.maximum(p, 1e-300) / floor)
    peaks, props = find_peaks(level, height=LINE_DB)
    order = np.argsort(props["peak_heights"])[::-1][:MAX_LINES]
    return f[peaks[order]]


def harmonic_share(lines_hz: np.ndarray, spindle_hz: float, bin_hz: float) -> tuple[float, float]:
    """(share of ``lines_hz`` within max(2 bins, ``RELATIVE_TOLERANCE``) of a harmonic k
    ``spindle_hz``, k >= 1; the share that lines at random frequencies would have: the
    tolerance windows' part of the harmonics' spacing -- close harmonics catch lines by
    chance)."""
    if lines_hz.size == 0 or not spindle_hz > 0:
        return 0.0, 0.0
    k = np.maximum(np.round(lines_hz / spindle_hz), 1.0)
    tol = np.maximum(2.0 * bin_hz, RELATIVE_TOLERANCE * lines_hz)
    share = float(np.mean(np.abs(lines_hz - k * spindle_hz) <= tol))
    chance = float(np.mean(np.minimum(1.0, 2.0 * tol / spindle_hz)))
    return share, chance


def unit_slip(x: np.ndarray, sample_rate_hz: float, speed_rad_s: float,
              speed_unit: str = "rad_s") -> str | None:
    """A message if the signal's lines say that ``speed_rad_s`` (typed in
    ``speed_unit``, 'rad_s' or 'rpm') was typed in the other unit; None if they agree
    with it, or cannot tell (fewer than ``MIN_LINES`` strong lines).

    Reported when the other unit's harmonics hold ``OTHER_AT_LEAST`` of the lines and
    ``OVER_CHANCE`` more than chance would give them, and the given speed's no more than
    ``GIVEN_OVER_CHANCE`` over chance."""
    lines = strong_lines_hz(x, sample_rate_hz)
    if lines.size < MIN_LINES:
        return None
    n = min(int(2 ** math.ceil(math.log2(sample_rate_hz / RESOLUTION_HZ))), np.asarray(x).size)
    bin_hz = sample_rate_hz / n
    typed = speed_rad_s / (RAD_S_PER_RPM if speed_unit == "rpm" else 1.0)
    other_unit = "rad_s" if speed_unit == "rpm" else "rpm"
    other_rad_s = typed * (RAD_S_PER_RPM if other_unit == "rpm" else 1.0)
    given, given_chance = harmonic_share(lines, speed_rad_s / (2 * math.pi), bin_hz)
    other, other_chance = harmonic_share(lines, other_rad_s / (2 * math.pi), bin_hz)
    if not (other >= OTHER_AT_LEAST and other - other_chance >= OVER_CHANCE
            and given - given_chance <= GIVEN_OVER_CHANCE):
        return None
    symbol = {"rad_s": "rad/s", "rpm": "rpm"}
    fix = "add --speed-unit rpm" if other_unit == "rpm" else "drop --speed-unit rpm (rad/s is the default)"
    same = f" ({other_rad_s:.0f} rad/s)" if other_unit == "rpm" else ""
    return (f"{typed:g} {symbol[speed_unit]} does not fit the signal: {other:.0%} of its "
            f"{lines.size} strongest lines are harmonics of {typed:g} {symbol[other_unit]}{same}, "
            f"not of {typed:g} {symbol[speed_unit]}; the speed looks typed in "
            f"{symbol[other_unit]}: {fix}")
