"""Synthetic vibration-sensor signals for stable and chattering cuts (no ROS).

No public chatter recordings can be fetched here, so the test and benchmark
signals are made from the project's own models, with everything a real
sensor adds:

1. **Regenerative part** -- from the time-domain simulation
   (:func:`chatter_monitor.stability.timedomain.simulate`, eq. 29 with the full
   A(t)) at the operating points of the cut: its **growth rate** sigma (1/s)
   and its **frequency content** (the dominant non-synchronous frequency f_c
   and its tooth-passing sidebands f_c + k f_T, |k| <= 3, with the relative
   amplitudes and phases the simulation shows).  Between the knots of the
   speed/depth profile sigma is interpolated linearly in time.  The chatter
   amplitude A(t) follows the logistic law dA/dt = sigma A (1 - A/A_sat)
   while sigma > 0 (exponential growth, then the limit cycle A_sat of a
   tool that leaves the cut -- the linear model has no saturation) and
   relaxes to the seed level a0 while sigma <= 0.  a0 is the vibration of the
   least-damped mode that process noise keeps alive in a stable cut,
   ``seed_db`` relative to the sensor-noise RMS (default -20 dB), and it is
   narrow-band noise (a Lorentzian of half-width |sigma|/2 pi around f_c, the
   mode's own damping) with the stable knot's tooth-passing sidebands (a stable
   Floquet mode of the periodic cut rings with them as a growing one does), not
   a line; the coherent chatter line (A - a0) grows out of it.  **Onset**
   (ground truth): the first time sigma(t) > 0, i.e. when the time-domain
   model starts to grow -- not the map's boundary.
2. **Forced response** -- the static cutting force of eq. (16) with chip
   thickness c_j sin(phi_j) over one revolution, tooth j's feed per tooth
   c_j = c (1 + runout cos(2 pi j / S) + e_j), Fourier-analysed and passed through
   the structure's tip receptance Phi(k Omega, Omega) at each harmonic (eq. 37): the
   tooth-passing forced vibration, resonant where a harmonic meets a mode.  As each
   tooth cuts the same pulse, F_k = f_k sum_j c_j e^(2 pi i j k / S): the spindle
   runout (a once-per-revolution cosine) forces the tooth-passing harmonics and
   k = mS +- 1 only -- the half-tooth ones k = (S/2)(2m + 1) stay empty --;
   uneven teeth (``tooth_offsets`` e_j: single teeth's radial runout, insert heights)
   force every harmonic.  The radial engagement may change over time
   (``engagement_knots``; the forced response and the step's ringing follow it, the
   regenerative part keeps the configuration's engagement).
   The true spindle speed may ripple about its profile (``speed_ripple``: a drive's
   speed loop, (1 + a sin 2 pi f_r t)); that phase-modulates every harmonic k f_spin
   with index k f_spin a / f_r, and the speed readings follow it.  A depth (or
   engagement) change may ring the least-damped mode (``step_ringing``, off by default: the free vibration a
   step of the mean force dF gives, 2 zeta |Phi(w_n)| |dF| -- an SDOF's dF / k --,
   added to the coherent line at f_c and decaying at the cut's own rate).
3. **Sensor** -- acceleration (default; -(2 pi f)^2 times displacement) or
   displacement, an optional mounted resonance and high-pass, an anti-alias
   filter (components above ``max_frequency_fraction`` x fs are removed), and
   white sensor noise at ``snr_db``: forced-response power / noise power.

Deterministic: the same :class:`SyntheticCut` (with its ``seed``) gives the
same samples.  Units: SI (s, rad/s, m, Hz); the signal in m/s^2 (or m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.signal

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.model.config import CuttingConfig
from chatter_monitor.stability.cutting import in_cut, tooth_matrix
from chatter_monitor.stability.receptance import Structure
from chatter_monitor.stability.timedomain import growth_rate, simulate

SIDEBANDS = 3                 # f_c + k f_T, |k| <= SIDEBANDS
CONTROL_DT = 1e-3             # s, grid of the amplitude law and of the forced amplitudes


@dataclass(frozen=True)
class Sensor:
    """What the sensor measures: ``kind`` 'acceleration' or 'displacement' of the tip
    (y direction), optional mounted resonance (Hz, damping ratio) and high-pass (Hz)."""

    kind: str = "acceleration"
    resonance_hz: float | None = None
    resonance_damping: float = 0.05
    highpass_hz: float | None = None

    def gain(self, f_hz) -> np.ndarray:
        f = np.asarray(f_hz, dtype=float)
        g = -(2 * np.pi * f) ** 2 + 0j if self.kind == "acceleration" else np.ones_like(f) + 0j
        if self.resonance_hz:
            r = f / self.resonance_hz
            g = g / (1 - r ** 2 + 2j * self.resonance_damping * r)
        if self.highpass_hz:
            h = 1j * f / self.highpass_hz
            g = g * h / (1 + h)
        return g


@dataclass(frozen=True)
class ChatterPoint:
    """The regenerative part at one (speed, depth) by the time-domain simulation."""

    speed_rad_s: float
    depth_m: float
    growth_rate_per_s: float
    frequency_hz: float
    sidebands: tuple[complex, ...]    # relative complex amplitudes of f_c + k f_T, k = -3..3


def chatter_points(structure: Structure, cutting: CuttingConfig, speed_rad_s: float,
                   depths_m, duration_s: float = 0.25) -> list[ChatterPoint]:
    """Growth rate and frequency content at ``speed_rad_s`` for each depth (one simulation).

    The tip's y motion over the second half of the run, flattened by its growth
    rate, is projected on the dominant frequency and its tooth-passing sidebands.
    """
    depths = np.atleast_1d(np.asarray(depths_m, dtype=float))
    r = simulate(structure, cutting, float(speed_rad_s), depths, duration=duration_s)
    f_t = cutting.teeth * speed_rad_s / (2 * np.pi)
    tau = 2 * np.pi / (cutting.teeth * speed_rad_s)
    rates = growth_rate(r.times, r.tip, window=max(4 * tau, 0.004), skip=0.5, log_scale=r.log_scale)
    n = r.times.size
    half = slice(n // 2, None)
    t = r.times[half] - r.times[n // 2]
    w = np.hanning(t.size)
    out = []
    for p, depth in enumerate(depths):
        y = r.tip[half, 0, p] * np.exp(r.log_scale[half, p] - r.log_scale[n // 2, p]
                                       - rates[p] * t)
        y = y - y.mean()
        spec = np.abs(np.fft.rfft(y * w))
        f = np.fft.rfftfreq(y.size, r.time_step_s)
        spec[f < 20.0] = 0.0
        i = int(np.argmax(spec))
        # refine the frequency by a fine search of the projection around the peak
        df = f[1] - f[0]
        grid = f[i] + np.linspace(-df, df, 41)
        proj = np.abs(np.exp(-2j * np.pi * np.outer(grid, t)) @ (y * w))
        fc = float(grid[int(np.argmax(proj))])
        amps = []
        for k in range(-SIDEBANDS, SIDEBANDS + 1):
            fk = fc + k * f_t
            amps.append(complex(np.exp(-2j * np.pi * abs(fk) * t) @ (y * w)) if fk > 0 else 0j)
        ref = amps[SIDEBANDS] if abs(amps[SIDEBANDS]) > 0 else 1.0
        out.append(ChatterPoint(float(speed_rad_s), float(depth), float(rates[p]), fc,
                                tuple(a / ref for a in amps)))
    return out


def static_force_harmonics(cutting: CuttingConfig, runout: float, harmonics: int,
                           samples: int = 4096, tooth_offsets=None,
                           engagement_deg: tuple[float, float] | None = None) -> np.ndarray:
    """Complex Fourier coefficients F_k (k = 0..harmonics) of the static cutting force
    per unit depth and unit feed per tooth over one revolution, shape (harmonics+1, 2) (y, z).

    Eq. (16) with chip c_j sin(phi_j): F = (K_t b / 2) sum_j g_j a(phi_j) u_j c_j sin(phi_j),
    u_j = (sin phi_j, cos phi_j); c_j = 1 + runout cos(2 pi j / S) + e_j, e_j the
    ``tooth_offsets`` (relative, one per tooth; none: 0).  As every tooth cuts the same
    pulse f(phi) shifted by 2 pi j / S, F_k = f_k sum_j c_j e^(2 pi i j k / S): the cosine
    runout feeds only the harmonics k = mS +- 1, uneven teeth every harmonic -- the
    half-tooth ones k = (S/2)(2m + 1) through the alternating part of e_j.
    ``engagement_deg`` (entry, exit) overrides the cutting configuration's.
    """
    s = cutting.teeth
    theta = np.arange(samples) * (2 * np.pi / samples)
    j = np.arange(s)
    phi = theta[:, None] + 2 * np.pi * j / s                     # (M, S)
    entry, exit_ = engagement_deg if engagement_deg is not None else \
        (cutting.entry_angle_deg, cutting.exit_angle_deg)
    g = in_cut(phi, math.radians(entry), math.radians(exit_))
    a = tooth_matrix(phi, cutting.Kr)                            # (M, S, 2, 2)
    u = np.stack([np.sin(phi), np.cos(phi)], axis=-1)            # (M, S, 2)
    e = np.zeros(s) if tooth_offsets is None or len(tooth_offsets) == 0 \
        else np.asarray(tooth_offsets, dtype=float)
    chip = (1 + runout * np.cos(2 * np.pi * j / s) + e) * np.sin(phi)
    force = 0.5 * cutting.Kt * np.einsum("ms,msab,msb->ma", g * chip, a, u)   # (M, 2)
    coef = np.fft.rfft(force, axis=0) / samples
    return coef[:harmonics + 1]


@dataclass
class SyntheticCut:
    """A cut to synthesise.  Profiles are piecewise linear through their knots
    (``speed_knots``/``depth_knots``: sequences of (t_s, value)); the chatter
    model is evaluated at every distinct (speed, depth) knot pair."""

    sample_rate_hz: float
    duration_s: float
    speed_knots: list[tuple[float, float]]
    depth_knots: list[tuple[float, float]]
    snr_db: float = 20.0
    feed_per_tooth_m: float = 5e-5
    runout: float = 0.05
    chatter_to_forced_db: float = 10.0
    seed_db: float = -20.0
    sensor: Sensor = field(default_factory=Sensor)
    max_frequency_fraction: float = 0.45
    speed_reading_rate_hz: float = 100.0
    speed_reading_noise: float = 2e-4
    seed: int = 1
    simulation_s: float = 0.25
    #: the true speed's ripple about the profile: (relative amplitude, frequency Hz) of
    #: (1 + a sin 2 pi f t) -- a spindle drive's speed loop; the readings follow it
    speed_ripple: tuple[float, float] = (0.0, 0.0)
    #: a change of depth (of the mean cutting force) rings the least-damped mode (free
    #: vibration 2 zeta |Phi(w_n)| |dF|, decaying at the cut's own rate): off by default
    step_ringing: bool = False
    #: uneven teeth: each tooth's feed per tooth off by this fraction (radial runout of
    #: single teeth, insert heights; one per tooth, e.g. 0.05 for 2.5 um at 50 um/tooth):
    #: every spindle harmonic is forced, the half-tooth ones too (``runout`` is the
    #: once-per-revolution cosine alone, which forces only k = mS +- 1)
    tooth_offsets: tuple[float, ...] = ()
    #: the radial engagement over time, (t_s, entry_deg, exit_deg) knots, piecewise linear
    #: (a pocket corner, a wider step-over); empty: the cutting configuration's.  Only the
    #: forced response (and the step's ringing) follows it: the regenerative part keeps
    #: the configuration's engagement, so use it for stable cuts
    engagement_knots: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self):
        if not (self.sample_rate_hz > 0 and math.isfinite(self.sample_rate_hz)):
            raise ConfigError(f"sample_rate_hz: must be positive, got {self.sample_rate_hz}")
        if not (self.duration_s > 0):
            raise ConfigError(f"duration_s: must be positive, got {self.duration_s}")
        for name in ("speed_knots", "depth_knots"):
            k = np.asarray(getattr(self, name), dtype=float)
            if k.ndim != 2 or k.shape[1] != 2 or k.shape[0] < 1 or np.any(np.diff(k[:, 0]) < 0):
                raise ConfigError(f"{name}: expected increasing (t_s, value) pairs")
        if min(v for _, v in self.speed_knots) <= 0:
            raise ConfigError("speed_knots: spindle speeds must be positive (rad/s)")
        e = np.asarray(self.tooth_offsets, dtype=float)
        if e.size and (e.ndim != 1 or not np.all(np.isfinite(e)) or np.any(e <= -1)):
            raise ConfigError(f"tooth_offsets: expected one finite fraction > -1 per tooth, "
                              f"got {self.tooth_offsets!r}")
        if len(self.engagement_knots):
            k = np.asarray(self.engagement_knots, dtype=float)
            if k.ndim != 2 or k.shape[1] != 3 or np.any(np.diff(k[:, 0]) < 0) \
                    or not np.all(np.isfinite(k)) or np.any(k[:, 1] >= k[:, 2]) \
                    or np.any(k[:, 1] < 0) or np.any(k[:, 2] > 360):
                raise ConfigError(f"engagement_knots: expected increasing (t_s, entry_deg, "
                                  f"exit_deg) with 0 <= entry < exit <= 360, got "
                                  f"{self.engagement_knots!r}")


@dataclass
class SyntheticSignal:
    """Samples and ground truth.

    ``x`` (float64, sensor units) at ``sample_rate_hz`` from t = 0; ``speed_times_s``
    / ``speed_readings`` the spindle-speed topic (rad/s, noisy); ``onset_s`` the first
    time the time-domain growth rate is positive (None: the cut never chatters);
    ``control_t``, ``growth_rate``, ``chatter_amplitude``, ``chatter_frequency_hz``
    on the 1 ms control grid; ``points`` the simulated knots.
    """

    cut: SyntheticCut
    x: np.ndarray
    sample_rate_hz: float
    speed_times_s: np.ndarray
    speed_readings: np.ndarray
    onset_s: float | None
    control_t: np.ndarray
    growth_rate: np.ndarray
    chatter_amplitude: np.ndarray
    chatter_frequency_hz: np.ndarray
    forced_rms: float
    noise_rms: float
    seed_amplitude: float
    saturation_amplitude: float
    points: list[ChatterPoint]

    @property
    def chatters(self) -> bool:
        return self.onset_s is not None

    def seed_decay_per_s(self) -> float:
        """Decay rate of the seed (1/s): its Lorentzian half-width x 2 pi, as generated."""
        return _seed_decay(self.growth_rate)

    def seed_peak_factor(self, watch_s: float) -> float:
        """Expected largest envelope of the stable seed over ``watch_s`` seconds, in units
        of ``seed_amplitude``: the envelope^2 is exponential with mean 1 and correlation
        time 1/decay, so over N = watch_s x decay independent looks its maximum is about
        sqrt(ln N + 0.577) (Gumbel)."""
        n = max(watch_s * self.seed_decay_per_s(), 1.0)
        return math.sqrt(math.log(n) + 0.5772)

    def amplitude_bound_s(self, watch_s: float = 600.0) -> float | None:
        """Earliest time after the onset (s) at which the coherent chatter line
        (``chatter_amplitude`` - ``seed_amplitude``) exceeds the largest envelope the
        stable seed reaches by itself in ``watch_s`` seconds (:meth:`seed_peak_factor`).

        A detector that judges the amplitude near f_c and keeps zero false alarms over
        ``watch_s`` of stable cutting cannot decide earlier (it is not a strict bound:
        it ignores the time any estimate needs, and a very long look could tell the
        seed's bandwidth from a line's).  For growth at a constant sigma from the seed,
        ln(1 + factor) / sigma.  None if the cut never chatters or the line never gets
        there."""
        if self.onset_s is None:
            return None
        level = self.seed_amplitude * (1.0 + self.seed_peak_factor(watch_s))
        after = (self.control_t >= self.onset_s) & (self.chatter_amplitude >= level)
        i = np.flatnonzero(after)
        return float(self.control_t[i[0]] - self.onset_s) if i.size else None


def _engagement_coefficients(cut: SyntheticCut, cutting: CuttingConfig, ct: np.ndarray,
                             k_max: int) -> np.ndarray:
    """``static_force_harmonics`` at each control time's engagement (``engagement_knots``
    interpolated; the configuration's without them): (C, k_max + 1, 2), per unit depth
    and feed per tooth."""
    if not len(cut.engagement_knots):
        c = static_force_harmonics(cutting, cut.runout, k_max, tooth_offsets=cut.tooth_offsets)
        return np.broadcast_to(c, (ct.size,) + c.shape)
    k = np.asarray(cut.engagement_knots, dtype=float)
    angles = np.round(np.stack([np.interp(ct, k[:, 0], k[:, 1]),
                                np.interp(ct, k[:, 0], k[:, 2])], axis=1), 3)
    pairs, which = np.unique(angles, axis=0, return_inverse=True)
    coefs = np.stack([static_force_harmonics(cutting, cut.runout, k_max,
                                             tooth_offsets=cut.tooth_offsets,
                                             engagement_deg=(float(a), float(b)))
                      for a, b in pairs])
    return coefs[np.ravel(which)]


def _ring_increments(cut: SyntheticCut, structure: Structure, mean_force: np.ndarray,
                     ct: np.ndarray, speed_c: np.ndarray, fc: np.ndarray) -> np.ndarray:
    """Per control point, the complex kick a change of the mean force gives the
    least-damped mode's free vibration (sensor units): a step dF of the mean force
    (``mean_force``: ``static_force_harmonics``' k = 0 term x depth, (C, 2) (y, z); x the
    feed) -- a depth or engagement change -- excites a mode of damping ratio zeta at w_n by
    about its static share 2 zeta |Phi(w_n)| |dF| (an SDOF's G(0) = 2 zeta |G(w_n)|), with
    phase e^(-i w_n t) so that kicks spread over a ramp add as the ramp's spectrum at w_n
    (a slow ramp rings little)."""
    df = np.diff(mean_force, axis=0, prepend=mean_force[:1])
    out = np.zeros(ct.size, dtype=complex)
    idx = np.nonzero(np.any(df != 0, axis=1))[0]
    if idx.size == 0:
        return out
    w = 2 * np.pi * fc[idx]
    sp = speed_c[idx]
    rec = structure.receptance(w[:, None], sp)
    fy, fz = df[idx, 0], df[idx, 1]
    phi = np.abs(rec.yy[:, 0] * fy + rec.yz[:, 0] * fz)
    freqs, decay = structure.resonances(sp)
    j = np.argmin(np.abs(freqs - w[:, None]), axis=1)
    rows = np.arange(idx.size)
    zeta = decay[rows, j] / np.maximum(freqs[rows, j], 1e-9)
    gain = np.abs(cut.sensor.gain(fc[idx]))
    out[idx] = 2 * zeta * phi * gain * cut.feed_per_tooth_m * np.exp(-1j * w * ct[idx])
    return out


def _seed_decay(sigma: np.ndarray) -> float:
    """The seed's decay rate (1/s): the median stable rate of the control grid, at least 1."""
    neg = sigma[sigma < 0]
    return max(float(np.median(np.abs(neg))) if neg.size else 10.0, 1.0)


def _nearest_knot(knot_t: np.ndarray, subset, ct: np.ndarray) -> np.ndarray:
    """For each control time, the index (into the knots) of the nearest knot of ``subset``."""
    idx = np.asarray(subset)
    pos = np.clip(np.searchsorted(knot_t[idx], ct), 0, idx.size - 1)
    prev = np.clip(pos - 1, 0, idx.size - 1)
    pick = np.where(np.abs(knot_t[idx][prev] - ct) < np.abs(knot_t[idx][pos] - ct), prev, pos)
    return idx[pick]


def _ripple(cut: SyntheticCut, t: np.ndarray):
    a, f = cut.speed_ripple
    return 1.0 if a == 0 else 1.0 + a * np.sin(2 * np.pi * f * t)


def _interp_profile(knots, t):
    k = np.asarray(knots, dtype=float)
    return np.interp(t, k[:, 0], k[:, 1])


def synthesise(cut: SyntheticCut, structure: Structure, cutting: CuttingConfig,
               point_cache: dict | None = None) -> SyntheticSignal:
    """Generate the signal of ``cut`` for ``structure`` and ``cutting`` (deterministic).

    ``point_cache`` ((speed, depth) -> ChatterPoint) lets callers reuse simulations
    across cuts (benchmarks)."""
    fs = float(cut.sample_rate_hz)
    n = int(round(cut.duration_s * fs))
    t = np.arange(n) / fs
    rng = np.random.default_rng(cut.seed)
    f_max = cut.max_frequency_fraction * fs

    # ---- knots: every (speed, depth) at a knot time of either profile
    knot_t = np.unique(np.concatenate([np.asarray(cut.speed_knots, dtype=float)[:, 0],
                                       np.asarray(cut.depth_knots, dtype=float)[:, 0],
                                       [0.0, cut.duration_s]]))
    knot_t = knot_t[(knot_t >= 0) & (knot_t <= cut.duration_s)]
    ks = _interp_profile(cut.speed_knots, knot_t)
    kd = _interp_profile(cut.depth_knots, knot_t)
    cache = {} if point_cache is None else point_cache
    todo: dict[float, list[float]] = {}
    for s, d in zip(ks, kd):
        key = (round(float(s), 6), round(float(d), 12))
        if key not in cache:
            todo.setdefault(key[0], []).append(key[1])
    for s, ds in todo.items():
        ds = sorted(set(ds))
        for p in chatter_points(structure, cutting, s, ds, cut.simulation_s):
            cache[(s, round(p.depth_m, 12))] = p
    pts = [cache[(round(float(s), 6), round(float(d), 12))] for s, d in zip(ks, kd)]

    # ---- control grid: growth rate, frequencies, amplitude law
    ct = np.arange(0.0, cut.duration_s + CONTROL_DT, CONTROL_DT)
    sigma = np.interp(ct, knot_t, [p.growth_rate_per_s for p in pts])
    # frequencies: the coherent chatter line follows the knots where the model grows
    # (and keeps the last such frequency while it rings down after a stable knot: the
    # mode that chattered decays at its own frequency); the seed is the least-damped
    # mode of the stable knots
    grow = [i for i, p in enumerate(pts) if p.growth_rate_per_s > 0]
    calm = [i for i, p in enumerate(pts) if p.growth_rate_per_s <= 0] or [0]
    if grow:
        fc = np.interp(ct, knot_t[grow], [pts[i].frequency_hz for i in grow])
    else:
        fc = np.full(ct.size, pts[0].frequency_hz)
    f_seed = np.interp(ct, knot_t[calm], [pts[i].frequency_hz for i in calm])
    speed_c = _interp_profile(cut.speed_knots, ct)
    depth_c = _interp_profile(cut.depth_knots, ct)
    # sidebands: relative amplitudes of the nearest growing knot (of the first knot if none)
    # for the coherent line, of the nearest stable knot for the seed (Floquet: a stable
    # mode of the periodic cut rings with its own tooth-passing sidebands)
    nearest = _nearest_knot(knot_t, grow or [0], ct)
    nearest_calm = _nearest_knot(knot_t, calm, ct)
    positive = np.nonzero(sigma > 0)[0]
    onset = None
    if positive.size:
        i = int(positive[0])
        if i == 0:
            onset = 0.0
        else:   # linear crossing between control points
            s0, s1 = sigma[i - 1], sigma[i]
            onset = float(ct[i - 1] + CONTROL_DT * (-s0) / (s1 - s0))

    # ---- forced response through the receptance
    speed = _interp_profile(cut.speed_knots, t) * _ripple(cut, t)
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) / fs)])
    f_spin_min = float(np.min(speed_c)) / (2 * np.pi)
    k_max = max(1, int(f_max // f_spin_min))
    if len(cut.tooth_offsets) not in (0, cutting.teeth):
        raise ConfigError(f"tooth_offsets: one per tooth ({cutting.teeth}), got "
                          f"{len(cut.tooth_offsets)}")
    # per unit depth and feed, at each control point's engagement: (C, K + 1, 2)
    coef_c = _engagement_coefficients(cut, cutting, ct, k_max)
    ctt = ct                             # every 1 ms (a coarser linear interpolation of
    cs, cd = speed_c, depth_c            # the complex amplitudes modulates the lines)
    harm = np.arange(1, k_max + 1)
    omega = np.outer(cs, harm)                                          # (C, K) rad/s
    rec = structure.receptance(omega, cs)
    fy, fz = coef_c[:, 1:, 0], coef_c[:, 1:, 1]
    xy = (rec.yy * fy + rec.yz * fz) * (cd * cut.feed_per_tooth_m)[:, None]   # (C, K) m
    gain = cut.sensor.gain(omega / (2 * np.pi))
    amp = np.where(omega / (2 * np.pi) <= f_max, xy * gain, 0.0)
    forced = np.zeros(n)
    for j, k in enumerate(harm):
        a = amp[:, j]
        if not np.any(a):
            continue
        ar = np.interp(t, ctt, a.real)
        ai = np.interp(t, ctt, a.imag)
        forced += 2 * (ar * np.cos(k * theta) - ai * np.sin(k * theta))
    forced_rms = float(np.sqrt(np.mean(forced ** 2)))
    if not forced_rms > 0:
        raise ConfigError("synthetic cut: no forced vibration in the band (depth 0 everywhere?)")
    noise_rms = forced_rms / 10 ** (cut.snr_db / 20)

    # ---- chatter amplitude law (sensor units)
    a_sat = forced_rms * 10 ** (cut.chatter_to_forced_db / 20) * math.sqrt(2)   # peak of unit-RMS line
    a0 = noise_rms * 10 ** (cut.seed_db / 20) * math.sqrt(2)
    ring = _ring_increments(cut, structure, coef_c[:, 0, :].real * depth_c[:, None], ct, speed_c,
                            fc) if cut.step_ringing else None
    amp_c = np.empty(ct.size)
    a = a0
    z = 0j                       # the ringing's complex envelope (while the cut is stable)
    for i, s in enumerate(sigma):
        if ring is not None:
            z += ring[i]
            if s > 0 and z:      # a growing cut grows from the ringing
                a, z = a + abs(z), 0j
        amp_c[i] = a + abs(z)
        z *= math.exp(min(s, 0.0) * CONTROL_DT)
        if s > 0:
            a = a * math.exp(s * CONTROL_DT * (1 - a / a_sat))
        else:
            a = a0 + (a - a0) * math.exp(s * CONTROL_DT)

    # ---- chatter carrier: f_c and its tooth-passing sidebands, unit RMS at the sensor
    amp_t = np.interp(t, ct, amp_c)
    fc_t = np.interp(t, ct, fc)
    f_t_t = cutting.teeth * speed / (2 * np.pi)
    phase_c = 2 * np.pi * np.concatenate([[0.0], np.cumsum(0.5 * (fc_t[1:] + fc_t[:-1]) / fs)])
    phase_t = cutting.teeth * theta
    ci = np.minimum(np.rint(t / CONTROL_DT).astype(int), ct.size - 1)   # control point of each sample

    def sideband_carrier(knot_of_ctrl, f0_t, phase0):
        """Complex unit line at f0 (phase ``phase0``) with the tooth-passing sidebands of
        the knot each control point is assigned to, as the sensor sees them (main-line
        peak ~1; the real part is the signal)."""
        knot = knot_of_ctrl[ci]
        out = np.zeros(n, dtype=complex)
        norm = np.zeros(n)
        for idx in np.unique(knot):
            sel = knot == idx
            g0 = cut.sensor.gain(pts[int(idx)].frequency_hz)
            for j, rel in enumerate(pts[int(idx)].sidebands):
                k = j - SIDEBANDS
                f_k = f0_t[sel] + k * f_t_t[sel]
                ok = (f_k > 0) & (f_k <= f_max)
                if rel == 0 or not ok.any():
                    continue
                gk = cut.sensor.gain(np.abs(f_k)) / g0 * rel
                out[sel] += np.where(ok, gk * np.exp(1j * (phase0[sel] + k * phase_t[sel])), 0.0)
                norm[sel] += np.where(ok, np.abs(gk) ** 2, 0.0)
        return out / np.sqrt(np.maximum(norm, 1e-30))

    carrier = np.real(sideband_carrier(nearest, fc_t, phase_c))
    # the seed: the least-damped mode kept alive by process noise is a narrow-band
    # random vibration (Lorentzian of half-width |sigma| / 2 pi Hz around f_c, with the
    # stable knot's sidebands), main line RMS a0/sqrt 2; the coherent line grows out of
    # it: (A - a0) carrier, 0 while the cut is stable
    decay = _seed_decay(sigma)
    rho = math.exp(-decay / fs)
    w = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    env = scipy.signal.lfilter([math.sqrt(1 - rho ** 2) / math.sqrt(2)], [1.0, -rho], w)
    fs_t = np.interp(t, ct, f_seed)
    phase_s = 2 * np.pi * np.concatenate([[0.0], np.cumsum(0.5 * (fs_t[1:] + fs_t[:-1]) / fs)])
    seed_part = a0 * np.real(env * sideband_carrier(nearest_calm, fs_t, phase_s))
    chatter = np.maximum(amp_t - a0, 0.0) * carrier + seed_part

    noise = noise_rms * rng.standard_normal(n)
    x = forced + chatter + noise

    # ---- the spindle-speed topic: readings with noise
    n_sp = int(cut.duration_s * cut.speed_reading_rate_hz) + 1
    st = np.arange(n_sp) / cut.speed_reading_rate_hz
    sp = (_interp_profile(cut.speed_knots, st) * _ripple(cut, st)
          * (1 + cut.speed_reading_noise * rng.standard_normal(n_sp)))
    return SyntheticSignal(cut=cut, x=x, sample_rate_hz=fs, speed_times_s=st, speed_readings=sp,
                           onset_s=onset, control_t=ct, growth_rate=sigma, chatter_amplitude=amp_c,
                           chatter_frequency_hz=fc, forced_rms=forced_rms, noise_rms=noise_rms,
                           seed_amplitude=a0, saturation_amplitude=a_sat, points=pts)


__all__ = ["Sensor", "ChatterPoint", "chatter_points", "static_force_harmonics", "SyntheticCut",
           "SyntheticSignal", "synthesise", "SIDEBANDS"]
