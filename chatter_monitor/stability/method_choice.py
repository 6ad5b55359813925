"""Which stability method a configuration's map uses (``map.method``).

* ``zoa``  -- the zero-order method (eq. 31: A(t) replaced by its average A_0).
* ``sd``   -- semi-discretisation with Floquet multipliers
  (:mod:`chatter_monitor.stability.semidiscretization`): keeps the cut's
  periodicity, so flip and secondary-Hopf lobes (islands) appear.
* ``auto`` -- ``zoa`` where the cut's harmonic content shows the average is
  enough, ``sd`` otherwise.  The rule: with A_k the Fourier coefficients of
  the T-periodic A(t) of eq. (16) (T the tooth period), zoa is used when

      h = max_{k = 1..8} ||A_k||_2 / ||A_0||_2  <=  ZOA_HARMONIC_LIMIT (0.135).

  Half immersion with 6 or 8 teeth has h = 0.130 (zero-order within -1.2 /
  +1.0 % of semi-discretisation over the whole Example 4 map and within 1.5 %
  on the rotating bars, model-notes 10; test_semidiscretization), full
  immersion with equally spaced teeth h = 0 (A(t) is constant: zero-order is
  exact).  Just above the limit the average is no longer enough: 0-45 deg with
  8 teeth (h = 0.158) is off by -17 / +37 % on Example 4, so it gets sd, as do
  0-20 or 160-180 deg with 8 teeth (h = 0.71) and half immersion with 4 teeth
  (h = 0.39).

A measured FRF (``frf_csv``) has no time-domain model: ``sd`` is refused,
``auto`` falls back to zoa with a WARNING in the map's notes.
"""

from __future__ import annotations

import numpy as np

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.model.config import CuttingConfig, ModelConfig
from chatter_monitor.stability.cutting import directional_matrix

#: largest relative first-harmonic content of A(t) for which ``auto`` uses zoa
ZOA_HARMONIC_LIMIT = 0.135
#: harmonics of A(t) inspected by the rule
HARMONICS = 8


def harmonic_content(cutting: CuttingConfig, samples: int = 4096) -> float:
    """h = max_k ||A_k|| / ||A_0|| (k = 1..HARMONICS) of the tooth-periodic A(t) of eq. (16).

    A_0 = 0 (no tooth ever in the cut) gives inf.
    """
    theta = (np.arange(samples) + 0.5) * (2 * np.pi / cutting.teeth / samples)
    coef = np.fft.fft(directional_matrix(theta, cutting), axis=0) / samples
    a0 = np.linalg.norm(coef[0], 2)
    hk = max(np.linalg.norm(coef[k], 2) for k in range(1, HARMONICS + 1))
    return float(hk / a0) if a0 > 0 else float("inf")


def choose_method(cfg: ModelConfig) -> tuple[str, str]:
    """('zoa' | 'sd', reason) for the configuration's ``map.method``."""
    method = cfg.map.method
    frf = cfg.structure_kind == "frf"
    if method == "sd" and frf:
        raise ConfigError("map.method: sd needs a modal model (bar: or lumped:); a measured "
                          "frf_csv has no time-domain model -- use zoa (or auto)")
    if method != "auto":
        return method, f"map.method: {method}"
    h = harmonic_content(cfg.cutting)
    if frf and h > ZOA_HARMONIC_LIMIT:
        return "zoa", (f"WARNING: map.method auto: harmonic content of A(t) {h:.3f} > "
                       f"{ZOA_HARMONIC_LIMIT} calls for semi-discretisation, which a measured FRF "
                       f"cannot use; zero-order map, may miss flip lobes at this immersion")
    if h <= ZOA_HARMONIC_LIMIT:
        return "zoa", (f"map.method auto: zero-order, harmonic content of A(t) {h:.3f} "
                       f"<= {ZOA_HARMONIC_LIMIT}")
    return "sd", (f"map.method auto: semi-discretisation, harmonic content of A(t) {h:.3f} "
                  f"> {ZOA_HARMONIC_LIMIT}")
