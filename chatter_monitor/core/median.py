"""The median without numpy's per-call overhead (no ROS).

``np.median`` costs ~11 us a call whatever the size (argument handling, a NaN check,
``np.mean`` of the middle pair); the detector calls it ~12 times an analysis on a few
dozen values (the noise floor's blocks, the harmonics' estimates), ~7 % of its time.
:func:`median` is the same partition and the same arithmetic -- the middle value, or
(a + b) / 2 of the middle pair, as ``np.mean`` of two computes it -- so its result is
bit-identical (``test_median_is_numpys_bit_for_bit``), in 2-4 us.  Unlike numpy's it
does not propagate a NaN: the detector takes non-finite samples out before any spectrum.
"""

from __future__ import annotations

import numpy as np


def median(a: np.ndarray):
    """The median of ``a`` along its last axis (finite values; an empty axis or a scalar:
    numpy's answer)."""
    a = np.asarray(a)
    if a.ndim == 0 or a.shape[-1] == 0:
        return np.median(a, axis=-1 if a.ndim else None)
    n = a.shape[-1]
    k = n // 2
    # ([()]: a numpy scalar of a 1-D array's 0-d result, as np.median gives)
    if n % 2:
        return np.partition(a, k, axis=-1)[..., k][()]
    p = np.partition(a, (k - 1, k), axis=-1)
    return ((p[..., k - 1] + p[..., k]) / 2)[()]


__all__ = ["median"]
