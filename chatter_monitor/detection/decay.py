"""The decay rate of a line from the samples since a step: the matrix pencil (no ROS).

The detector's ringing check (:meth:`.detector.ChatterDetector._ringing`) first regresses
a line's level over half-segment blocks since a forced-level step.  A block's main lobe
(Kaiser, +-3.3 bins: +-74 Hz for the 45 ms blocks at 1112 rad/s) also holds whatever
stationary lines lie near the ringing one -- a harmonic's leftover 17 Hz away, a speed
ripple's sidebands at +-f_r -- and they beat with it, so the levels scatter by 1-2 dB and
a mode ringing down at 2-4 1/s is not told from chatter (13 false alarms in 236 ringing
depth steps under a 0.3 % ripple at 40 Hz).  The matrix pencil (Hua & Sarkar, IEEE
Trans. ASSP 38 (1990) 814) fits a sum of damped exponentials to the band around the
line instead: each stationary neighbour gets a pole of its own on the unit circle, and
the line's pole gives its decay rate directly.

Units: s, Hz, 1/s (positive: decaying).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import firwin, upfirdn

#: half-width (Hz) of the band around the line that the pencil fits
BAND_HZ = 100.0
#: complex sample rate (Hz) of the band after demodulation and decimation
BAND_RATE_HZ = 400.0
#: poles at most (the line, a harmonic's leftover, two ripple sidebands each, noise)
ORDER = 8
#: a pole this close (Hz) to the line's frequency is the line's
NEAR_HZ = 15.0
#: the newest samples used at most (s)
MAX_SPAN_S = 0.5


def band_poles(x: np.ndarray, sample_rate_hz: float, f_hz: float,
               band_hz: float = BAND_HZ, order: int = ORDER) -> list[tuple[float, float, float]]:
    """(frequency Hz, decay rate 1/s, amplitude at the end of ``x``) of the damped
    exponentials the matrix pencil fits to ``x`` within ``f_hz`` +- ``band_hz``
    (strongest at the end first); [] when ``x`` is too short for two poles."""
    x = np.asarray(x, dtype=float)
    dec = max(1, int(sample_rate_hz // BAND_RATE_HZ))
    taps = 4 * dec + 1
    if x.size < taps + 6 * dec:
        return []
    n = np.arange(x.size)
    z = (x - x.mean()) * np.exp(-2j * math.pi * f_hz / sample_rate_hz * n)
    # the 'valid' part of the low-pass, every dec-th sample (polyphase: only those computed)
    valid = (x.size - taps + 1 + dec - 1) // dec
    y = upfirdn(firwin(taps, band_hz / (sample_rate_hz / 2)), z, down=dec)[4:4 + valid]
    rate = sample_rate_hz / dec
    m = y.size
    pencil = m // 3                                   # Hua & Sarkar: L between N/3 and N/2
    k = min(order, pencil // 2)
    if k < 2:
        return []
    hankel = np.lib.stride_tricks.sliding_window_view(y, pencil + 1)   # (m - L, L + 1)
    # the signal subspace, (L + 1, k): the right singular vectors of the k largest singular
    # values, as the eigenvectors of H^H H (a Hermitian eigenproblem of (L + 1)^2: 1.3 ms
    # against the SVD's 2.2 ms single-threaded and 5.5 ms when OpenBLAS spread it over the
    # cores the node's threads use)
    _, vecs = np.linalg.eigh(hankel.conj().T @ hankel)
    v = vecs[:, ::-1][:, :k]
    lam = np.linalg.eigvals(np.linalg.pinv(v[:-1]) @ v[1:])
    lam = lam[np.abs(lam) > 1e-12]
    if lam.size == 0:
        return []
    basis = lam[None, :] ** np.arange(m)[:, None]
    amp = np.linalg.lstsq(basis, y, rcond=None)[0]
    out = [(f_hz + float(np.angle(l)) * rate / (2 * math.pi), -math.log(abs(l)) * rate,
            float(abs(a) * abs(l) ** (m - 1))) for l, a in zip(lam, amp)]
    return sorted(out, key=lambda p: -p[2])


def decay_rate(x: np.ndarray, sample_rate_hz: float, f_hz: float) -> float | None:
    """The decay rate (1/s; negative: growing) of the line at ``f_hz`` in ``x`` (the
    newest ``MAX_SPAN_S`` of it): the strongest pole within ``NEAR_HZ``; None when there
    is none or too few samples."""
    x = np.asarray(x, dtype=float)[-int(MAX_SPAN_S * sample_rate_hz):]
    near = [p for p in band_poles(x, sample_rate_hz, f_hz) if abs(p[0] - f_hz) < NEAR_HZ]
    return near[0][1] if near else None


__all__ = ["band_poles", "decay_rate"]
