"""Which stability method a configuration's map uses (``map.method``).

* ``zoa``  -- the zero-order method (eq. 31: A(t) replaced by its average A_0).
* ``sd``   -- semi-discretisation with Floquet multipliers
  (:mod:`chatter_monitor.stability.semidiscretization`): keeps the cut's
  periodicity, so flip and secondary-Hopf lobes (islands) appear.
* ``auto`` -- ``zoa`` only where it is shown to agree, ``sd`` otherwise.
  With A_k the Fourier coefficients of the T-periodic A(t) of eq. (16)
  (T the tooth period) and h = max_{k = 1..8} ||A_k||_2 / ||A_0||_2:

  1. h = 0 (full immersion with equally spaced teeth: A(t) is constant) --
     zoa, which is then exact;
  2. h > ZOA_HARMONIC_LIMIT (0.135) -- sd without further ado (0-45 deg with 8
     teeth, h = 0.158, is already off by -17 / +37 % on Example 4; 0-20 or
     160-180 deg with 8 teeth h = 0.71; half immersion with 4 teeth h = 0.39);
  3. otherwise the zero-order map is computed and checked against
     semi-discretisation (at least CHECK_STEPS_IN_CUT steps in the cut) at
     every CHECK_EVERY-th grid speed and at every grid speed where a
     zero-order edge's chatter frequency is within 0.075 w_T of a multiple of
     w_T / 2 (w_T = S Omega: where flip and secondary-Hopf lobes arise), at
     most CHECK_MAX_SPEEDS speeds; if the lowest unstable depths agree within
     CHECK_TOLERANCE (2.5 %) everywhere checked, zoa is kept, else the map
     is computed by sd.  The harmonic content alone is not enough: half
     immersion with 6 teeth has the same h = 0.130 as with 8 teeth, but on
     Example 4 its zero-order map is off by -32 / +36 % near 731 rad/s
     (w_c = w_T / 2: a flip lobe), while with 8 teeth it is within -1.2 /
     +1.0 % over the whole map (test_semidiscretization).

A measured FRF (``frf_csv``) has no time-domain model: ``sd`` is refused,
``auto`` falls back to zoa with a WARNING in the map's notes.
"""

from __future__ import annotations

import numpy as np

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.model.config import CuttingConfig, ModelConfig
from chatter_monitor.stability.cutting import directional_matrix

#: largest relative harmonic content of A(t) for which ``auto`` considers zoa
ZOA_HARMONIC_LIMIT = 0.135
#: the auto check: relative tolerance on the lowest unstable depth
CHECK_TOLERANCE = 0.025
#: the auto check: least steps inside each tooth's cut window of the reference SD
CHECK_STEPS_IN_CUT = 16
#: the auto check: every n-th grid speed, and at most this many speeds in all
CHECK_EVERY = 50
CHECK_MAX_SPEEDS = 160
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
    """('zoa' | 'sd' | 'check', reason) for the configuration's ``map.method``;
    'check': compute the zero-order map and keep it only if :func:`zoa_agrees`."""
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
    if h <= 1e-9:
        return "zoa", f"map.method auto: zero-order, A(t) is constant (harmonic content {h:.1e})"
    if h <= ZOA_HARMONIC_LIMIT and not frf:
        return "check", (f"map.method auto: harmonic content of A(t) {h:.3f} <= "
                         f"{ZOA_HARMONIC_LIMIT}: zero-order if it agrees with semi-discretisation")
    if h <= ZOA_HARMONIC_LIMIT:
        return "zoa", (f"map.method auto: zero-order, harmonic content of A(t) {h:.3f} "
                       f"<= {ZOA_HARMONIC_LIMIT} (a measured FRF cannot be checked by sd)")
    return "sd", (f"map.method auto: semi-discretisation, harmonic content of A(t) {h:.3f} "
                  f"> {ZOA_HARMONIC_LIMIT}")


def check_speeds(cutting: CuttingConfig, speeds: np.ndarray, bounds, intervals) -> np.ndarray:
    """Grid indices for the auto check: every CHECK_EVERY-th speed, and the speeds
    where a zero-order stability edge's chatter frequency is near a multiple of
    w_T / 2 (within 0.075 w_T, up to 6.5 w_T); at most CHECK_MAX_SPEEDS, evenly."""
    n = speeds.size
    picked = set(range(0, n, CHECK_EVERY)) | {n - 1}
    near = set()
    for i, b, w in zip(bounds.speed_index, bounds.depth, bounds.chatter_frequency):
        iv = intervals[i]
        if not (iv.size and np.any(np.isclose(iv, b, rtol=1e-9, atol=0.0))):
            continue
        r = w / (cutting.teeth * speeds[i])
        if r <= 6.5 and abs(2 * r - np.round(2 * r)) <= 0.15:
            near.add(int(i))
    near = sorted(near)
    room = max(CHECK_MAX_SPEEDS - len(picked), 0)
    if len(near) > room:
        near = [near[k] for k in np.linspace(0, len(near) - 1, room).astype(int)]
    return np.array(sorted(picked | set(near)), dtype=int)


def zoa_agrees(structure, cfg: ModelConfig, speeds: np.ndarray, bounds, intervals):
    """The auto check.  Returns (agrees, worst ratio zoa/sd of the lowest unstable
    depth, its speed rad/s, number of speeds checked)."""
    from chatter_monitor.stability.lobes import edge_chatter_frequencies
    from chatter_monitor.stability.semidiscretization import stability_intervals
    idx = check_speeds(cfg.cutting, speeds, bounds, intervals)
    sub = speeds[idx]
    chat = edge_chatter_frequencies(structure, bounds, intervals, speeds)[idx]
    dmax = cfg.map.depth_max_m
    ref = stability_intervals(structure, cfg.cutting, sub, dmax, steps_in_cut=max(
        CHECK_STEPS_IN_CUT, cfg.map.steps_in_cut), depth_points=cfg.map.depth_points,
        chatter_frequencies=chat,
        seed_depths=[intervals[i][(intervals[i] > 0) & (intervals[i] < dmax)] for i in idx])

    def first(iv):
        return float(iv[:, 0].min()) if iv.size else dmax

    worst, at = 1.0, float(sub[0])
    for k, i in enumerate(idx):
        a, b = first(intervals[i]), first(ref.intervals[k])
        ratio = (a / b) if b > 0 else (1.0 if a == 0 else np.inf)
        if abs(np.log(ratio)) > abs(np.log(worst)):
            worst, at = ratio, float(sub[k])
    return abs(worst - 1.0) <= CHECK_TOLERANCE, float(worst), at, int(idx.size)
