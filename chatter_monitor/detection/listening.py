"""Where the detector listens: the map's predicted chatter frequencies (no ROS).

The stability map's lobe curves carry, for every boundary point, the chatter
frequency the model predicts there (rad/s).  At a spindle speed the curves
that span it give one predicted frequency per structural mode family; the
detector listens in a band of +-``band_fraction`` around each (the depth
moves the frequency a little along a lobe, and the model is not exact).

Units: speeds rad/s in, frequencies Hz out.
"""

from __future__ import annotations

import math

import numpy as np

from chatter_monitor.stability.stability_map import StabilityMap


class ChatterFrequencies:
    """Predicted chatter frequencies of a map, per spindle speed."""

    def __init__(self, stability_map: StabilityMap | None):
        self.curves: list[tuple[np.ndarray, np.ndarray]] = []
        if stability_map is None:
            return
        for c in stability_map.lobes:
            s = np.asarray(c.speeds_rad_s, dtype=float)
            f = np.asarray(c.chatter_frequencies_rad_s, dtype=float) / (2 * math.pi)
            ok = np.isfinite(s) & np.isfinite(f) & (f > 0)
            if ok.sum() == 0:
                continue
            s, f = s[ok], f[ok]
            order = np.argsort(s)
            self.curves.append((s[order], f[order]))

    def __bool__(self) -> bool:
        return bool(self.curves)

    def at(self, speed_rad_s: float, merge_fraction: float = 0.02) -> np.ndarray:
        """Sorted predicted chatter frequencies (Hz) at ``speed_rad_s``; values within
        ``merge_fraction`` of each other are merged.  Empty if no curve spans the speed."""
        out = []
        for s, f in self.curves:
            if s[0] <= speed_rad_s <= s[-1]:
                out.append(float(np.interp(speed_rad_s, s, f)))
        if not out:
            return np.zeros(0)
        out.sort()
        merged = [out[0]]
        for v in out[1:]:
            if v > merged[-1] * (1 + merge_fraction):
                merged.append(v)
        return np.asarray(merged)


def listening_mask(freqs: np.ndarray, predicted_hz: np.ndarray, band_fraction: float,
                   f_min_hz: float, f_max_hz: float) -> tuple[np.ndarray, bool]:
    """Bins to listen in: +-band_fraction around each predicted frequency inside
    [f_min, f_max]; the whole band if none is observable.  Returns (mask, from_model)."""
    band = (freqs >= f_min_hz) & (freqs <= f_max_hz)
    pred = predicted_hz[(predicted_hz * (1 + band_fraction) >= f_min_hz)
                        & (predicted_hz * (1 - band_fraction) <= f_max_hz)]
    if pred.size == 0:
        return band, False
    mask = np.zeros(freqs.shape, dtype=bool)
    for p in pred:
        mask |= (freqs >= p * (1 - band_fraction)) & (freqs <= p * (1 + band_fraction))
    return mask & band, True


__all__ = ["ChatterFrequencies", "listening_mask"]
