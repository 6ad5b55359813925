"""Chatter detection (detection/): decisions against the synthetic generator's ground
truth, the comb following the spindle speed, gaps, hysteresis, minimum data, and the
generator's own physics against independent closed forms.

The generator (detection/synthetic.py) takes growth rates and frequencies from the
time-domain simulation, so every expectation here comes from its ground truth
(``onset_s``: first time the simulated growth rate is positive), never from numbers
pinned for one version of the solver or map.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.detection.buffer import ChunkClock
from chatter_monitor.detection.detector import (CHATTER, CLEAN, WAITING, ChatterDetector,
                                                DetectorSettings, detect_signal, feed_signal)
from chatter_monitor.detection.listening import ChatterFrequencies
from chatter_monitor.detection.spectrum import (harmonic_comb, modulation_mask, modulation_offset,
                                                noise_floor, segment_length, segment_psds,
                                                window_samples)
from chatter_monitor.detection.synthetic import (SyntheticCut, static_force_harmonics,
                                                 synthesise)
from chatter_monitor.model.config import reconstruct
from chatter_monitor.stability.cutting import alpha_for
from chatter_monitor.stability.receptance import build_structure
from chatter_monitor.stability.stability_map import StabilityMap

ROOT = Path(__file__).resolve().parents[1]
MAP = ROOT / "bags" / "stability_map.json.gz"
FS = 20000.0


@pytest.fixture(scope="module")
def model():
    m = StabilityMap.load(MAP)
    cfg = reconstruct(m.config)
    return m, cfg, build_structure(cfg), ChatterFrequencies(m), {}


def _limit(m, speed):
    return float(m.first_unstable_depth[np.searchsorted(m.speeds, speed)])


def _harmonic_offset_hz(f, speed):
    fs = speed / (2 * math.pi)
    return abs(f / fs - round(f / fs)) * fs


def _chatter_cut(model, speeds=(2600.0, 3900.0, 1450.0, 5700.0), snr_db=20.0, seed=3):
    """A depth step (at 0.4 s) from half the map's limit into the lobe at the first
    speed where the time-domain model chatters with a frequency clear of the spindle
    harmonics (the detector's documented blind spot is a line within ~2 bins of one)."""
    m, cfg, st, freqs, cache = model
    for speed in speeds:
        lim = _limit(m, speed)
        for factor in (3.0, 5.0):
            cut = SyntheticCut(FS, 1.2, [(0.0, speed)],
                               [(0.0, 0.5 * lim), (0.4, 0.5 * lim), (0.41, factor * lim)],
                               snr_db=snr_db, seed=seed)
            sig = synthesise(cut, st, cfg.cutting, cache)
            fc = sig.points[-1].frequency_hz
            if sig.chatters and _harmonic_offset_hz(fc, speed) > 60.0:
                return speed, sig
    pytest.fail("no speed where the time-domain model chatters clear of the harmonics")


def _analyses(det, row=lambda t, out: out) -> list:
    """The list that ``row(t, detection)`` of every analysis ``det`` makes from now on
    goes to (its ``_analyse`` wrapped)."""
    rows = []
    orig = det._analyse

    def spy(t):
        out = orig(t)
        rows.append(row(t, out))
        return out
    det._analyse = spy
    return rows


def _reasons(sig, freqs):
    """The default detector fed ``sig`` in 1024-sample chunks, and the (time s, reason)
    of every analysis it made."""
    det = ChatterDetector(DetectorSettings(FS, 8), freqs, keep_spectrum=False)
    reasons = _analyses(det, lambda t, out: (t, out.reason))
    feed_signal(det, sig.x, sig.speed_readings, 1024, sig.speed_times_s)
    return det, reasons


def _ringing_step(model, speed, seed, ripple=(0.0, 0.0)):
    """A stable cut stepping hard from 10 % to 90 % of the map's limit at ``speed`` (rad/s)
    at 0.5 s, the step ringing the least-damped mode (runout 10 %, 40 dB SNR, 1.2 s;
    ``ripple``: the spindle speed's (fraction, Hz)), as bench_detection's steps."""
    m, cfg, st, freqs, cache = model
    lim = float(m.intervals_at(speed)[:, 0].min())        # the map's limit there (bench_detection's)
    cut = SyntheticCut(FS, 1.2, [(0.0, speed)], [(0.0, 0.1 * lim), (0.5, 0.1 * lim), (0.5005, 0.9 * lim)],
                       snr_db=40.0, runout=0.1, seed=seed, step_ringing=True, speed_ripple=ripple)
    return synthesise(cut, st, cfg.cutting, cache)


def _detect(sig, freqs, **kw):
    settings = DetectorSettings(FS, 8, **kw)
    return detect_signal(sig.x, settings, sig.speed_readings, freqs,
                         speed_times_s=sig.speed_times_s)


# ----------------------------------------------------------------- generator physics
def test_static_force_mean_is_eq32_average():
    """Mean static force over a revolution = (K_t/2)(S/2pi) alpha e_y per unit b and c
    (eq. 31-32 closed form); without runout only tooth-passing harmonics remain."""
    from chatter_monitor.model.config import CuttingConfig
    cut = CuttingConfig(teeth=4, Kt=1.5e9, Kr=0.3, entry_angle_deg=0.0, exit_angle_deg=90.0)
    f = static_force_harmonics(cut, runout=0.0, harmonics=12, samples=8192)
    expect = 0.5 * cut.Kt * cut.teeth / (2 * math.pi) * alpha_for(cut)[:, 0]
    assert np.allclose(f[0].real, expect, rtol=2e-3)
    mag = np.abs(f).sum(axis=1)
    ks = np.arange(13)
    assert np.all(mag[(ks % 4 != 0)] < 1e-6 * mag[4])       # only multiples of S
    assert mag[4] > 1e-3 * mag[0]
    g = static_force_harmonics(cut, runout=0.1, harmonics=12, samples=8192)
    assert np.abs(g[1]).sum() > 1e-3 * np.abs(g[0]).sum()   # runout: once per revolution


def test_uneven_teeth_force_every_harmonic_as_the_tooth_sum_says():
    """Each tooth cuts the same pulse shifted by 2 pi j / S, so F_k = f_k sum_j c_j
    e^(2 pi i j k / S) (f_k: one tooth's pulse, S = 1): checked per harmonic against the
    one-tooth force, for alternating and random offsets; the engagement override equals
    a configuration with those angles."""
    from dataclasses import replace as _replace

    from chatter_monitor.model.config import CuttingConfig
    cut = CuttingConfig(teeth=6, Kt=1.5e9, Kr=0.3, entry_angle_deg=121.3, exit_angle_deg=178.9)
    # (angles off the sample grid: a boundary sample is not rounded differently per tooth)
    one = static_force_harmonics(_replace(cut, teeth=1), runout=0.0, harmonics=30, samples=6 * 2048)
    rng = np.random.default_rng(5)
    for e in (0.05 * (-1.0) ** np.arange(6), 0.1 * rng.standard_normal(6)):
        f = static_force_harmonics(cut, runout=0.0, harmonics=30, samples=6 * 2048, tooth_offsets=e)
        k = np.arange(31)
        # tooth j's pulse lags by 2 pi j / S: its k-th coefficient turns by e^(+i k 2 pi j / S)
        tooth_sum = ((1 + e)[None, :] * np.exp(2j * np.pi * np.outer(k, np.arange(6)) / 6)).sum(axis=1)
        expect = one * tooth_sum[:, None]
        assert np.allclose(f, expect, atol=1e-9 * np.abs(f).max())
        assert np.abs(f[3]).sum() > 1e-3 * np.abs(f[6]).sum()    # the half-tooth harmonic
    # the cosine runout alone leaves the half-tooth harmonics empty
    g = static_force_harmonics(cut, runout=0.1, harmonics=30, samples=6 * 2048)
    assert np.abs(g[3]).sum() < 1e-9 * np.abs(g[6]).sum()
    h = static_force_harmonics(_replace(cut, entry_angle_deg=30.0, exit_angle_deg=90.0), 0.1, 30)
    assert np.allclose(static_force_harmonics(cut, 0.1, 30, engagement_deg=(30.0, 90.0)), h)


def test_generator_engagement_knots_switch_the_forced_lines(model):
    """An engagement step in a stable cut: the tooth-passing line's amplitude before and
    after it is the receptance x force of either engagement (from ``static_force_harmonics``
    and the structure, not from the signal path); bad knots and offsets are named."""
    m, cfg, st, freqs, cache = model
    speed = 2600.0
    lim = _limit(m, speed)
    cut = SyntheticCut(FS, 0.6, [(0.0, speed)], [(0.0, 0.5 * lim)], snr_db=60.0,
                       engagement_knots=((0.0, 0.0, 60.0), (0.3, 0.0, 60.0), (0.3005, 0.0, 120.0)))
    sig = synthesise(cut, st, cfg.cutting, cache)
    f_t = cfg.cutting.teeth * speed / (2 * math.pi)
    n = int(0.25 * FS)
    t = np.arange(n) / FS
    for (a, b), x in (((0.0, 60.0), sig.x[int(0.02 * FS):int(0.02 * FS) + n]),
                      ((0.0, 120.0), sig.x[int(0.33 * FS):int(0.33 * FS) + n])):
        c = static_force_harmonics(cfg.cutting, cut.runout, cfg.cutting.teeth,
                                   engagement_deg=(a, b))[cfg.cutting.teeth]
        rec = st.receptance(np.array([[2 * math.pi * f_t]]), np.array([speed]))
        want = 2 * abs((rec.yy[0, 0] * c[0] + rec.yz[0, 0] * c[1]) * 0.5 * lim * cut.feed_per_tooth_m
                       * cut.sensor.gain(f_t))
        got = 2 * abs(np.dot(x, np.exp(-2j * math.pi * f_t * t))) / n
        assert got == pytest.approx(want, rel=0.02)
    with pytest.raises(ConfigError, match="engagement_knots"):
        SyntheticCut(FS, 1.0, [(0.0, speed)], [(0.0, lim)], engagement_knots=((0.0, 90.0, 30.0),))
    with pytest.raises(ConfigError, match="tooth_offsets"):
        SyntheticCut(FS, 1.0, [(0.0, speed)], [(0.0, lim)], tooth_offsets=(0.1, -1.5))
    with pytest.raises(ConfigError, match="one per tooth"):
        synthesise(SyntheticCut(FS, 0.2, [(0.0, speed)], [(0.0, lim)], tooth_offsets=(0.1, 0.0)),
                   st, cfg.cutting, cache)


def test_generator_sign_of_growth_agrees_with_map_far_from_boundary(model):
    """Independent methods: the time-domain growth rate is negative at half the map's
    limit and positive at 5x it (zero-order map vs full A(t) simulation)."""
    m, cfg, st, freqs, cache = model
    speed = 2600.0
    lim = _limit(m, speed)
    sig = synthesise(SyntheticCut(FS, 0.3, [(0.0, speed)], [(0.0, 0.5 * lim), (0.15, 5 * lim)]),
                     st, cfg.cutting, cache)
    assert sig.points[0].growth_rate_per_s < 0 < sig.points[-1].growth_rate_per_s
    assert sig.onset_s is not None and 0.0 < sig.onset_s < 0.15
    # the simulated chatter frequency lies inside one of the map's listening bands
    pred = freqs.at(speed)
    fc = sig.points[-1].frequency_hz
    assert np.min(np.abs(pred - fc) / fc) < DetectorSettings.band_fraction


def test_generator_noise_at_stated_snr(model):
    m, cfg, st, freqs, cache = model
    lim = _limit(m, 2600.0)
    sig = synthesise(SyntheticCut(FS, 0.5, [(0.0, 2600.0)], [(0.0, 0.3 * lim)], snr_db=13.0,
                                  seed=5), st, cfg.cutting, cache)
    assert not sig.chatters
    assert 20 * math.log10(sig.forced_rms / sig.noise_rms) == pytest.approx(13.0)
    # the samples: total power = forced + noise (+ the seed line, 20 dB under the noise)
    power = float(np.mean(sig.x ** 2))
    assert power == pytest.approx(sig.forced_rms ** 2 + sig.noise_rms ** 2, rel=0.03)
    again = synthesise(SyntheticCut(FS, 0.5, [(0.0, 2600.0)], [(0.0, 0.3 * lim)], snr_db=13.0,
                                    seed=5), st, cfg.cutting, cache)
    assert np.array_equal(sig.x, again.x)                    # deterministic


def test_generator_speed_ripple_gives_the_bessel_sidebands(model):
    """speed_ripple (a, f_r): the true speed (1 + a sin 2 pi f_r t) phase-modulates the
    tooth-passing harmonic m f_T with index beta = m f_T a / f_r, so its first sidebands at
    +-f_r stand J1(beta) / J0(beta) under it (and the speed readings follow the ripple)."""
    from scipy.special import jv
    m, cfg, st, freqs, cache = model
    speed, a, f_r = 2600.0, 0.002, 20.0
    cut = SyntheticCut(FS, 4.0, [(0.0, speed)], [(0.0, 0.3 * _limit(m, speed))], snr_db=60.0,
                       runout=0.0, seed=4, speed_ripple=(a, f_r))
    sig = synthesise(cut, st, cfg.cutting, cache)
    ripple = 1 + a * np.sin(2 * np.pi * f_r * sig.speed_times_s)
    assert np.allclose(sig.speed_readings / (speed * ripple), 1.0, atol=1e-3)
    w = np.kaiser(sig.x.size, 12.0)
    spec = np.abs(np.fft.rfft(sig.x * w)) ** 2
    f = np.fft.rfftfreq(sig.x.size, 1 / FS)
    f_t = 8 * speed / (2 * math.pi)

    def peak(f0):
        sel = np.abs(f - f0) <= 1.0
        return float(spec[sel].max())
    for harmonic in (1, 2):
        beta = harmonic * f_t * a / f_r
        expected_db = 20 * math.log10(jv(1, beta) / jv(0, beta))
        for side in (-1, 1):
            got_db = 10 * math.log10(peak(harmonic * f_t + side * f_r) / peak(harmonic * f_t))
            assert got_db == pytest.approx(expected_db, abs=0.5), (harmonic, side)


def test_amplitude_bound_is_log_growth_over_sigma(model):
    """The benchmark's amplitude bound: growth at constant sigma from the seed a0 reaches
    a0 (1 + k) after ln(1 + k) / sigma; k is the Gumbel estimate of the seed's largest
    envelope, checked here against a Monte Carlo of exponential envelope^2 draws."""
    m, cfg, st, freqs, cache = model
    speed = 2600.0
    lim = _limit(m, speed)
    sig = synthesise(SyntheticCut(FS, 1.0, [(0.0, speed)],
                                  [(0.0, 0.5 * lim), (0.3, 0.5 * lim), (0.3005, 2.0 * lim)],
                                  snr_db=20.0, seed=11), st, cfg.cutting, cache)
    assert sig.chatters and sig.onset_s == pytest.approx(0.3, abs=1e-3)
    sigma = float(sig.growth_rate[-1])
    assert sigma > 5.0
    k = sig.seed_peak_factor(600.0)
    bound = sig.amplitude_bound_s(600.0)
    assert bound == pytest.approx(math.log(1 + k) / sigma, abs=2e-3)
    # the factor: sqrt(expected max of N exponential(1) draws), N = 600 s x decay
    n = int(600.0 * sig.seed_decay_per_s())
    draws = np.random.default_rng(3).exponential(size=(200, n)).max(axis=1)
    assert k == pytest.approx(float(np.sqrt(draws).mean()), rel=0.03)
    stable = synthesise(SyntheticCut(FS, 0.3, [(0.0, speed)], [(0.0, 0.5 * lim)], seed=2),
                        st, cfg.cutting, cache)
    assert stable.amplitude_bound_s() is None


# ----------------------------------------------------------------- decisions vs ground truth
def test_detects_chatter_after_ground_truth_onset(model):
    speed, sig = _chatter_cut(model)
    det = _detect(sig, model[3])
    first = det.first_onset()
    assert first is not None, det.state.reason
    latency = first.t_s - sig.onset_s
    assert 0.0 < latency < 0.3
    # the measured frequency is the simulated chatter line or one of its tooth-passing
    # sidebands (f_c + k f_T), never a spindle harmonic
    f_t = 8 * speed / (2 * math.pi)
    fc = sig.points[-1].frequency_hz
    lines = np.array([fc + k * f_t for k in range(-3, 4)])
    assert np.min(np.abs(lines - first.chatter_frequency_hz)) < 0.02 * fc + 30.0
    assert _harmonic_offset_hz(first.chatter_frequency_hz, speed) > 10.0
    assert det.state.chatter and det.state.status == CHATTER
    # the same signal before the onset: no decision
    n_pre = int(sig.onset_s * FS)
    pre = detect_signal(sig.x[:n_pre], DetectorSettings(FS, 8), speed, model[3])
    assert pre.events == [] and pre.state.status == CLEAN


def test_heavy_forced_vibration_no_chatter(model):
    """A stable cut at the speed where a tooth-passing harmonic sits on a structural
    mode (the strongest forced vibration the map offers), 40 dB SNR: no decision,
    although the forced lines stand ~80 dB above the noise floor."""
    m, cfg, st, freqs, cache = model
    s_grid = m.speeds[(m.speeds > 1000) & (m.speeds < 6000)]
    rec = st.receptance(np.outer(s_grid, 8 * np.arange(1, 4)), s_grid)
    k = int(np.argmax(np.abs(rec.yy).max(axis=1)))
    speed = float(s_grid[k])
    lim = _limit(m, speed)
    sig = synthesise(SyntheticCut(FS, 3.0, [(0.0, speed)], [(0.0, 0.5 * lim)], snr_db=40.0,
                                  runout=0.1, seed=11), st, cfg.cutting, cache)
    assert not sig.chatters
    det = _detect(sig, freqs)
    assert det.events == [], det.events
    assert det.state.status == CLEAN and det.state.indicator_db < det.settings.threshold_db
    assert det.analyses > 50


def test_comb_follows_speed_change(model):
    """Speed ramp 1450 -> 2600 rad/s in 0.5 s, heavy forced vibration, no chatter: no
    false alarm while the detector follows the spindle_speed readings; fed only the
    first reading (a comb that does not follow), the harmonics are taken for chatter."""
    m, cfg, st, freqs, cache = model
    lim = min(_limit(m, 1450.0), _limit(m, 2600.0), _limit(m, 2000.0))
    cut = SyntheticCut(FS, 2.5, [(0.0, 1450.0), (1.0, 1450.0), (1.5, 2600.0)],
                       [(0.0, 0.4 * lim)], snr_db=40.0, runout=0.1, seed=7)
    sig = synthesise(cut, st, cfg.cutting, cache)
    assert not sig.chatters
    det, reasons = _reasons(sig, freqs)
    assert det.events == [], [(e.kind, e.t_s, e.chatter_frequency_hz) for e in det.events]
    # the harmonics sweeping through the modes change the forced levels: the status
    # names the speed change, not only a depth or engagement step
    waits = [(t, why) for t, why in reasons if "stepped" in why]
    assert waits and all("spindle speed changing" in why for t, why in waits if 1.05 < t < 1.5)
    assert any("spindle speed changing" in why for t, why in waits)
    stuck = detect_signal(sig.x, DetectorSettings(FS, 8), 1450.0, freqs)
    assert stuck.first_onset() is not None and stuck.first_onset().t_s > 1.0


def test_depth_steps_in_a_stable_cut_are_not_chatter(model):
    """Hard depth steps (0.5 ms) between 10 % and 90 % of the map's limit, up and down,
    at speeds where such a step leaked over the threshold, 40 dB SNR, 10 % runout: the
    time-domain model is stable throughout, the detector decides nothing and says it
    waits for steady cutting while a step is in its window.  Without the step guard
    (``transient_db=0``) the masked spectrum takes the same signals for chatter -- the
    guard is what holds.  (With the harmonics removed, the fit's leftover of a stepping
    line claims its leakage near it, and these three cuts stay quiet unguarded too; the
    benchmark's steps at other speeds do not: README.)"""
    m, cfg, st, freqs, cache = model
    unguarded = 0
    for speed in (1074.0, 1935.0, 3487.0):
        lim = _limit(m, speed)
        depth = [(0.0, 0.1 * lim), (0.4, 0.1 * lim), (0.4005, 0.9 * lim),
                 (0.9, 0.9 * lim), (0.9005, 0.1 * lim)]
        sig = synthesise(SyntheticCut(FS, 1.4, [(0.0, speed)], depth, snr_db=40.0, runout=0.1,
                                      seed=int(speed)), st, cfg.cutting, cache)
        assert not sig.chatters
        settings = DetectorSettings(FS, 8)
        det = ChatterDetector(settings, freqs, keep_spectrum=False)
        reasons = []
        det.set_speed(speed, 0.0)
        for i in range(0, sig.x.size, 1024):
            state = det.add_chunk(sig.x[i:i + 1024], t_end_s=min(i + 1024, sig.x.size) / FS)
            reasons.append((state.t_s, state.status, state.reason))
        assert det.events == [], (speed, [(e.kind, e.t_s, e.indicator_db) for e in det.events])
        stepped = [t for t, status, why in reasons if status == WAITING and "stepped" in why]
        assert stepped and min(stepped) > 0.4 and max(stepped) < 0.9 + 0.2, (speed, stepped)
        assert not any("speed changing" in why for _, _, why in reasons)   # a constant speed
        assert any(0.4 < t < 0.9 for t, status, _ in reasons if status == CLEAN)
        off = _detect(sig, freqs, transient_db=0.0, harmonic_removal=False)
        unguarded += bool(off.events)
    # (two of the three before a step's leakage on a line's flank was tested as a ripple
    # sideband -- spectrum.modulation_offset: it is taken for one at 1935 rad/s)
    assert unguarded >= 1


def test_lines_that_stay_weak_after_a_depth_step_down_do_not_keep_the_detector_waiting(model):
    """A stable cut at 20 dB SNR stepped down from 90 % to 10 % of the limit at 0.4 s:
    the forced lines were strong (40 dB over the noise) before, and are near the noise
    after.  The step guard waits while a window holds the step (the lines' orders of the
    window before stand in when leakage hides them), then listens again.  It used to
    keep those orders for ever and read the weak lines' scatter (0.5-3 dB) as steps:
    the detector waited, deaf, for the rest of the cut (28-30 of 31 analyses), as in the
    bundled chatter bag after its depth ramped down."""
    m, cfg, st, freqs, cache = model
    for speed in (1935.0, 2427.0, 3487.0):
        lim = _limit(m, speed)
        depth = [(0.0, 0.9 * lim), (0.4, 0.9 * lim), (0.4005, 0.1 * lim)]
        sig = synthesise(SyntheticCut(FS, 2.0, [(0.0, speed)], depth, snr_db=20.0, runout=0.1,
                                      seed=7), st, cfg.cutting, cache)
        assert not sig.chatters
        # (every analysis: at 3487 rad/s the wait, 50 ms, can fall between two chunks' ends)
        det, reasons = _reasons(sig, freqs)
        stepped = [t for t, why in reasons if "stepped" in why]
        assert stepped and 0.4 < min(stepped) and max(stepped) < 0.4 + 0.25, (speed, stepped)
        late = [why for t, why in reasons if t > 0.7]
        assert late and all(why.startswith("line at") for why in late), (speed, late)
        assert det.events == [] and det.state.status == CLEAN



def test_chatter_growing_beside_a_residue_class_of_harmonics_is_decided_after_one_segment(model):
    """800 rad/s, 8 teeth, the depth stepped to 3x the limit: the chatter (338 Hz, 44 Hz
    from harmonic 3) and its family f_c + j f_T grow beside harmonics 3, 11, 27, half of
    the strong lines.  The step guard read that growth as a step again and again (and
    re-timed the first step a hop later from the window that saw it at its start), and
    a line's change that never came back held the decision as a step under way: the
    chatter stood 35-45 dB over the noise for 60-190 ms before it was decided (at
    296-391 ms).  Once a segment lies after the step it is decided within four hops and
    the minimum duration."""
    m, cfg, st, freqs, cache = model
    speed = 800.0
    lim = _limit(m, speed)
    settings = DetectorSettings(FS, 8)
    seg, hop = settings.segment(speed), settings.segment(speed) // 4
    for snr in (20.0, 30.0):
        sig = synthesise(SyntheticCut(FS, 0.9, [(0.0, speed)],
                                      [(0.0, 0.5 * lim), (0.3, 0.5 * lim), (0.3005, 3.0 * lim)],
                                      snr_db=snr, seed=1), st, cfg.cutting, cache)
        assert sig.chatters
        det = detect_signal(sig.x, settings, sig.speed_readings, freqs,
                            speed_times_s=sig.speed_times_s)
        on = det.first_onset()
        assert on is not None and abs(on.chatter_frequency_hz - sig.points[-1].frequency_hz) < 15
        late = on.t_s - sig.onset_s
        assert 0 < late <= (seg + 4 * hop) / FS + settings.min_duration(speed), (snr, late)


@pytest.mark.parametrize("speed, factor, seed", [(800.0, 3.0, 1), (1442.0, 3.0, 2)])
def test_chatter_after_a_step_is_decided_by_the_first_whole_segment_after_it(model, speed, factor,
                                                                               seed):
    """A depth step into the lobe (20 dB SNR): the analyses from 8 revolutions after the
    step's bound until a whole segment lies after it listen to the samples since the step
    alone -- the line is over the threshold there, which starts the minimum-duration timer,
    but they decide nothing (the ringing check needs a segment) -- and the first analysis
    with a whole segment after the step decides.  Before: the timer started only there,
    every later sighting of the same step restarted it, and the analyses, a quarter segment
    apart rounded down, fell 2 samples short of a segment after four hops, so the decision
    came 1.25-1.5 segments after the step's bound (800 rad/s: 202 instead of 171 ms after
    the onset)."""
    m, cfg, st, freqs, cache = model
    lim = _limit(m, speed)
    settings = DetectorSettings(FS, 8)
    seg = settings.segment(speed)
    sig = synthesise(SyntheticCut(FS, 0.9, [(0.0, speed)],
                                  [(0.0, 0.5 * lim), (0.3, 0.5 * lim), (0.3005, factor * lim)],
                                  snr_db=20.0, seed=seed), st, cfg.cutting, cache)
    assert sig.chatters
    det = ChatterDetector(settings, freqs, keep_spectrum=False)
    rows = _analyses(det, lambda t, out: (t, det._step_at, out))
    feed_signal(det, sig.x, sig.speed_readings, 1024, sig.speed_times_s)
    on = det.first_onset()
    assert on is not None and abs(on.chatter_frequency_hz - sig.points[-1].frequency_hz) < 15
    i = next(j for j, r in enumerate(rows) if r[0] == on.t_s)
    t, step_at, _ = rows[i]
    assert 0.3 <= step_at < t and (t - step_at) * FS == pytest.approx(seg, abs=5)
    alone = [out for _, _, out in rows[:i] if "alone" in out.reason]
    assert alone and not any(out.chatter for out in alone)
    assert alone[-1].indicator_db >= settings.threshold_db and alone[-1].status == CLEAN
    assert alone[-1].t_s >= on.t_s - settings.min_duration(speed) - seg / 4 / FS


def test_a_window_whose_every_candidate_is_a_sideband_says_so(model):
    """1442 rad/s, a depth step to 2x the limit at 30 dB SNR (the latency benchmark's
    case, no ripple): in the short window after the step the ripple check takes every
    candidate out as a sideband family (+-134 Hz: the growing chatter at 364 Hz sits
    134 Hz from harmonic 1).  The status says there is no line outside them and gives
    the noise floor's level as the indicator.  Before: "line at 0 Hz, -301.2 dB over the
    noise" (the index of an all-zero ratio, and log10 of its floor)."""
    m, cfg, st, freqs, cache = model
    speed = 1441.5508054453035
    lim = _limit(m, speed)
    sig = synthesise(SyntheticCut(FS, 1.5, [(0.0, speed)],
                                  [(0.0, 0.5 * lim), (0.5, 0.5 * lim), (0.5005, 2.0 * lim)],
                                  snr_db=30.0, seed=int(speed) * 7 + 30 + 20), st, cfg.cutting, cache)
    det = ChatterDetector(DetectorSettings(FS, 8), freqs, keep_spectrum=False)
    rows = _analyses(det)
    n = int(0.7 * FS)
    feed_signal(det, sig.x[:n], sig.speed_readings, 1024, sig.speed_times_s)
    masked = [r for r in rows if r.reason.startswith("no line outside the sidebands")]
    assert masked, [r.reason[:80] for r in rows if 0.55 < r.t_s < 0.6]
    assert all(-3.0 < r.indicator_db < 0.0 and r.chatter_frequency_hz is None for r in masked)
    assert not any("line at 0 Hz" in r.reason or r.indicator_db is not None and r.indicator_db < -100
                   for r in rows)
    assert det.first_onset() is not None and det.first_onset().t_s < 0.65     # decided as before


def test_a_step_seen_again_at_a_later_windows_start_keeps_its_tighter_time_bound():
    """forced_step_db bounds a step late by a hop; the step lies within three hops (a
    quarter segment each) before the bound.  A later window that sees the same step at
    its start bounds it later: overlapping spans are one step and the tighter bound
    holds.  A jump in a window's newest blocks is a step of its own, even when its span
    overlaps (a change that goes on moves the bound on).  The same step seen again keeps
    the minimum-duration timer an analysis after its bound started (it used to restart
    it, and the decision came a hop later); a step bounded later restarts it."""
    det = ChatterDetector(DetectorSettings(FS, 8))
    seg, hop = 2514, 628                      # 800 rad/s: 16 revolutions, a quarter of it
    win = window_samples(seg, 2)

    def note(t, ago):
        det._note_step(t, (None, None, None, (2.0, ago)), seg, 2)
        return det._step_at

    first = note(0.128, win - 3 * hop)        # the largest jump between the first blocks
    assert first == pytest.approx(0.128 - (win - 3 * hop) / FS)
    det._above_since = 0.3                    # a line over the threshold since 0.3 s
    assert note(0.159, win - 3 * hop) == first              # the same step, later window
    assert det._above_since == 0.3                          # ... keeps the timer
    assert note(0.5, 0) == pytest.approx(0.5)               # a new step, newest blocks
    assert det._above_since is None                         # ... restarts it
    assert note(0.53, 0) == pytest.approx(0.53)             # going on: the bound moves on
    assert note(0.55, 2 * hop) == pytest.approx(0.53)       # older, inside: kept


def test_a_timer_the_samples_since_a_step_started_is_no_period_doubling_evidence():
    """An analysis of the samples since a step alone decides nothing and does not check a
    ringing, but its line can start the minimum-duration timer: a period doubling heard
    next must start a timer of its own (else one look of a half-tooth rise, after a
    ringing over the threshold, was an onset); a timer a checked analysis started stays."""
    det = ChatterDetector(DetectorSettings(FS, 8))
    det._above_since = det._post_since = 0.3
    det._drop_post_timer()
    assert det._above_since is None
    det._above_since, det._post_since = 0.35, 0.3
    det._drop_post_timer()
    assert det._above_since == 0.35


def test_a_chatter_line_beside_a_half_tooth_harmonic_is_not_called_a_period_doubling(model):
    """The bundled chatter bag's cut: 2427 rad/s (f_spin 386 Hz, 8 teeth), the depth
    stepped from half to 3x the limit; the chatter line at 1416 Hz is 129 Hz (2.7 bins
    of the half-segment look) from the half-tooth harmonic 4 (1545 Hz), inside that
    harmonic's lobe there.  The watch read that leakage as a 23 dB rise and, while the
    line waited on a noted step, decided and reported "period doubling: spindle
    harmonic 4 (1416 Hz ...)".  A doubling vibrates on the harmonic itself: a lobe whose
    peak is more than a bin off it is not one, and the line is decided as the line."""
    m, cfg, st, freqs, cache = model
    speed = 2427.0
    lim = _limit(m, speed)
    sig = synthesise(SyntheticCut(FS, 1.2, [(0.0, speed)],
                                  [(0.0, 0.5 * lim), (0.3, 0.5 * lim), (0.3005, 3.0 * lim)],
                                  snr_db=20.0, runout=0.1, seed=11), st, cfg.cutting, cache)
    assert sig.chatters
    det = ChatterDetector(DetectorSettings(FS, 8), freqs, keep_spectrum=False)
    det.set_speed(speed, 0.0)
    states = []
    for i in range(0, sig.x.size, 1024):
        states.append(det.add_chunk(sig.x[i:i + 1024], t_end_s=min(i + 1024, sig.x.size) / FS))
    loud = [st_ for st_ in states if st_.chatter]
    assert loud and all(st_.kind == "line" for st_ in loud)
    assert abs(loud[-1].chatter_frequency_hz - sig.chatter_frequency_hz[-1]) < 10.0
    assert all(st_.flip_rise_db is None or st_.flip_rise_db < 5.0 for st_ in states)
    assert not any("period doubling" in st_.reason for st_ in loud), loud[-1].reason


def test_forced_step_db_sees_a_step_not_a_ramp_nor_a_line_next_to_a_harmonic():
    """forced_step_db on spindle-harmonic lines (8 teeth, runout) with white noise 80 dB
    under them: steady, a straight ramp of +50 % over the window and a growing line 0.6
    harmonic spacings from a tooth-passing line stay under 0.3 dB; a hard 20 % step is
    seen (> 1 dB) and bounded late in time, by at most half a segment."""
    from chatter_monitor.detection.spectrum import forced_step_db, segment_length, window_samples
    f_spin = 250.0
    seg = segment_length(FS, f_spin, 16)
    n = window_samples(seg, 2)
    t = np.arange(n) / FS
    rng = np.random.default_rng(5)
    ks = np.arange(1, 36)
    amps = np.where(ks % 8 == 0, 1.0, 0.05)

    def lines(a_t):
        return sum(a_t * a * np.cos(2 * np.pi * k * f_spin * t + 0.3 * k) for k, a in zip(ks, amps))

    noise = 1e-4 * rng.standard_normal(n)
    strong = ks[amps > 0.5]
    lo, hi = strong * f_spin * (1 - 1e-3), strong * f_spin * (1 + 1e-3)
    steady, _ = forced_step_db(lines(1.0) + noise, FS, seg, 2, lo, hi)
    ramp, _ = forced_step_db(lines(1.0 + 0.5 * t / t[-1]) + noise, FS, seg, 2, lo, hi)
    grow = 0.3 * np.exp(20 * (t - t[-1])) * np.cos(2 * np.pi * (16.6 * f_spin) * t)
    line, _ = forced_step_db(lines(1.0) + grow + noise, FS, seg, 2, lo, hi)
    assert steady < 0.3 and ramp < 0.3 and line < 0.3, (steady, ramp, line)
    for frac in (0.3, 0.5, 0.7):
        t0 = frac * t[-1]
        db, ago = forced_step_db(lines(np.where(t < t0, 1.0, 1.2)) + noise, FS, seg, 2, lo, hi)
        latest = t[-1] - ago / FS
        assert db > DetectorSettings.transient_db, (frac, db)
        assert t0 <= latest <= t0 + 0.5 * seg / FS, (frac, t0, latest)



def test_a_chatter_familys_harmonics_stay_out_of_the_forced_level_median():
    """Chatter at f_c brings lines f_c + j f_T, each as far from a spindle harmonic as f_c
    (or mirrored): at 800 rad/s, 338 Hz sits 44 Hz from harmonics 3, 5, 11, 13, ... (the
    residue class +-3 mod 8).  Growing into those harmonics' lobes while they are half
    of the strong lines, it moved the median level as a step would (the detector waited
    150 ms with chatter 35-40 dB over the noise).  With the family avoided the chatter
    is no step; a hard 20 % depth step still is, with the same lines avoided."""
    from chatter_monitor.detection.spectrum import chatter_family_hz, forced_step_db
    f_spin = 800.0 / (2 * math.pi)
    f_t = 8 * f_spin
    seg = segment_length(FS, f_spin, 16)
    n = window_samples(seg, 2)
    t = np.arange(n) / FS
    ks = np.arange(1, 41)
    amps = np.where(ks % 8 == 0, 1.0, np.where(np.isin(ks % 8, (3, 5)), 0.5, 0.01))

    def lines(a_t):
        return sum(a_t * a * np.cos(2 * np.pi * k * f_spin * t + 0.3 * k) for k, a in zip(ks, amps))

    f_c = 3 * f_spin - 44.0
    family = chatter_family_hz(f_c, f_t, 0.45 * FS)
    assert np.allclose(family[:4], [f_c, f_t - f_c, f_t + f_c, 2 * f_t - f_c])
    # every member up to f_max, the mirrors j f_T - f_c too (a chatter line above f_T)
    for fc, ft in ((f_c, f_t), (9000.0, f_t), (5000.0, 255.0)):
        brute = sorted({round(abs(fc + j * ft), 6) for j in range(-400, 400)
                        if 0 < abs(fc + j * ft) <= 0.45 * FS})
        assert [round(v, 6) for v in chatter_family_hz(fc, ft, 0.45 * FS)] == brute, fc
    # growing 40 dB over the window, to 10 x the harmonics beside it
    grow = sum(5.0 * np.exp(46.0 * (t - t[-1])) * np.cos(2 * np.pi * f * t + f)
               for f in family[:10])
    noise = 1e-5 * np.random.default_rng(4).standard_normal(n)
    strong = ks[amps > 0.1]
    lo, hi = strong * f_spin * (1 - 2e-3), strong * f_spin * (1 + 2e-3)
    floor = (np.array([0.0, FS / 2]), np.full(2, 2 * 1e-10 / FS))
    seen = forced_step_db(lines(1.0) + grow + noise, FS, seg, 2, lo, hi, floor)[0]
    avoided = forced_step_db(lines(1.0) + grow + noise, FS, seg, 2, lo, hi, floor,
                             avoid_hz=family)[0]
    assert seen > 1.0 and avoided < 0.3, (seen, avoided)
    stepped = forced_step_db(lines(np.where(t < 0.5 * t[-1], 1.0, 1.2)) + noise, FS, seg, 2,
                             lo, hi, floor, avoid_hz=family)[0]
    assert stepped > DetectorSettings.transient_db, stepped
    # (avoiding every strong line would leave no median: then all of them count)
    every = forced_step_db(lines(1.0) + grow + noise, FS, seg, 2, lo[:1], hi[:1], floor,
                           avoid_hz=np.array([lo[0]]))[0]
    assert every == forced_step_db(lines(1.0) + grow + noise, FS, seg, 2, lo[:1], hi[:1], floor)[0]

def _harmonics_signal(f_spin=250.0, ripple=(0.0, 70.0), extra=(), seed=2):
    """Spindle harmonics 1..35 (every 8th: tooth passing, amplitude 1; the others 0.05,
    runout) phase-modulated by a speed ripple (a, f_r), plus ``extra`` lines (Hz, amplitude),
    white noise 1e-4: the window the detector analyses at ``f_spin`` (two 16-rev segments)."""
    seg = segment_length(FS, f_spin, 16)
    n = window_samples(seg, 2)
    t = np.arange(n) / FS
    a, f_r = ripple
    theta = 2 * np.pi * f_spin * (t - a / (2 * np.pi * f_r) * np.cos(2 * np.pi * f_r * t))
    x = sum((1.0 if k % 8 == 0 else 0.05) * np.cos(k * theta + 0.3 * k) for k in range(1, 36))
    x = x + sum(amp * np.cos(2 * np.pi * f * t + 1.0) for f, amp in extra)
    x = x + 1e-4 * np.random.default_rng(seed).standard_normal(n)
    freqs, psds = segment_psds(x, FS, seg, 2)
    psd = psds.mean(axis=0)
    comb = harmonic_comb(freqs, psd, f_spin * (1 - 2e-3), f_spin * (1 + 2e-3), f_min_hz=20.0,
                         f_max_hz=0.45 * FS)
    floor = noise_floor(psd, ~comb.mask)
    return freqs, psd, comb, floor


def test_speed_ripple_sidebands_are_recognised_and_chatter_is_not():
    """modulation_offset: the strongest line outside the comb of harmonics phase-modulated
    by a 0.1 % ripple at 70 Hz (4.5 bins: just outside the comb) is a sideband pair of that
    offset about its harmonic, with
    the pairs of the other strong harmonics as the k^2 law says; chatter near f_T / 2
    with its -1 sideband mirrored about it (914 and 1086 Hz about 1000 Hz, equally strong:
    the worst case) and its +1 sideband at 2914 Hz is not, nor a lone line."""
    freqs, psd, comb, floor = _harmonics_signal(ripple=(1e-3, 70.0))
    df = freqs[1] - freqs[0]
    ratio = np.where(comb.mask, 0.0, psd / floor)
    i = int(np.argmax(ratio))
    assert 10 * np.log10(ratio[i]) > 30                      # a strong line: chatter-like
    mod = modulation_offset(psd, floor, comb, i)
    assert mod is not None and abs(mod.offset_bins * df - 70.0) <= 1.5 * df
    masked = np.where(modulation_mask(psd, floor, comb, mod), 0.0, ratio)
    assert 10 * np.log10(masked.max()) < 10                  # the family is all there was
    for extra in ([(914.0, 3e-3), (1086.0, 3e-3), (2914.0, 1e-3)], [(914.0, 3e-3)]):
        freqs, psd, comb, floor = _harmonics_signal(extra=extra)
        ratio = np.where(comb.mask, 0.0, psd / floor)
        i = int(np.argmax(ratio))
        assert abs(freqs[i] - 914.0) <= df or abs(freqs[i] - 1086.0) <= df
        assert modulation_offset(psd, floor, comb, i) is None, extra


def test_speed_ripple_is_not_chatter_and_chatter_with_ripple_is_heard(model):
    """A stable cut at 800 rad/s whose spindle ripples 0.1 % at 40 Hz: no chatter with the
    modulation check, chatter decided without it (so the check is what keeps it quiet);
    a chatter cut with the same ripple is still detected after its onset."""
    m, cfg, st, freqs, cache = model
    speed = 800.0
    lim = _limit(m, speed)
    cut = SyntheticCut(FS, 6.0, [(0.0, speed)], [(0.0, 0.5 * lim)], snr_db=40.0, runout=0.1,
                       seed=1000, speed_ripple=(1e-3, 40.0))
    sig = synthesise(cut, st, cfg.cutting, cache)
    assert not sig.chatters
    assert not [e for e in _detect(sig, freqs).events if e.kind == "onset"]
    assert [e for e in _detect(sig, freqs, modulation_check=False).events if e.kind == "onset"]
    speed, chat = _chatter_cut(model)
    cut = replace(chat.cut, speed_ripple=(1e-3, 40.0))
    sig = synthesise(cut, st, cfg.cutting, cache)
    on = _detect(sig, freqs).first_onset()
    assert on is not None and 0.0 < on.t_s - sig.onset_s < 0.6
    # chatter 1.8 short-window bins from a spindle harmonic (1441.6 rad/s, 3x the limit:
    # only the 4x fine analysis resolves it) with the ripple: the ripple spreads the speed
    # readings over 0.2 %, which is no drift, so the fine analysis still runs
    speed = 1441.5508054453035
    iv = m.intervals_at(speed)
    lim = float(iv[:, 0].min())
    cut = SyntheticCut(FS, 1.5, [(0.0, speed)], [(0.0, 0.5 * lim), (0.5, 0.5 * lim), (0.5005, 3 * lim)],
                       snr_db=20.0, seed=int(speed) * 7 + 20 + 30, speed_ripple=(1e-3, 40.0))
    sig = synthesise(cut, st, cfg.cutting, cache)
    short_bin_hz = speed / (2 * math.pi) / 16          # the short window's bin (16 revolutions)
    assert sig.chatters and _harmonic_offset_hz(sig.points[-1].frequency_hz, speed) < 2 * short_bin_hz
    on = _detect(sig, freqs).first_onset()
    assert on is not None and 0.0 < on.t_s - sig.onset_s < 0.6
    # and at high speed: 4681 rad/s, where the ripple wobbles the 5960 Hz tooth-passing
    # line's phase by 0.15 rad -- read as an engagement step at every analysis, it kept
    # the detector waiting through the whole chatter (missed; 200 ms without the ripple)
    speed = 4681.0
    lim = float(m.intervals_at(speed)[:, 0].min())
    cut = SyntheticCut(FS, 1.2, [(0.0, speed)], [(0.0, 0.5 * lim), (0.4, 0.5 * lim), (0.4005, 3 * lim)],
                       snr_db=20.0, seed=4, speed_ripple=(1e-3, 40.0))
    sig = synthesise(cut, st, cfg.cutting, cache)
    assert sig.chatters
    det, reasons = _reasons(sig, freqs)
    on = det.first_onset()
    assert on is not None and 0.0 < on.t_s - sig.onset_s < 0.4, (on, reasons[-3:])


def test_chatter_beside_a_harmonic_is_heard_through_a_strong_speed_ripple(model, monkeypatch):
    """A 0.3 % ripple at 40 Hz spreads the speed readings over 0.6 % (3 x the speed
    tolerance): no drift (the two halves' means agree), so the harmonic removal still runs.
    Chatter 1.8 short-window bins from harmonic 6 (1441.6 rad/s, 3x the limit) was missed
    while a spread over 2.5 x the tolerance stopped it (13 of the benchmark's 45 chatter
    cases were)."""
    import chatter_monitor.detection.detector as detector_module
    m, cfg, st, freqs, cache = model
    speed = 1441.5508054453035
    lim = float(m.intervals_at(speed)[:, 0].min())
    cut = SyntheticCut(FS, 1.5, [(0.0, speed)], [(0.0, 0.5 * lim), (0.5, 0.5 * lim), (0.5005, 3 * lim)],
                       snr_db=20.0, seed=int(speed) * 7 + 20 + 30, speed_ripple=(3e-3, 40.0))
    sig = synthesise(cut, st, cfg.cutting, cache)
    short_bin_hz = speed / (2 * math.pi) / 16
    assert sig.chatters and _harmonic_offset_hz(sig.points[-1].frequency_hz, speed) < 2 * short_bin_hz
    spread = np.ptp(sig.speed_readings) / speed
    assert 2.5 * 2e-3 < spread < detector_module.REMOVAL_STEADY_SPREAD * 2e-3
    on = _detect(sig, freqs).first_onset()
    assert on is not None and 0.0 < on.t_s - sig.onset_s < 0.3, on
    # (at the old limit the speed is never steady enough here, and the chatter is missed)
    monkeypatch.setattr(detector_module, "REMOVAL_STEADY_SPREAD", 2.5)
    assert _detect(sig, freqs).first_onset() is None


def _stable_ripple_piece(model, speed, seed, ripple_hz, keep_s):
    """The false-alarm benchmark's 30 s piece (half the map's limit, 40 dB SNR, 10 % runout)
    with a 0.3 % speed ripple at ``ripple_hz``, stable in the time-domain model, cut to its
    first ``keep_s`` (the whole piece is synthesised: a shorter cut draws other noise)."""
    m, cfg, st, freqs, cache = model
    lim = _limit(m, speed)
    cut = SyntheticCut(FS, 30.0, [(0.0, speed)], [(0.0, 0.5 * lim)], snr_db=40.0, runout=0.1,
                       seed=seed, speed_ripple=(3e-3, ripple_hz))
    sig = synthesise(cut, st, cfg.cutting, cache)
    assert not sig.chatters
    return replace(sig, x=sig.x[:int(keep_s * FS)])


@pytest.mark.parametrize("speed, seed, line_hz, order", [
    # the -80 Hz sideband of harmonic 24 (2976 Hz, ~30 dB over the floor) lies inside the
    # lobe of the weak harmonic 23 (2928 Hz, widened for the ripple's speed spread), where
    # it is the maximum: harmonic 23's "peak" was the line itself, harmonic 24 was never
    # tried as its carrier, and the sideband was decided as chatter at 0.597 s
    (800.0, 1003, 24 * 800.0 / (2 * math.pi) - 80.0, 24),
    # the -160 Hz second sideband of the 4440 Hz tooth-passing line (6.4 bins under it,
    # ~15 dB over the floor) is no peak of its own but a shoulder on the line's rising
    # flank: the climb to "the line's own peak" reached the harmonic and no carrier was
    # left (decided as chatter at 0.70 s; 69 false alarms in 10 min of the benchmark)
    (3486.9032896769427, 1009, 8 * 3486.9032896769427 / (2 * math.pi) - 160.0, 8),
])
def test_a_ripple_sideband_beside_a_harmonics_lobe_is_still_a_sideband(
        model, monkeypatch, speed, seed, line_hz, order):
    """A stable cut whose spindle ripples 0.3 % at 80 Hz (the benchmark's 30 s pieces, of
    which the first 0.8 s hold the old false alarm): the sideband the old code decided as
    chatter is tested as one, recognised as the ripple's (carrier and offset) and taken out
    -- not merely left under the threshold -- and no chatter is decided."""
    import chatter_monitor.detection.detector as detector_module
    freqs = model[3]
    sig = _stable_ripple_piece(model, speed, seed, 80.0, 0.8)
    calls = []

    def spy(psd, floor, comb, i):
        mod = modulation_offset(psd, floor, comb, i)
        calls.append((psd, floor, comb, i, mod))
        return mod
    monkeypatch.setattr(detector_module, "modulation_offset", spy)
    assert not [e for e in _detect(sig, freqs).events if e.kind == "onset"]
    # (the mechanism in the masked spectrum, where the sideband stands beside its lobe;
    # with the harmonics removed it is tested against the carriers put back as lines)
    calls.clear()
    det = _detect(sig, freqs, harmonic_removal=False)
    assert not [e for e in det.events if e.kind == "onset"], det.events
    hits = []
    for psd, floor, comb, i, mod in calls:
        df = FS / (2 * (psd.size - 1))
        if abs(i * df - line_hz) <= 1.5 * df:
            # (the ripple's: its frequency or the second sideband's offset, 80 or 160 Hz)
            hits.append((mod and mod.order,
                         mod and min(abs(mod.offset_bins * df - o) for o in (80.0, 160.0)) <= 2 * df,
                         mod and bool(modulation_mask(psd, floor, comb, mod)[i])))
    assert hits and all(h == (order, True, True) for h in hits), hits


def test_a_strong_ripples_second_sideband_is_told_by_its_first_pair(model, monkeypatch):
    """A stable cut at 1074 rad/s whose spindle ripples 0.3 % at 40 Hz (the benchmark's
    30 s piece, seed 1004): the second sideband of the tooth-passing harmonic 40 (6837 Hz
    + 2 x 40 Hz, beta 0.51 there, ~30 dB under the line) stands 15 dB over the noise.  Its
    peers, by the small-index law's k^4, lie under the noise; a first-sideband reading
    met a line beside harmonic 8 that does not fit, and the line was decided as chatter at
    3.555 s.  Its own first pair about harmonic 40 (+-40 Hz) is there, and the Bessel law
    of one index puts the second pair where it is: a sideband, no chatter."""
    import chatter_monitor.detection.spectrum as spectrum_module
    freqs = model[3]
    speed = 1073.890424743718
    sig = _stable_ripple_piece(model, speed, 1004, 40.0, 3.7)
    assert not [e for e in _detect(sig, freqs).events if e.kind == "onset"]
    # without the first pair's test: chatter decided on that second sideband
    monkeypatch.setattr(spectrum_module, "_second_sideband_of", lambda *a, **k: None)
    on = _detect(sig, freqs).first_onset()
    f_spin = speed / (2 * math.pi)
    assert on is not None and abs(on.chatter_frequency_hz - (40 * f_spin + 80.0)) < 15.0, on


def test_a_lopsided_second_pair_on_a_modes_flank_is_still_the_ripples(model, monkeypatch):
    """0.3 % at 40 Hz, 1441.6 rad/s (the benchmark's 30 s piece, seed 1005): the second
    pair about the 3671 Hz tooth-passing line stands 31 dB (+83 Hz) and 41 dB (-83 Hz)
    under it -- the structure weighs the force's sidebands by its response at each, and
    3754 Hz lies on a mode's flank -- so the +83 Hz line has no mirror and was decided as
    chatter at 0.452 s (most of the 126 false alarms in 10 min of the benchmark).  The line
    alone, at twice its first pair's offset and within LOPSIDED_DB of the second sideband
    that pair predicts (the first pairs about the other harmonics agreeing), is the
    ripple's; with the mirror required the old alarm comes back."""
    import chatter_monitor.detection.spectrum as spectrum_module
    freqs = model[3]
    speed = 1441.5508054453035
    sig = _stable_ripple_piece(model, speed, 1005, 40.0, 0.8)
    assert not [e for e in _detect(sig, freqs).events if e.kind == "onset"]
    second = spectrum_module._second_sideband_of
    monkeypatch.setattr(spectrum_module, "_second_sideband_of",
                        lambda *a, lopsided=False: None if lopsided else second(*a))
    on = _detect(sig, freqs).first_onset()
    f_spin = speed / (2 * math.pi)
    assert on is not None and abs(on.chatter_frequency_hz - (16 * f_spin + 80.0)) < 15.0, on


def test_bessel_index_inverts_the_first_sideband_ratio():
    """(J1/J0)^2 of the index found is the ratio asked for; beyond beta 2 there is none."""
    from scipy.special import j0, j1

    from chatter_monitor.detection.spectrum import _bessel_index
    for beta in (0.01, 0.1, 0.51, 1.3):
        r = (j1(beta) / j0(beta)) ** 2
        assert _bessel_index(r) == pytest.approx(beta, rel=1e-6)
    assert _bessel_index(0.0) is None and _bessel_index(100.0) is None


def test_a_speed_ripples_phase_wobble_is_no_step_a_phase_step_is():
    """forced_step_db's complex-amplitude check on one line 90 dB over the noise per bin:
    a phase modulation at 40 Hz (a 0.1 % speed ripple on a 5960 Hz line, 0.15 rad) changes
    the line's evolution at every hop -- with the history before the window that is a
    modulation, no step; without it (the window alone) it read as one.  A single 0.3 rad
    phase step in the window is still a step (or one under way in the newest hop)."""
    from chatter_monitor.detection.spectrum import LEAK_DB, forced_step_db
    fs, seg = 20000.0, 800                      # 4681 rad/s: 40 ms segments, 10 ms hops
    n = 4 * window_samples(seg, 2)
    t = np.arange(n) / fs
    f = 5960.0
    noise = 1e-4 * np.random.default_rng(2).standard_normal(n)
    floor = (np.array([0.0, fs / 2]), np.full(2, 2 * 1e-8 / fs))
    lo, hi = np.array([f]), np.array([f])
    wobble = np.cos(2 * np.pi * f * t + 0.15 * np.sin(2 * np.pi * 40.0 * t)) + noise
    win = window_samples(seg, 2)
    alone = forced_step_db(wobble[-win:], fs, seg, 2, lo, hi, floor)
    known = forced_step_db(wobble[-win:], fs, seg, 2, lo, hi, floor, history=wobble)
    assert max(alone[2], alone[3]) >= LEAK_DB, alone
    assert known[2] < LEAK_DB and known[3] < LEAK_DB, known
    for ago_s, part in ((0.035, 2), (0.012, 3)):     # mid-window: a step; newest hop: under way
        stepped = np.cos(2 * np.pi * f * t + np.where(t > t[-1] - ago_s, 0.3, 0.0)) + noise
        got = forced_step_db(stepped[-win:], fs, seg, 2, lo, hi, floor, history=stepped)
        assert got[part] >= LEAK_DB, (ago_s, got)


# ----------------------------------------------------------------- decision mechanics
def _line_signal(bursts, duration=2.0, f_line=1234.5, amp=2.0, seed=1):
    """White noise (unit variance) plus a line switched on during ``bursts`` [(t0, t1)]."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(duration * FS)) / FS
    on = np.zeros(t.size)
    for a, b in bursts:
        on[(t >= a) & (t < b)] = 1.0
    return rng.standard_normal(t.size) + amp * on * np.sin(2 * np.pi * f_line * t)


def test_minimum_duration_and_hysteresis():
    settings = DetectorSettings(FS, 8, long_factor=0)
    speed = 3000.0                          # 477 Hz spindle; the line at 1234.5 Hz is between
    hold = settings.min_duration(speed)
    hop = settings.segment(speed) // 4 / FS
    # a burst shorter than the minimum duration (minus the window) never decides
    short = detect_signal(_line_signal([(1.0, 1.0 + 0.2 * hold)], amp=2.0), settings, speed)
    long = detect_signal(_line_signal([(1.0, 1.6)], amp=2.0), settings, speed)
    assert short.events == []
    kinds = [e.kind for e in long.events]
    assert kinds == ["onset", "cleared"], kinds
    on, off = long.events
    assert 1.0 < on.t_s < 1.0 + settings.needed_s(speed) + hold + 2 * hop
    assert on.chatter_frequency_hz == pytest.approx(1234.5, abs=5.0)
    assert 1.6 < off.t_s < 1.6 + settings.needed_s(speed) + hold + 2 * hop
    # a line between release and threshold after the onset keeps the decision
    det = ChatterDetector(settings)
    det.set_speed(speed, 0.0)
    x = _line_signal([(0.0, 1.0)], amp=2.0, duration=1.0)
    det.add_chunk(x)
    assert det.chatter
    weak = settings.release_db + 0.6 * (settings.threshold_db - settings.release_db)
    # a line whose peak stands ~weak dB over the floor (per-bin noise power 2/fs*ENBW)
    seg = settings.segment(speed)
    w = np.kaiser(seg, 10.0)
    enbw = seg * np.sum(w ** 2) / np.sum(w) ** 2
    amp = math.sqrt(4 * enbw * 10 ** (weak / 10) * 0.84 / seg)   # 0.84: median/mean floor
    weak_x = _line_signal([(0.0, 1.0)], amp=amp, duration=1.0, seed=2)
    det.add_chunk(weak_x)
    assert settings.release_db <= det.state.indicator_db < settings.threshold_db
    assert det.chatter and [e.kind for e in det.events] == ["onset"]   # held by the band
    fresh = ChatterDetector(settings)                   # the same weak line from clean: no onset
    fresh.set_speed(speed, 0.0)
    fresh.add_chunk(weak_x)
    assert fresh.events == [] and not fresh.chatter



def test_a_line_over_the_threshold_for_the_minimum_duration_is_decided_then():
    """Above 2513 rad/s the hop and the minimum duration are both 10 ms: a line over
    the threshold in two consecutive analyses has stayed over it for the minimum
    duration, and the second decides.  The analysis times, sample-exact but computed
    in floating point, differed by a few 1e-17 s less than 10 ms in some places, and
    the decision came a hop later there (6283 rad/s in the latency table: 80 ms, not
    70)."""
    settings = DetectorSettings(FS, 8, long_factor=0)
    speed = 6283.0
    hold = settings.min_duration(speed)
    assert settings.segment(speed) // 4 / FS == pytest.approx(hold)       # hop = hold
    late = []
    for start in np.arange(1.0, 1.2, 0.0137):
        det = ChatterDetector(settings)
        times = _analyses(det, lambda t, out: (t, out.indicator_db))
        feed_signal(det, _line_signal([(start, 1.6)], amp=2.0, duration=1.7),
                    speed)
        first = next(t for t, ind in times if ind is not None and ind >= settings.threshold_db)
        late.append(det.first_onset().t_s - first)
    assert late == pytest.approx([hold] * len(late), abs=1e-6), late

def test_minimum_data_rule():
    settings = DetectorSettings(FS, 8)
    speed = 2000.0
    need = settings.needed_samples(speed)
    revs = need / FS * speed / (2 * math.pi)
    assert revs == pytest.approx(settings.window_revolutions(), rel=0.02) or \
        need / FS == pytest.approx(1.5 * settings.min_segment_s, rel=0.02)
    # the figures the detector's docstring and the README state: 24 revolutions, >= 60 ms
    assert settings.needed_s(500.0) == pytest.approx(24 / (500.0 / (2 * math.pi)), abs=2 / FS)
    assert settings.needed_s(1393.0) == pytest.approx(0.108, abs=5e-4)
    assert settings.needed_s(8000.0) == pytest.approx(0.060, abs=2 / FS)
    x = _line_signal([(0.0, 5.0)], amp=0.5)
    det = ChatterDetector(settings)
    det.set_speed(speed, 0.0)
    det.add_chunk(x[:need - 1])
    assert det.state.status == WAITING and det.state.indicator_db is None
    assert "collecting" in det.state.reason
    det.add_chunk(x[need - 1:need + settings.segment(speed)])
    assert det.state.indicator_db is not None
    # no speed: no decision at all
    blind = ChatterDetector(settings)
    blind.add_chunk(x)
    assert blind.state.status == WAITING and blind.events == []


def _admit(clock, n, stamp, lost_before=0, exact=False):
    """The chunks ``clock`` hands on for one of ``n`` samples stamped ``stamp``: their gaps."""
    return [g for _, g, _ in clock.admit(None, n, stamp, lost_before, exact=exact)]


def test_a_chunk_known_lost_is_a_gap_however_short():
    """256 samples at 20 kHz are 12.8 ms, within the 20 ms tolerance: by time alone a lost
    chunk of that size is stitched over.  Counted lost (the node reads the DDS publication
    sequence numbers), it is a gap of its length, and the analysis restarts."""
    n = 256
    dt = n / FS
    clock = ChunkClock(FS, tolerance_s=0.02)
    for k in range(1, 21):
        assert _admit(clock, n, 10.0 + dt * k) == [None]
    blind = ChunkClock(FS, tolerance_s=0.02)
    for k in range(1, 21):
        _admit(blind, n, 10.0 + dt * k)
    assert _admit(blind, n, 10.0 + dt * 22) == [None]             # chunk 21 lost: unseen
    [g] = _admit(clock, n, 10.0 + dt * 22, lost_before=1)
    assert g is not None and g.lost_chunks == 1 and clock.gaps == 1
    assert g.missing_s == pytest.approx(dt, abs=1e-9) and g.missing_samples == n
    assert _admit(clock, n, 10.0 + dt * 23) == [None]             # the stream goes on
    for k in range(24, 60):
        _admit(clock, n, 10.0 + dt * k)
    assert clock.gaps == 1 and clock.late == 0                    # never taken back
    # a long loss: the lag gives its length, at once (no hold: the count says it is lost)
    [g] = _admit(clock, n, 10.0 + dt * 65, lost_before=5)
    assert g.missing_s == pytest.approx(5 * dt, abs=1e-9) and clock.gaps == 2
    # chunks known lost before the first of a stream (the node skipped them): reported
    first = ChunkClock(FS, tolerance_s=0.02)
    [g] = _admit(first, n, 10.0, lost_before=3)
    assert g is not None and g.lost_chunks == 3 and g.missing_samples == 3 * n and first.gaps == 1
    assert _admit(first, n, 10.0 + dt) == [None]
    # through the detector: the ring restarts
    det = ChatterDetector(DetectorSettings(FS, 4))
    x = np.random.default_rng(1).normal(size=n * 40)
    for k in range(20):
        det.add_chunk(x[k * n:(k + 1) * n], stamp_s=10.0 + dt * (k + 1))
    assert len(det.ring) == 20 * n
    det.add_chunk(x[21 * n:22 * n], stamp_s=10.0 + dt * 22, lost_before=1)
    assert len(det.ring) == n and det.clock.gaps == 1 and det.gap_log[-1].lost_chunks == 1


def test_gap_detection_chunk_clock():
    clock = ChunkClock(FS, tolerance_s=0.02)
    n = 1024
    dt = n / FS
    rng = np.random.default_rng(0)
    stamps = 10.0 + dt * np.arange(1, 41) + rng.uniform(0, 0.008, 40)   # transport jitter
    gaps = [g for t in stamps for g in _admit(clock, n, t)]
    assert gaps == [None] * 40 and clock.gaps == 0
    # chunk 41 dropped: chunk 42 arrives one chunk duration late -- held until chunk 43,
    # as late, shows that samples are missing: a gap before chunk 42
    assert _admit(clock, n, 10.0 + dt * 42 + 0.003) == [] and clock.held == 1
    g, after = _admit(clock, n, 10.0 + dt * 43 + 0.002)
    assert g is not None and after is None and clock.held == 0
    assert g.at_s == pytest.approx(10.0 + dt * 42 + 0.003)
    assert g.missing_s == pytest.approx(dt, abs=0.01)
    assert g.missing_samples == pytest.approx(n, abs=200)
    assert clock.gaps == 1
    for k in range(44, 70):                                       # ... and confirmed lost
        assert _admit(clock, n, 10.0 + dt * k + 0.002) == [None]
    assert clock.gaps == 1 and clock.late == 0
    # a chunk delivered 60 ms late, the next ones on time: late, nothing lost -- held, then
    # handed on with the next one as one stream: never a gap
    late = ChunkClock(FS, tolerance_s=0.02)
    for k in range(1, 21):
        _admit(late, n, dt * k + 0.001)
    assert _admit(late, n, dt * 21 + 0.06) == [] and late.gaps == 0
    assert _admit(late, n, dt * 22 + 0.001) == [None, None]
    for k in range(23, 30):
        assert _admit(late, n, dt * k + 0.001) == [None]
    assert late.gaps == 0 and late.late == 1 and late.missing_s == 0.0
    # a publisher stalled 0.2 s that catches up in a burst (4 chunks stamped 1 ms apart)
    burst = ChunkClock(FS, tolerance_s=0.02)
    for k in range(1, 21):
        _admit(burst, n, dt * k)
    out = [_admit(burst, n, dt * 24 + 1e-3 * (k - 20)) for k in range(21, 25)]
    assert out == [[], [], [], [None] * 4] and burst.gaps == 0 and burst.late == 3
    # ... and one that lost 0.1 s of samples in the stall (its chunks stay 0.1 s late)
    lossy = ChunkClock(FS, tolerance_s=0.02)
    for k in range(1, 21):
        _admit(lossy, n, dt * k)
    out = [_admit(lossy, n, max(dt * k + 0.1, dt * 24 + 0.1 + 1e-3 * (k - 20)))
           for k in range(21, 30)]
    assert [len(o) for o in out] == [0, 0, 0, 0, 5, 1, 1, 1, 1]   # held while catching up
    g = out[4][0]
    assert g is not None and out[4][1:] == [None] * 4 and lossy.gaps == 1
    assert g.at_s == pytest.approx(dt * 24 + 0.1 + 1e-3) and g.missing_s == pytest.approx(0.1, abs=1e-3)
    # exact stamps (a file's or a bag's sample times): a lag is a gap at once, no hold
    exact = ChunkClock(FS, tolerance_s=0.02)
    for k in range(1, 21):
        _admit(exact, n, dt * k, exact=True)
    [g] = _admit(exact, n, dt * 22, exact=True)
    assert g is not None and g.missing_s == pytest.approx(dt) and exact.held == 0


def test_a_late_chunk_is_analysed_with_the_next_not_restarted():
    """The detector behind the clock: a 40 ms late chunk (a stalled publisher) is held and
    then analysed in order -- the same analyses and decision times as the signal on time,
    no gap and no restart, and a decision inside it dated (on the stamps' clock) when its
    samples were taken, not when it came; a late last chunk is analysed on ``flush``; a
    chunk lost on the way restarts it."""
    x = _line_signal([(0.8, 2.0)], duration=2.0)            # a line from 0.8 s on
    n = 1024
    dt = n / FS

    def run(stamp_of, drop=None, chunks=None):
        det = ChatterDetector(DetectorSettings(FS, 8))
        det.set_speed(3000.0, 0.0)
        det.decided = []          # (kind, signal s, stamp s) of each event as it is decided

        def on_event():
            e = det.events[-1]
            det.decided.append((e.kind, e.t_s, det.end_stamp_s - (det.signal_end_s - e.t_s)))
        for k in range(chunks or x.size // n):
            if k != drop:
                det.add_chunk(x[k * n:(k + 1) * n], stamp_s=stamp_of(k), on_event=on_event)
        return det
    on_time = run(lambda k: 100.0 + dt * (k + 1))
    (onset,) = [k for k in range(x.size // n) if on_time.decided and
                (k + 1) * dt >= on_time.decided[0][1] > k * dt]    # the chunk that decides
    late = run(lambda k: 100.0 + dt * (k + 1) + (0.04 if k == onset else 0.0))
    assert on_time.events and on_time.clock.gaps == 0
    assert late.clock.gaps == 0 and late.clock.late == 1
    assert [(e.kind, e.t_s) for e in late.events] == [(e.kind, e.t_s) for e in on_time.events]
    assert late.analyses == on_time.analyses
    assert late.decided[0][2] == pytest.approx(on_time.decided[0][2], abs=1e-9)   # not +40 ms
    # the last chunk late, nothing after it: held until flushed, then analysed
    last = x.size // n - 1
    tail = run(lambda k: 100.0 + dt * (k + 1) + (0.04 if k == last else 0.0))
    assert tail.clock.held == 1 and tail.samples_in == last * n
    tail.flush()
    assert tail.clock.held == 0 and tail.samples_in == (last + 1) * n
    assert tail.analyses == on_time.analyses and tail.clock.gaps == 0
    lost = run(lambda k: 100.0 + dt * (k + 1), drop=10)
    assert lost.clock.gaps == 1 and lost.gap_log[0].missing_s == pytest.approx(dt, abs=1e-6)
    assert lost.analyses < on_time.analyses


def test_a_late_chunk_then_a_lost_one_is_one_gap_the_loss():
    """A chunk 40 ms late (held), the next lost on the way, the one after on time with the
    loss counted from its sequence number: the lag is the lost chunk's, so the held chunk
    was only late -- handed on contiguous -- and the loss is the one gap, of its length."""
    n = 1024
    dt = n / FS
    clock = ChunkClock(FS, tolerance_s=0.02)
    for k in range(1, 21):
        _admit(clock, n, dt * k)
    assert _admit(clock, n, dt * 21 + 0.04) == []                 # held
    out = clock.admit("23", n, dt * 23, lost_before=1)            # chunk 22 lost
    assert [c for c, _, _ in out] == [None, "23"]                 # the held one, then it
    (_, held_gap, held_stamp), (_, gap, _) = out
    assert held_gap is None and held_stamp == pytest.approx(dt * 21)     # dated on time
    assert gap is not None and gap.lost_chunks == 1 and gap.missing_s == pytest.approx(dt)
    assert clock.gaps == 1 and clock.late == 1 and clock.missing_s == pytest.approx(dt)
    for k in range(24, 60):
        _admit(clock, n, dt * k)
    assert clock.gaps == 1                                        # and it stays one gap


@pytest.mark.parametrize("value", [0.0, 2.5])
def test_a_dead_sensor_is_not_a_clean_signal(value):
    """A signal that holds one value (a dead, disconnected or muted sensor: a real one
    always has noise) waits, saying so -- before, it was "clean" with a NaN indicator and
    numpy's warnings; noise after it is analysed as usual, without a warning."""
    import warnings
    d = ChatterDetector(DetectorSettings(FS, 4))
    d.set_speed(2000.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        st = feed_signal(d, np.full(int(FS), value), 2000.0).state
        assert st.status == WAITING and st.signal_flat and not st.chatter
        assert "dead, disconnected or muted sensor" in st.reason and st.indicator_db is None
        assert d.analyses == 0
        st = feed_signal(d, np.random.default_rng(1).standard_normal(int(FS)), 2000.0).state
    assert st.status == CLEAN and not st.signal_flat and np.isfinite(st.indicator_db)


def test_a_stopping_spindle_does_not_grow_the_window():
    """Readings of a spindle running down (0.5, 0.01 rad/s: under min_spindle_hz) need no
    window of their revolutions: the sample ring stays small (before: 48 million samples,
    386 MB, at 0.5 rad/s, and a MemoryError further down)."""
    d = ChatterDetector(DetectorSettings(FS, 4))
    noise = np.random.default_rng(0).standard_normal(1024)
    for speed in (2000.0, 0.5, 0.01, 1e-6):
        d.set_speed(speed)
        for _ in range(3):
            st = d.add_chunk(noise)
            assert d.ring.capacity <= 1 << 17
    assert st.status == WAITING and "spindle stopped" in st.reason


@pytest.mark.parametrize("speed", [7e4, 1e50])
def test_a_spindle_faster_than_half_the_sample_rate_waits(speed):
    """A spindle frequency at or above fs / 2 (a wrong reading, a low sample rate) leaves no
    harmonic to tell chatter from: the detector waits and says so (before: an IndexError
    at 1e50 rad/s, and "speed changing too fast" at 7e4)."""
    d = ChatterDetector(DetectorSettings(FS, 4))
    st = feed_signal(d, np.random.default_rng(0).standard_normal(int(0.3 * FS)), speed).state
    assert st.status == WAITING and "above half the sample rate" in st.reason and d.analyses == 0


def test_detector_restarts_after_gap():
    settings = DetectorSettings(FS, 8)
    speed = 3000.0
    det = ChatterDetector(settings)
    det.set_speed(speed, 0.0)
    x = _line_signal([], duration=1.0)
    n = 1000
    t = 0.0
    for i in range(0, 10000, n):
        t += n / FS
        det.add_chunk(x[i:i + n], t_end_s=t)
    assert det.state.status == CLEAN
    t += 5 * n / FS                                         # five chunks lost
    det.add_chunk(x[:n], t_end_s=t)
    assert det.state.gaps == 1 and det.gap_log[0].missing_samples == pytest.approx(4 * n, abs=50)
    assert len(det.ring) == n                               # nothing stitched across the gap
    assert det.state.status == WAITING
    nan = det.add_chunk(np.full(n, np.nan), t_end_s=t + n / FS)
    assert nan.gaps == 2 and nan.status == WAITING


def test_settings_errors_name_the_key():
    with pytest.raises(ConfigError, match="threshold_db"):
        DetectorSettings(FS, 8, threshold_db=100.0)
    with pytest.raises(ConfigError, match="release_db"):
        DetectorSettings(FS, 8, threshold_db=12.0, release_db=13.0)
    with pytest.raises(ConfigError, match="teeth"):
        DetectorSettings(FS, 0)
    with pytest.raises(ConfigError, match="sample_rate_hz"):
        DetectorSettings(float("nan"), 8)


def test_wrong_sample_rate_is_reported_and_a_late_start_is_not():
    n = 1024
    slow = ChunkClock(FS, tolerance_s=0.02)           # a late start: a burst, then on time
    for k in range(1, 200):
        _admit(slow, n, max(k * n / FS + 0.001, 0.3 + 1e-4 * k))
    assert slow.rate_warning is None and slow.gaps == 0
    fast = ChunkClock(FS, tolerance_s=0.02)           # the DAQ really runs at 21 kHz
    for k in range(1, 200):
        _admit(fast, n, k * n / 21000.0)
    assert fast.rate_warning is not None and "about 21000 Hz" in fast.rate_warning


@pytest.mark.parametrize("fs", [2000.0, 5000.0, 10000.0, 50000.0])
def test_every_sample_rate_and_speed_analyses_without_error(fs):
    """Short segments (256 samples at 5 kHz) once made the comb index past the spectrum's
    end for harmonics just above the analysed band (an IndexError at 1000 rad/s, 5 kHz).
    White noise at every speed: analyses run, nothing is called chatter; a non-synchronous
    tone 0.37 of the way between two spindle harmonics is found at its frequency (where
    the band below 0.4 fs has room for one)."""
    checked = 0
    rng = np.random.default_rng(7)
    n = int(1.0 * fs)
    t = np.arange(n) / fs
    for speed in np.geomspace(300.0, 9000.0, 23):
        noise = rng.standard_normal(n)
        det = detect_signal(noise, DetectorSettings(fs, 4), float(speed))
        f_spin = speed / (2 * math.pi)
        if f_spin >= 0.5 * fs:              # no harmonic below fs / 2: it waits, saying so
            assert det.analyses == 0 and "above half the sample rate" in det.state.reason
            continue
        assert det.analyses > 0 and not det.events, (fs, speed)
        # (below harmonic 40: above it the speed reading's 0.2 % tolerance widens the comb
        # over everything at low speed; above the listening floor 0.5 f_spin)
        f_tone = (min(math.floor(0.2 * fs / f_spin), 40) + 1.37) * f_spin
        if f_tone > 0.4 * fs:
            continue
        det = detect_signal(noise + 2.0 * np.sin(2 * np.pi * f_tone * t), DetectorSettings(fs, 4),
                            float(speed))
        on = det.first_onset()
        assert on is not None and on.chatter_frequency_hz == pytest.approx(f_tone, rel=0.01), \
            (fs, speed, f_tone, on)
        checked += 1
    assert checked >= 10


def test_indicator_is_line_power_over_noise_in_reference_band():
    """The indicator means the same at every speed: a line of power P over white noise of
    one-sided density N0 reads 10 log10(P / (N0 x 25 Hz)) less the window's equivalent
    noise bandwidth (1.85 bins, Kaiser) plus the median floor's bias (+0.8 dB for 4
    degrees of freedom) -- whether the segments are 126 ms (800 rad/s) or 40 ms long.
    Per bin it would differ by 10 log10(126 / 40) = 5 dB (2 false alarms in 40 min)."""
    from chatter_monitor.detection.spectrum import KAISER_BETA
    fs, sigma, amp = 20000.0, 1.0, 0.3
    w = np.kaiser(4096, KAISER_BETA)
    enbw = w.size * np.sum(w ** 2) / np.sum(w) ** 2
    expected = 10 * math.log10((amp ** 2 / 2) / (2 * sigma ** 2 / fs * 25.0)) \
        - 10 * math.log10(enbw) + 0.8
    rng = np.random.default_rng(1)
    n = int(fs * 2.5)
    t = np.arange(n) / fs
    medians = []
    for speed in (800.0, 2000.0, 8000.0):
        f_spin = speed / (2 * math.pi)
        f = (round(2000.0 / f_spin) + 0.5) * f_spin          # midway between two harmonics
        vals = []
        for k in range(5):
            det = ChatterDetector(DetectorSettings(fs, 4, long_factor=0))
            det.set_speed(speed, 0.0)
            det.add_chunk(sigma * rng.standard_normal(n) + amp * np.sin(2 * np.pi * f * t + k))
            vals.append(det.state.indicator_db)
        medians.append(float(np.median(vals)))
    assert medians == pytest.approx([expected] * 3, abs=1.5), (medians, expected)
    assert max(medians) - min(medians) < 2.0


def test_step_ringing_is_the_modes_static_share_of_the_force_step():
    """``SyntheticCut.step_ringing``: a hard depth step rings the least-damped mode by
    2 zeta |Phi(w)| |dF| -- for Example 4's one-mode lumped tool (y: 389 Hz, k = 5.54e7
    N/m, zeta 0.04) within 10 % of the single-degree-of-freedom step response's
    amplitude dF / k at resonance --, decaying at the cut's own rate; a 20 ms ramp of the
    same size rings by its spectrum at the mode (a few per cent); off by default."""
    from chatter_monitor.detection.synthetic import Sensor
    from chatter_monitor.model import config
    cfg = config.load(ROOT / "config" / "example4_lumped.yaml")
    st = build_structure(cfg)
    coef = static_force_harmonics(cfg.cutting, 0.05, 1)
    feed, d0, d1 = 5e-5, 1e-3, 2e-3

    def run(ramp_s, ringing=True):
        cut = SyntheticCut(FS, 1.0, [(0.0, 3000.0)], [(0.0, d0), (0.5, d0), (0.5 + ramp_s, d1)],
                           snr_db=40.0, sensor=Sensor(kind="displacement"), feed_per_tooth_m=feed,
                           step_ringing=ringing, seed=2)
        return synthesise(cut, st, cfg.cutting)
    sig = run(5e-4)
    assert not sig.chatters
    i = int(np.searchsorted(sig.control_t, 0.5005))          # the first control point after it
    ring = sig.chatter_amplitude[i] - sig.seed_amplitude
    df = abs(coef[0, 0].real) * (d1 - d0) * feed                     # N, the mean y force's step
    f_c = sig.chatter_frequency_hz[i]
    r = f_c / 389.0
    want = 2 * 0.04 * df / (5.54e7 * abs(1 - r * r + 2j * 0.04 * r))
    assert ring == pytest.approx(want, rel=0.02)
    assert ring == pytest.approx(df / 5.54e7, rel=0.10)              # SDOF: dF / k
    # it decays at the cut's own rate (the growth rate at 2 mm, negative)
    j = int(np.searchsorted(sig.control_t, 0.52))
    decay = sig.chatter_amplitude[j] - sig.seed_amplitude
    rate = float(np.mean(sig.growth_rate[i:j]))
    assert rate < 0 and decay == pytest.approx(ring * math.exp(rate * (sig.control_t[j] - sig.control_t[i])),
                                               rel=0.05)
    # a slow ramp rings little; none without the option
    slow = run(0.02)
    k = int(np.searchsorted(slow.control_t, 0.521)) + 1
    assert slow.chatter_amplitude[k] - slow.seed_amplitude < 0.1 * ring
    off = run(5e-4, ringing=False)
    assert off.chatter_amplitude[i] == pytest.approx(off.seed_amplitude)


def test_a_step_that_rings_a_stable_mode_is_not_chatter(model):
    """A hard 10 % -> 90 % depth step at 800 rad/s rings the least-damped mode (336 Hz)
    far over the threshold, decaying at the cut's own rate (about -2.4 1/s at 90 % of the
    limit): without the step guard that is decided as chatter; with it the abrupt step is
    noted at once, and after the wait the line's decay since the step (half-segment
    levels at its frequency) says it is a stable mode ringing -- at the generator's rate."""
    m, cfg, st, freqs, cache = model
    speed = 800.0
    sig = _ringing_step(model, speed, 5)
    assert not sig.chatters
    i = int(np.searchsorted(sig.control_t, 0.52))
    sigma = float(sig.growth_rate[i])
    assert -10.0 < sigma < 0.0
    assert sig.chatter_amplitude[i] > 100 * sig.noise_rms          # the ringing: strong
    assert _detect(sig, freqs, transient_db=0.0).first_onset() is not None   # unguarded: "chatter"
    det, reasons = _reasons(sig, freqs)
    assert det.events == []
    rings = [r for t, r in reasons if "a stable mode ringing, not chatter" in r]
    assert rings, reasons[-1]
    rate = float(rings[-1].split("decays at ")[1].split(" 1/s")[0])
    assert rate == pytest.approx(-sigma, rel=0.3)


def test_a_mode_ringing_beside_a_harmonic_is_not_chatter_with_the_harmonics_removed(model):
    """1112 rad/s (a tooth-passing harmonic on a mode): a hard 10 % -> 90 % step rings the
    mode at 337 Hz, 17 Hz from spindle harmonic 2.  The masked comb hid that line; the
    harmonic removal (the default since f0d6308) hears it, 35 dB over the noise, while the
    decay check's blocks, long enough to hold the harmonic off their main lobe, needed
    206 ms: it was decided as chatter (25-30 false alarms in the benchmark's first 59
    ringing steps, none before the removal).  The blocks lose their harmonics first and
    half a segment is enough: no onset, and the reason names the decay."""
    m, cfg, st, freqs, cache = model
    speed = 1112.0
    sig = _ringing_step(model, speed, 3000)
    assert not sig.chatters
    f_ring = 337.0
    harmonic = 2 * speed / (2 * math.pi)
    assert abs(harmonic - f_ring) < 20.0                      # the case: beside harmonic 2
    det, reasons = _reasons(sig, freqs)
    assert det.events == [], [(e.kind, round(e.t_s, 3), e.chatter_frequency_hz) for e in det.events]
    rings = [r for t, r in reasons if "a stable mode ringing, not chatter" in r]
    assert rings and abs(float(rings[-1].split("the line at ")[1].split(" Hz")[0]) - f_ring) < 5.0


@pytest.mark.parametrize("growth_per_s, blocks, wobble, told", [
    (0.0, 3, 0.0, "too early to tell a stable mode ringing from chatter (3 of 5 blocks)"),  # neither grows nor decays: held
    (0.0, 4, 0.0, "too early to tell a stable mode ringing from chatter (4 of 5 blocks)"),
    (0.0, 6, 0.0, None),                            # enough blocks: no decay, so not ringing
    (-4.0, 6, 0.0, "a stable mode ringing, not chatter"),
    (20.0, 3, 0.0, None),                           # grows as chatter does: not held
    (20.0, 3, 0.1, None),
])
def test_the_ringing_check_holds_a_line_it_cannot_tell_yet(model, growth_per_s, blocks, wobble,
                                                           told):
    """A line after a depth step, its amplitude growing at ``growth_per_s`` (1/s; negative:
    a ringing decaying; ``wobble``: modulated by that fraction at 40 Hz, as a speed ripple
    scatters the levels): with fewer than RING_MIN_BLOCKS blocks since the step the check
    cannot tell a ringing -- a line that does not grow at RING_DECAY_PER_S is held
    undecided, one growing as chatter does is not, through the wobble too; with enough
    blocks the regression tells (3 false alarms in 708 ringing steps under a 0.3 % ripple
    at 40 Hz before, 0 after: bench_detection.py).  The first analysis with a whole
    segment after the step has 3 blocks (``STEP_EDGE_SAMPLES``), and a line over the
    threshold since the samples after the step alone can be decided there."""
    from chatter_monitor.detection.detector import RING_MIN_BLOCKS
    assert RING_MIN_BLOCKS == 5
    m, cfg, st, freqs, cache = model
    det = ChatterDetector(DetectorSettings(FS, 8), freqs, keep_spectrum=False)
    speed = 2427.0
    seg = det.settings.segment(speed)
    hop, block = max(64, seg // 4), seg // 2
    span = block + (blocks - 1) * hop + hop // 2       # samples since the step
    n = 4 * span
    t = np.arange(n) / FS
    since = np.clip(t - t[n - span], 0.0, None)
    x = np.random.default_rng(1).normal(size=n) * 1e-3 + np.exp(growth_per_s * since) \
        * (1.0 + wobble * np.sin(2 * math.pi * 40.0 * t)) * np.sin(2 * math.pi * 1352.0 * t)
    det.ring.resize(n)
    det.ring.append(x)
    det._step_at = t[n - span]
    out = det._ringing(t[-1], 1352.0, speed, seg)       # (between harmonics 3 and 4)
    if told is None:
        assert out is None, out
    else:
        assert out is not None and told in out, out


def test_a_ringing_step_under_a_speed_ripple_is_a_ringing_all_along(model):
    """A single ringing step (10 % -> 90 % at the resonant 1112 rad/s) under a 0.3 % speed
    ripple at 40 Hz: the mode's line stands 29-34 dB over the noise for the 0.3 s after the
    step's guard, and every analysis tells it a stable mode ringing, none an onset.  (Two
    analyses over the threshold were a false alarm at 0.70 s before a line whose decay was
    told stayed a ringing while it did not grow: :func:`test_a_ringing_told_stays_a_ringing_while_it_does_not_grow`.)"""
    m, cfg, st, freqs, cache = model
    speed = 1111.7530107760967                 # (the benchmark's first resonant speed)
    sig = _ringing_step(model, speed, 3198, ripple=(0.003, 40.0))
    assert not sig.chatters
    det, reasons = _reasons(sig, freqs)
    assert det.events == [], [(e.kind, round(e.t_s, 3), e.chatter_frequency_hz) for e in det.events]
    heard = [(t, r) for t, r in reasons if 0.6 <= t <= 0.8 and r.startswith("line at 33")]
    assert len(heard) >= 8, reasons
    assert all("a stable mode ringing, not chatter" in r for t, r in heard), heard


def test_a_ringing_told_stays_a_ringing_while_it_does_not_grow():
    """ring_verdict, the ringing check's decision from a line's levels in the blocks since
    a step (one every 22.6 ms, as at 1112 rad/s): 59.2, 58.7, 57.8 (, 57.1) dB decay at 3.6
    1/s, told by the regression; then a level the ripple scatters up (58.2 dB) leaves the
    regression unconfirmed and the pencil without a decay -- a line told before since this
    step stays a ringing (held undecided), one never told is nothing told; a line rising,
    slower than chatter grows, stays a ringing without the pencil; one that grows at 28 dB/s
    is not held whatever was told."""
    from chatter_monitor.detection.detector import (DECAYS, EARLY, RING_MIN_BLOCKS, STILL,
                                                    ring_verdict)
    ts = 0.6 + 0.0226 * np.arange(6)
    asked = []

    def no_decay():
        asked.append(1)
        return None

    def verdict(levels, told):
        asked.clear()
        return ring_verdict(ts[:len(levels)], np.array(levels, dtype=float), told, no_decay)

    kind, rate = verdict([59.2, 58.7, 57.8], False)
    assert kind == DECAYS and rate == pytest.approx(3.57, abs=0.01) and not asked
    kind, rate = verdict([59.2, 58.7, 57.8, 57.1], False)
    assert kind == DECAYS and rate == pytest.approx(3.67, abs=0.01)
    scattered = [59.2, 58.7, 57.8, 57.1, 58.2]
    assert len(scattered) >= RING_MIN_BLOCKS
    assert verdict(scattered, True) == (STILL, None) and asked          # the pencil was asked
    assert verdict(scattered, False) == (None, None)
    assert verdict(scattered + [57.9], True) == (STILL, None)
    # the pencil's decay, when it has one, is told
    assert ring_verdict(ts[:5], np.array(scattered), True, lambda: 2.0) == (DECAYS, 2.0)
    assert ring_verdict(ts[:5], np.array(scattered), True, lambda: 1.0) == (STILL, None)
    # rising at 1.3 dB/s: not growing as chatter does (8.7 dB/s is 1 1/s), no pencil
    assert verdict([57.1, 57.0, 57.3, 57.1, 57.2], True) == (STILL, None) and not asked
    # fewer blocks than RING_MIN_BLOCKS, not confirmed, not growing: too early
    assert verdict([57.1, 57.4, 57.0], False) == (EARLY, None)
    # growing at 28 dB/s (3.3 1/s): nothing holds it
    assert verdict([57.0, 57.5, 58.2, 58.9, 59.5], True) == (None, None)
    assert verdict([57.0, 57.5, 58.2], False) == (None, None)


def test_decisions_do_not_hang_on_the_last_bits_of_the_signal(model):
    """The ringing step under a 0.3 % speed ripple at 40 Hz, and the same signal with every
    sample changed by 1e-13 of itself (what a CPU's AVX2 and AVX-512 arithmetic differ
    by): every analysis says the same.  (The spindle frequency took one of two tied
    estimates by rounding; the levels of the ringing check then moved by 0.1 dB, and on an
    AVX-512 machine the regression told a decay where on an AVX2 one it broke.)"""
    m, cfg, st, freqs, cache = model
    sig = _ringing_step(model, 1111.7530107760967, 3198, ripple=(0.003, 40.0))
    rng = np.random.default_rng(5)
    nudged = replace(sig, x=sig.x * (1 + 1e-13 * rng.standard_normal(sig.x.size)))
    _, a = _reasons(sig, freqs)
    _, b = _reasons(nudged, freqs)
    assert len(a) > 40
    assert [r for _, r in a] == [r for _, r in b], [(t, r) for (t, r), (_, q) in zip(a, b) if r != q][:3]


def test_the_ringing_check_blocks_stay_where_they_were_placed():
    """ring_block_ends: the newest block and earlier analyses' ends (every hop) -- all of
    them up to 24 blocks; beyond, every 2nd, 4th, ... of the stream's analyses (12-24
    blocks), so that at the next analysis every block but the newest is one already
    placed, and they still spread over the whole time since the step."""
    from chatter_monitor.detection.detector import ring_block_ends
    hop = 310
    for reach in range(2 * hop, 24 * hop):                     # up to 24: every hop
        back = ring_block_ends(100 * hop, hop, reach)
        assert list(back) == [m * hop for m in range(reach // hop, -1, -1)]
    placed_before = None
    for q in range(40, 800):                # an analysis every hop, the step at q = 30
        total, reach = q * hop, (q - 30) * hop - 600
        if reach < 2 * hop:
            continue
        back = ring_block_ends(total, hop, reach)
        ends = set(int(x) for x in total - back)
        assert 3 <= back.size <= 24 and back[-1] == 0 and back[0] <= reach
        assert np.all(np.diff(back) < 0)
        if reach > 24 * hop:
            assert back.size >= 12 and back[0] > 0.8 * reach   # spread back to the step
        if placed_before is not None:
            assert ends - {total} <= placed_before, q       # only the newest is new
        placed_before = ends


def test_the_ringing_check_cleans_each_block_once(model, monkeypatch):
    """The decay check's blocks (harmonics removed, 0.7 ms each at 2427 rad/s) are kept
    between analyses: a block with the same samples as one an earlier analysis cleaned is
    taken as it was (the frequency refined from it does not depend on the reading).  The ringing step above gives the same
    reason at every analysis with the kept blocks as with every block cleaned afresh, for
    a small part of the work."""
    import chatter_monitor.detection.detector as D
    m, cfg, st, freqs, cache = model
    speed = 1112.0
    sig = _ringing_step(model, speed, 3000)
    cleaned = [0]
    remove = D.remove_harmonics

    def counted(*a, **k):
        cleaned[0] += 1
        return remove(*a, **k)
    monkeypatch.setattr(D, "remove_harmonics", counted)
    det, with_kept = _reasons(sig, freqs)
    n_kept = cleaned[0]
    ringing = D.ChatterDetector._ringing

    def afresh(self, *a):
        self._ring_blocks = {}
        return ringing(self, *a)
    monkeypatch.setattr(D.ChatterDetector, "_ringing", afresh)
    cleaned[0] = 0
    det, reasons = _reasons(sig, freqs)

    def rate(r):
        return float(r.split("decays at ")[1].split(" 1/s")[0]) if "decays at " in r else None
    assert [(t, rate(r) is None) for t, r in reasons] == [(t, rate(r) is None) for t, r in with_kept]
    rates = [(rate(a), rate(b)) for (_, a), (_, b) in zip(reasons, with_kept) if rate(a) is not None]
    print(rates)
    assert len(rates) >= 5 and max(abs(a - b) for a, b in rates) <= 0.15, rates
    # (the rest of each reason is the same)
    assert [r.split("decays at ")[0] for t, r in reasons] == [r.split("decays at ")[0] for t, r in with_kept]
    assert cleaned[0] >= 100 and n_kept < 0.3 * cleaned[0], (n_kept, cleaned[0])


def test_a_mode_ringing_under_a_speed_ripple_is_not_chatter(model):
    """The same ringing step with the spindle speed rippling 0.3 % at 40 Hz: the ripple's
    sidebands of harmonic 2 (314 and 394 Hz) and the harmonic's leftover share the decay
    check's 45 ms blocks with the ringing line, and the blocks' levels scatter by 1-2 dB
    (60.1, 61.0, 58.4, 57.8, 58.1 dB against a smooth 60.1 ... 57.3 without the ripple):
    the regression confirmed no decay and this step was decided as chatter at 0.655 s (13
    false alarms in the benchmark's 236 such steps).  The matrix pencil (decay.py) gives
    the neighbours poles of their own and the ringing its decay: no onset."""
    m, cfg, st, freqs, cache = model
    speed = 1112.0
    sig = _ringing_step(model, speed, 3008, ripple=(0.003, 40.0))
    assert not sig.chatters
    det, reasons = _reasons(sig, freqs)
    assert det.events == [], [(e.kind, round(e.t_s, 3), e.chatter_frequency_hz) for e in det.events]
    assert any("a stable mode ringing, not chatter" in r for t, r in reasons)


def test_the_pencil_decay_rate_of_a_line_beside_stationary_neighbours():
    """decay.decay_rate against the exponent put in: a line at 337 Hz decaying at 3 1/s
    with a harmonic's leftover 17 Hz away and two ripple sidebands 23 and 57 Hz away (each
    a third of the line's amplitude and more), 30 dB of white noise; growing at 20 1/s; and
    a steady line (0).  Too short a span gives None."""
    from chatter_monitor.detection.decay import decay_rate
    fs = 20000.0
    t = np.arange(int(0.15 * fs)) / fs
    rng = np.random.default_rng(7)
    neighbours = (0.5 * np.cos(2 * np.pi * 354.0 * t + 0.3) + 0.3 * np.cos(2 * np.pi * 314.0 * t + 1.1)
                  + 0.3 * np.cos(2 * np.pi * 394.0 * t + 2.0))
    noise = 10 ** (-30 / 20) / math.sqrt(2) * rng.standard_normal(t.size)
    for sigma in (3.0, -20.0, 0.0):
        x = np.exp(-sigma * t) * np.cos(2 * np.pi * 337.0 * t) + neighbours + noise
        assert decay_rate(x, fs, 337.0) == pytest.approx(sigma, abs=0.6), sigma
    assert decay_rate(np.cos(2 * np.pi * 337.0 * t[:200]), fs, 337.0) is None


# ----------------------------------------------------------------- engagement steps
def test_a_line_whose_phase_steps_holds_a_step_a_drifting_or_growing_one_not():
    """forced_step_db's leakage term on one line 90 dB over the noise per bin: a 30 deg
    phase step mid-window (no level change: the median-level measure stays under the
    0.5 dB of ``transient_db``)
    predicts leakage over LEAK_DB; the same line 0.3 bin off its nominal frequency (a speed
    reading's error) predicts none, nor does a line growing at 40 1/s inside its lobe
    (chatter beside a harmonic: its evolution changes for good, a step's comes back)."""
    from chatter_monitor.detection.spectrum import LEAK_DB, forced_step_db
    fs, seg = 20000.0, 800
    n = window_samples(seg, 2)
    t = np.arange(n) / fs
    f = 1000.0
    rng = np.random.default_rng(3)
    noise = 1e-3 * rng.standard_normal(n)
    floor = (np.array([0.0, fs / 2]), np.full(2, 2 * 1e-6 / fs))       # white: 2 sigma^2 / fs
    lo, hi = np.array([f]), np.array([f])
    phase = np.where(t > t[n // 2], math.radians(30.0), 0.0)
    stepped = forced_step_db(np.cos(2 * np.pi * f * t + phase) + noise, fs, seg, 2, lo, hi, floor)
    assert stepped[0] < 0.5 and stepped[2] > LEAK_DB
    drift = forced_step_db(np.cos(2 * np.pi * (f + 0.3 * fs / seg) * t) + noise, fs, seg, 2,
                           lo, hi, floor)
    assert drift[2] < LEAK_DB - 10
    grow = np.cos(2 * np.pi * f * t) + 0.05 * np.exp(40 * t) * np.cos(2 * np.pi * (f + 12.5) * t)
    assert forced_step_db(grow + noise, fs, seg, 2, lo, hi, floor)[2] < LEAK_DB


def test_a_lone_line_near_the_noise_scatters_under_the_noise_margin_a_step_over_it():
    """One line 35-40 dB over the floor density (23-28 dB over its lobe's noise in a
    half-segment block): its level history scatters by 0.6-1 dB in second differences,
    over ``transient_db`` (0.5 dB) in many windows -- read as a step, the detector
    waited, again and again, through a whole chatter.  With the floor, forced_step_db counts a median-level step
    only beyond STEP_NOISE_SIGMAS of that scatter (from the closed form
    10 log10(e) sqrt(2 c N / P), checked here against the measured scatter); a hard
    +6 dB step is still seen."""
    from chatter_monitor.detection.spectrum import STEP_NOISE_SIGMAS, forced_step_db
    fs, seg = 20000.0, 800
    n = window_samples(seg, 2)
    t = np.arange(n) / fs
    f = 1000.0
    sigma_n = 1e-3
    floor = (np.array([0.0, fs / 2]), np.full(2, 2 * sigma_n ** 2 / fs))   # white: 2 s^2 / fs
    # the line's amplitude for a power density 40 dB over the floor's, from the measured
    # density of a unit line (segment_psds' normalisation)
    from chatter_monitor.detection.spectrum import segment_psds
    freqs, psds = segment_psds(np.cos(2 * np.pi * f * t), fs, seg, 2)
    peak = psds.mean(axis=0)[int(round(f / (fs / seg)))]
    a = math.sqrt(1e4 * floor[1][0] / peak)
    lo, hi = np.array([f]), np.array([f])
    raw, kept, stepped = [], [], []
    for seed in range(40):
        noise = sigma_n * np.random.default_rng(seed).standard_normal(n)
        x = a * (0.56 if seed % 2 else 1.0) * np.cos(2 * np.pi * f * t) + noise   # 35 / 40 dB
        raw.append(forced_step_db(x, fs, seg, 2, lo, hi)[0])
        kept.append(forced_step_db(x, fs, seg, 2, lo, hi, floor)[0])
        y = a * np.where(t > t[n // 2], 2.0, 1.0) * np.cos(2 * np.pi * f * t) + noise
        stepped.append(forced_step_db(y, fs, seg, 2, lo, hi, floor)[0])
    assert sum(r > DetectorSettings.transient_db for r in raw) >= 6, sorted(raw)
    # the closed form against the measured scatter of the level's second differences
    # (same blocks as forced_step_db: half segments at 50 % overlap, Kaiser, main lobe)
    from chatter_monitor.detection.spectrum import KAISER_BETA, MAIN_LOBE_BINS, _segment_spectra
    block, blocks = seg // 2, 1 + (n - seg // 2) // (seg // 4)
    w = np.kaiser(block, KAISER_BETA)
    c = np.sum(w ** 4) * block / np.sum(w ** 2) ** 2
    for level in (1.0, 0.56, 0.3):
        dd, ratio = [], []
        for seed in range(100, 300):
            x = a * level * np.cos(2 * np.pi * f * t) + \
                sigma_n * np.random.default_rng(seed).standard_normal(n)
            fb, pb, _ = _segment_spectra(x, fs, block, blocks)
            df = fb[1] - fb[0]
            i = int(np.floor(f / df - MAIN_LOBE_BINS + 0.5))
            j = int(np.ceil(f / df + MAIN_LOBE_BINS - 0.5)) + 1
            p = pb[:, i:j].sum(axis=1)
            dd += list(np.diff(10 * np.log10(p), 2))
            ratio.append((p.mean() - (j - i) * floor[1][0]) / floor[1][0])
        closed = 10 * math.log10(math.e) * math.sqrt(2 * c / np.mean(ratio)) * math.sqrt(6)
        assert np.std(dd) == pytest.approx(closed, rel=0.15), (level, np.std(dd), closed)
    assert max(kept) == 0.0
    assert min(stepped) > 3.0
    assert STEP_NOISE_SIGMAS >= 3.0


def test_an_engagement_step_beside_a_resonant_line_is_not_chatter(model, monkeypatch):
    """The map's cutter at 1112 rad/s, where tooth passing (1416 Hz) meets a mode and
    stands 40 dB over every other line; uneven teeth 5 %; the arc steps 90 <-> 60 deg
    every 0.5 s at half the limit.  That line changes by 0.6 dB in level (no median moves)
    but its phase jumps: without the leakage term its leakage 65 Hz beside it was
    decided as chatter (1481 Hz, 28 dB); with it, the steps are seen and wait."""
    import chatter_monitor.detection.detector as detector_module
    m, cfg, st, freqs, cache = model
    speed = 1112.0
    lim = _limit(m, speed)
    knots = []
    for j in range(4):
        e = 90.0 if j % 2 == 0 else 60.0
        knots += [(0.5 * j, 0.0, e), (0.5 * j + 0.4995, 0.0, e)]
    offsets = tuple(0.05 * np.random.default_rng(5000).standard_normal(8))
    sig = synthesise(SyntheticCut(FS, 2.0, [(0.0, speed)], [(0.0, 0.5 * lim)], snr_db=40.0,
                                  runout=0.1, seed=5000, tooth_offsets=offsets,
                                  engagement_knots=tuple(knots)), st, cfg.cutting, cache)
    assert not sig.chatters
    det, reasons = _reasons(sig, freqs)
    assert det.events == []
    assert any("a strong forced line stepped inside the window (its leakage" in r
               for _, r in reasons)
    # (the masked spectrum without the leakage term: the step's leakage is chatter -- and
    # without the ripple check, which now takes a leakage shoulder on the line's flank,
    # mirrored about it, for a sideband; with the harmonics removed the fit's leftover of
    # the stepping line claims that leakage anyway)
    monkeypatch.setattr(detector_module, "LEAK_DB", math.inf)
    onsets = [e for e in _detect(sig, freqs, harmonic_removal=False,
                                 modulation_check=False).events if e.kind == "onset"]
    assert onsets and abs(onsets[0].t_s - 1.5) < 0.1 and onsets[0].heard == "line"


def test_the_analysis_imports_nothing_on_first_use():
    """A live node must not pay an import inside an analysis: scipy.optimize (~0.5 s) was
    imported at the first candidate ripple sideband, and the node's analysis of the chunk
    where chatter first appeared took 500 ms instead of ~20 (bench_node_chatter.py: the
    first chatter_detected 0.5 s late at 3487 rad/s).  In a fresh interpreter, a cut with
    a 0.3 % speed ripple at 40 Hz and chatter growing from 0.5 s is decided without any
    module imported after the detector's own."""
    code = textwrap.dedent("""
        import math, sys
        import numpy as np
        from chatter_monitor.detection.detector import DetectorSettings, detect_signal
        before = set(sys.modules)
        fs, speed, a, fr = 20000.0, 1442.0, 0.003, 40.0
        f = speed / (2 * math.pi)
        t = np.arange(int(1.5 * fs)) / fs
        phase = 2 * np.pi * f * t - a * f / fr * np.cos(2 * np.pi * fr * t)
        x = sum(10.0 / k * np.sin(k * phase + k) for k in range(1, 60) if k * f < 0.45 * fs)
        x = x + 0.01 * np.random.default_rng(1).standard_normal(t.size)
        x = x + np.where(t > 0.5, 1e-4 * np.exp(40 * (t - 0.5)), 0) * np.sin(2 * np.pi * 1403 * t)
        det = detect_signal(x, DetectorSettings(fs, 8), speed)
        print(det.first_onset() is not None)
        print(" ".join(sorted(set(sys.modules) - before)))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         cwd=ROOT)
    assert out.returncode == 0, out.stderr
    decided, imported = (out.stdout.splitlines() + ["", ""])[:2]
    assert decided == "True"
    assert imported == "", f"imported during the analysis: {imported[:300]}"


def test_decisions_do_not_depend_on_how_the_signal_is_cut_into_chunks(model):
    """A DAQ publishes chunks of its own size, and the live node must decide what the
    offline detector decides.  Analysis times are whole samples / fs: accumulated as
    floats they differed in the last bits between chunk sizes, a comparison with the
    depth step's time went the other way, and this benchmark case (1935 rad/s, 2x the
    limit, 20 dB) was decided 13 ms later with chunks of 512 or 256 samples than of 1024."""
    m, cfg, st, freqs, cache = model
    speed, lim, snr, factor = 1935.0, _limit(m, 1935.0), 20.0, 2.0
    cut = SyntheticCut(FS, 1.5, [(0.0, speed)],
                       [(0.0, 0.5 * lim), (0.5, 0.5 * lim), (0.5005, factor * lim)],
                       snr_db=snr, seed=int(speed) * 7 + int(snr) + int(10 * factor))
    sig = synthesise(cut, st, cfg.cutting, cache)
    assert sig.chatters
    runs = {chunk: detect_signal(sig.x, DetectorSettings(FS, 8), speed, freqs, chunk=chunk)
            for chunk in (1024, 512, 256, 300)}
    events = {chunk: [(e.kind, e.t_s, e.chatter_frequency_hz) for e in det.events]
              for chunk, det in runs.items()}
    assert events[1024] and events[1024][0][0] == "onset"
    assert all(ev == events[1024] for ev in events.values()), events
    assert len({det.analyses for det in runs.values()}) == 1
    # every decision time is on the sample grid
    assert all(abs(e.t_s * FS - round(e.t_s * FS)) < 1e-6 for e in runs[300].events)


def test_an_onset_is_reported_before_the_chunks_later_analyses(model):
    """A live node publishes a decision as soon as the analysis that made it returns
    (``add_chunk(on_event=...)``), not after the rest of the chunk: fed as one chunk of
    1.5 s, the onset's callback comes at the analysis that decided, with the chunk's
    later analyses still to run, and the decision is the one chunk by chunk gives."""
    speed, sig = _chatter_cut(model)
    by_chunks = detect_signal(sig.x, DetectorSettings(FS, 8), speed, model[3]).first_onset()
    assert by_chunks is not None
    det = ChatterDetector(DetectorSettings(FS, 8), model[3], keep_spectrum=False)
    det.set_speed(speed, 0.0)
    calls = []
    det.add_chunk(sig.x, t_end_s=sig.x.size / FS,
                  on_event=lambda: calls.append((det.analyses, list(det.events))))
    assert calls, det.state.reason
    analyses_then, events_then = calls[0]
    assert events_then[-1].kind == "onset" and len(events_then) == 1
    assert events_then[-1].t_s == pytest.approx(by_chunks.t_s, abs=0.5 / FS)
    assert analyses_then < det.analyses            # the later analyses ran after the call


def test_chatter_hidden_under_the_comb_for_a_moment_does_not_end_the_episode(model):
    """The benchmark's 1074 rad/s case at twice the limit, 10 dB: chatter grows 1.5 bins
    from harmonic 2, and whenever the fit of the harmonic takes part of it the short
    analysis's comb claims the line's bins -- the indicator fell from 39 to 3 dB for two
    to six analyses.  Those analyses cannot see the line, so they are no evidence that
    it ended: one episode from the onset on, not onset / cleared three times over."""
    m, cfg, st, freqs, cache = model
    speed = float(np.geomspace(800.0, 6283.0, 8)[1])         # 1074 rad/s
    lim, snr, factor = _limit(m, speed), 10.0, 2.0
    cut = SyntheticCut(FS, 1.5, [(0.0, speed)],
                       [(0.0, 0.5 * lim), (0.5, 0.5 * lim), (0.5005, factor * lim)],
                       snr_db=snr, seed=int(speed) * 7 + int(snr) + int(10 * factor))
    sig = synthesise(cut, st, cfg.cutting, cache)
    assert sig.chatters
    det = detect_signal(sig.x, DetectorSettings(FS, 8), sig.speed_readings, freqs,
                        speed_times_s=sig.speed_times_s)
    kinds = [e.kind for e in det.events]
    assert kinds and kinds[0] == "onset", det.events
    assert det.events[0].t_s - sig.onset_s < 0.3
    assert "cleared" not in kinds, [(e.kind, round(e.t_s - sig.onset_s, 3)) for e in det.events]
    assert det.state.chatter
