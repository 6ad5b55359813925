"""Was a signal cut at the spindle speed it was given, or is the speed in the wrong unit?

A spindle speed typed in rpm where rad/s is read (or the other way round) moves every
spindle harmonic by the factor 60 / 2 pi = 9.55.  The detector then takes the cut's own
tooth-passing lines for lines that are not synchronous with the spindle -- chatter --
and says so with confidence: a 2427 rad/s cut given as 23180 "rad/s" is "CHATTER at
3090 Hz", the tooth-passing frequency.  The node catches such a unit against the
spindle's range when it knows one (:mod:`chatter_monitor.monitor.plausibility`); the
default map and an offline signal come with none, but the signal has its own evidence:
a cut forces lines at every harmonic of the spindle frequency (the tooth passing, and
runout at the others), so the strong lines of its spectrum lie on the harmonics of the
true speed.

:func:`slip_factor` compares the given speed with the same number read in the other
unit: the share of the signal's strongest lines on each one's harmonics (the detector
runs it on its own window every 0.25 s of steady speed and waits while it fails,
``ChatterDetector._speed_slipped``; :func:`unit_slip` words it for a command line).  Only a clear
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
#: :func:`slip_factor`'s rule (shares of the lines)
OTHER_AT_LEAST = 0.6
OVER_CHANCE = 0.4
GIVEN_OVER_CHANCE = 0.15


def _segment(samples: int, sample_rate_hz: float) -> int:
    """Welch segment length: ~``RESOLUTION_HZ`` bins, at most the whole signal."""
    return min(int(2 ** math.ceil(math.log2(sample_rate_hz / RESOLUTION_HZ))), samples)


def strong_lines_hz(x: np.ndarray, sample_rate_hz: float) -> np.ndarray:
    """Frequencies (Hz) of the signal's strongest spectral lines, strongest first: local
    maxima ``LINE_DB`` or more over the median of a Welch spectrum (Hann, median of the
    segments' periodograms, ~``RESOLUTION_HZ`` bins) below 0.45 ``sample_rate_hz``."""
    from scipy.signal import find_peaks, welch

    x = np.asarray(x, dtype=float)
    n = _segment(x.size, sample_rate_hz)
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


#: the factors a unit slip multiplies a speed by: a number in rad/s read as rpm, and the
#: other way round
SLIP_FACTORS = (RAD_S_PER_RPM, 1.0 / RAD_S_PER_RPM)


def slip_factor(x: np.ndarray, sample_rate_hz: float, speed_rad_s: float) -> float | None:
    """The factor f of :data:`SLIP_FACTORS` when the signal's strong lines are the harmonics
    of ``speed_rad_s`` x f and not of ``speed_rad_s`` -- the speed is in the wrong unit;
    None when they fit the speed, or cannot tell (fewer than ``MIN_LINES`` strong lines).

    f fits when its harmonics hold ``OTHER_AT_LEAST`` of the lines and ``OVER_CHANCE``
    more than chance gives them, and the speed's own hold no more than
    ``GIVEN_OVER_CHANCE`` over chance.  (The chance correction is what keeps a right
    speed right: the harmonics of a tenth of it lie so close that they catch any line.)"""
    x = np.asarray(x, dtype=float)
    lines = strong_lines_hz(x, sample_rate_hz)
    if lines.size < MIN_LINES or not speed_rad_s > 0:
        return None
    bin_hz = sample_rate_hz / _segment(x.size, sample_rate_hz)
    given, given_chance = harmonic_share(lines, speed_rad_s / (2 * math.pi), bin_hz)
    if given - given_chance > GIVEN_OVER_CHANCE:
        return None
    for f in SLIP_FACTORS:
        other, other_chance = harmonic_share(lines, f * speed_rad_s / (2 * math.pi), bin_hz)
        if other >= OTHER_AT_LEAST and other - other_chance >= OVER_CHANCE:
            return f
    return None


def unit_slip(x: np.ndarray, sample_rate_hz: float, speed_rad_s: float,
              speed_unit: str = "rad_s") -> str | None:
    """For a speed typed on a command line: a message naming the flag to change if the
    signal's lines say that ``speed_rad_s`` (typed in ``speed_unit``, 'rad_s' or 'rpm') is
    in the wrong unit (:func:`slip_factor`); None if they fit it or cannot tell."""
    f = slip_factor(x, sample_rate_hz, speed_rad_s)
    if f is None:
        return None
    symbol = {"rad_s": "rad/s", "rpm": "rpm"}
    typed = speed_rad_s / (RAD_S_PER_RPM if speed_unit == "rpm" else 1.0)
    true_rad_s = f * speed_rad_s
    other_unit = "rpm" if speed_unit == "rad_s" else "rad_s"
    if (speed_unit == "rad_s") != (f < 1.0):
        # 9.55 times off, but not as the other unit would make it
        return (f"{typed:g} {symbol[speed_unit]} does not fit the signal: its strongest lines "
                f"are the harmonics of {true_rad_s:.0f} rad/s, {f:.3g} times the speed given; "
                f"check --speed and --speed-unit")
    fix = "add --speed-unit rpm" if other_unit == "rpm" else "drop --speed-unit rpm (rad/s is the default)"
    same = f" ({true_rad_s:.0f} rad/s)" if other_unit == "rpm" else ""
    return (f"{typed:g} {symbol[speed_unit]} does not fit the signal: its strongest lines are "
            f"harmonics of {typed:g} {symbol[other_unit]}{same}, not of {typed:g} "
            f"{symbol[speed_unit]}; the speed looks typed in {symbol[other_unit]}: {fix}")
