"""Removing the spindle harmonics before listening (chatter_monitor.detection.harmonics)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from chatter_monitor.detection.detector import DetectorSettings, detect_signal
from chatter_monitor.detection.harmonics import (remove_harmonics, residual_spectrum,
                                                 spindle_frequency_hz)
from chatter_monitor.detection.listening import ChatterFrequencies
from chatter_monitor.detection.spectrum import (harmonic_comb, noise_floor, segment_length,
                                                segment_psds, window_samples)
from chatter_monitor.detection.synthetic import SyntheticCut, synthesise
from chatter_monitor.model.config import reconstruct
from chatter_monitor.stability.receptance import build_structure
from chatter_monitor.stability.stability_map import StabilityMap

FS = 20000.0
F_SPIN = 250.0
SEG = segment_length(FS, F_SPIN, 16)          # 16 revolutions: 1280 samples, 15.6 Hz bins


def _harmonics(n, f_spin=F_SPIN, extra=(), seed=3):
    """Harmonics 1..39 of f_spin (every 8th, tooth passing: amplitude 1; k = 8m +- 1,
    runout: 0.05; the others absent), ``extra`` lines (Hz, amplitude), white noise 1e-4."""
    t = np.arange(n) / FS
    rng = np.random.default_rng(seed)
    x = sum((1.0 if k % 8 == 0 else 0.05) * np.cos(2 * np.pi * k * f_spin * t + 0.7 * k)
            for k in range(1, 40) if k % 8 in (0, 1, 7))
    x = x + sum(a * np.cos(2 * np.pi * f * t + 0.3) for f, a in extra)
    return x + 1e-4 * rng.standard_normal(n)


def test_the_spindle_frequency_is_refined_from_the_strongest_harmonics():
    """From a reading 1e-4 off (the speed topic's noise), the segment's own harmonics give
    the spindle frequency to better than 1e-6 -- what removing the 40th harmonic of a
    16-revolution segment needs; a strong line 1.9 bins beside an absent harmonic (chatter)
    does not pull it, and the search stays inside the reading's tolerance."""
    x = _harmonics(SEG)
    x = x - x.mean()
    f = spindle_frequency_hz(x, FS, F_SPIN * (1 + 1e-4), 2e-3, 39)
    assert abs(f / F_SPIN - 1) < 1e-6, f / F_SPIN - 1
    df = FS / SEG
    chat = _harmonics(SEG, extra=[(6 * F_SPIN + 1.9 * df, 3.0)])
    chat = chat - chat.mean()
    f = spindle_frequency_hz(chat, FS, F_SPIN * (1 + 1e-4), 2e-3, 39)
    assert abs(f / F_SPIN - 1) < 1e-6, f / F_SPIN - 1
    # a reading further off than its tolerance is not followed out of it (no harmonic
    # is where it says: the reading stands)
    f = spindle_frequency_hz(x, FS, F_SPIN * (1 + 5e-3), 1e-3, 39)
    assert f == F_SPIN * (1 + 5e-3)


def test_the_spindle_frequency_does_not_hang_on_the_last_bits_of_the_signal():
    """Under a 0.3 % speed ripple at 40 Hz (1112 rad/s, 903-sample segments, as in the
    ringing-step cases) the strongest harmonics' estimates disagree, and of four the two
    middle ones lie at the same distance from their median: the estimate must not depend
    on which of them the rounding of that distance makes the nearer.  A perturbation of
    1e-13 of each sample (what a CPU's AVX2 and AVX-512 arithmetic differ by) moved it by
    up to 3.6e-5 in 134 of 717 tries (up to the whole 2e-3 tolerance in the detector), and
    moves it by rounding only."""
    f0 = 1111.7530107760967 / (2 * math.pi)
    n_seg = 903
    t = np.arange(24000) / FS
    phi = 2 * np.pi * f0 * (t - 0.003 / (2 * np.pi * 40.0) * np.cos(2 * np.pi * 40.0 * t))
    rng = np.random.default_rng(1)
    x = sum((1.0 if k % 8 == 0 else 0.1) * np.cos(k * phi + 0.7 * k)
            for k in range(1, 50) if k % 8 in (0, 1, 7))
    x = x + 1e-3 * rng.standard_normal(t.size)
    moved = []
    for s0 in range(0, t.size - n_seg, 97):
        seg = x[s0:s0 + n_seg] - x[s0:s0 + n_seg].mean()
        ref = spindle_frequency_hz(seg, FS, f0, 2e-3, 22)
        assert abs(ref / f0 - 1) <= 2e-3
        for _ in range(3):
            nudged = seg * (1 + 1e-13 * rng.standard_normal(n_seg))
            moved.append(abs(spindle_frequency_hz(nudged, FS, f0, 2e-3, 22) / ref - 1))
    assert len(moved) > 700 and max(moved) < 1e-12, (max(moved), sum(m > 1e-12 for m in moved))


def test_phasors_are_the_exponentials():
    """phasors(omega, n) (two short tables and a product) against np.exp(-1j omega m): the
    same shape, within a few units in the last place of the phase omega m (which bounds
    the direct exponential's own error), for lengths 0-5580 and frequencies 0 to Nyquist."""
    from chatter_monitor.detection.harmonics import phasors
    om = np.array([0.0, 1e-3, 0.0721, 0.5, 2.9, math.pi])
    for n in (0, 1, 2, 3, 16, 17, 1395, 5580):
        direct = np.exp(-1j * np.outer(om, np.arange(n)))
        ours = phasors(om, n)
        assert ours.shape == direct.shape == (om.size, n)
        bound = 8 * np.finfo(float).eps * (1.0 + np.outer(om, np.arange(n)))
        assert np.all(np.abs(ours - direct) <= bound), n
    assert phasors(0.25, 4).shape == (1, 4)


def test_removing_the_harmonics_is_their_least_squares_fit():
    """remove_harmonics (closed-form normal equations, a Levinson solve) against the explicit
    least-squares solution with a cos/sin basis and a constant (numpy.linalg.lstsq): the same
    residual and amplitudes, on a segment that is not a whole number of revolutions (15.7)."""
    n = int(15.7 * FS / F_SPIN)
    x = _harmonics(n)
    x = x - x.mean()
    r, amps = remove_harmonics(x, FS, F_SPIN, 39)
    t = np.arange(n) / FS
    ks = np.arange(1, 40)
    basis = np.hstack([np.cos(2 * np.pi * np.outer(t, ks) * F_SPIN),
                       np.sin(2 * np.pi * np.outer(t, ks) * F_SPIN), np.ones((n, 1))])
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    exact = x - basis @ coef
    assert np.std(exact) == pytest.approx(1e-4, rel=0.1)            # the noise is left
    assert np.std(r - exact) < 1e-3 * np.std(exact), np.std(r - exact) / np.std(exact)
    fitted = coef[:39] - 1j * coef[39:78]                             # a_k, x ~ Re(a_k e^(i w t))
    assert np.allclose(amps, fitted, rtol=0, atol=1e-9)


def test_a_line_beside_an_absent_harmonic_stands_clear_once_the_harmonics_are_gone():
    """A line 1.9 bins from the absent harmonic 6 (1500 Hz), 40 dB over the floor: the
    comb of the masked spectrum claims it with the harmonic (its Kaiser main lobe is
    3.3 bins wide); the residual spectrum keeps it at its power (within 1 dB) and free,
    and takes the tooth-passing lines (80 dB over the floor) down to the noise."""
    df = FS / SEG
    f_line = 6 * F_SPIN + 1.9 * df
    n = window_samples(SEG, 2)
    x = _harmonics(n, extra=[(f_line, 0.01)])
    freqs, psds = segment_psds(x, FS, SEG, 2)
    psd = psds.mean(axis=0)
    comb = harmonic_comb(freqs, psd, F_SPIN * (1 - 2e-3), F_SPIN * (1 + 2e-3), f_min_hz=20.0,
                         f_max_hz=0.45 * FS)
    i = int(round(f_line / df))
    assert comb.mask[i]                                      # masked with the harmonic
    res = residual_spectrum(x, FS, SEG, 2, F_SPIN * (1 + 1e-4), 2.2e-3, 20.0, 0.45 * FS)
    assert not res.mask[i]
    assert 10 * np.log10(res.psd[i] / psd[i]) == pytest.approx(0.0, abs=1.0)
    floor = noise_floor(psd, ~comb.mask)
    assert 10 * np.log10(psd[i] / floor[i]) > 40
    for k in (8, 16, 24, 32):
        j = int(round(k * F_SPIN / df))
        assert 10 * np.log10(psd[j] / floor[j]) > 75
        # (what stays is the line's own share of the fit: its rectangular leakage, 1e-4 of
        # its amplitude 30 bins away, written back at the harmonic -- 15 dB over the floor)
        assert 10 * np.log10(res.psd[j - 1:j + 2].max() / res.floor[j]) < 20, k
        assert res.mask[j]                        # (its own bin stays claimed)


@pytest.fixture(scope="module")
def model():
    m = StabilityMap.load(Path(__file__).resolve().parents[1] / "bags" / "stability_map.json.gz")
    cfg = reconstruct(m.config)
    return m, cfg, build_structure(cfg), ChatterFrequencies(m)


def test_chatter_beside_a_harmonic_is_heard_in_the_short_window(model):
    """1441.6 rad/s, a depth step to 3x the map's limit: the chatter (1403 Hz) lies 1.8
    short-window bins from harmonic 6.  With the fine analysis off, the masked spectrum
    never hears it (its comb claims the line with the harmonic); the residual spectrum
    hears it a segment and a minimum duration after the step (the latency table: 335 ms
    with the fine analysis before, 126 ms since)."""
    m, cfg, st, freqs = model
    speed = 1441.5508054453035
    lim = float(m.intervals_at(speed)[:, 0].min())
    cut = SyntheticCut(FS, 1.2, [(0.0, speed)],
                       [(0.0, 0.5 * lim), (0.5, 0.5 * lim), (0.5005, 3 * lim)],
                       snr_db=20.0, seed=int(speed) * 7 + 20 + 30)
    sig = synthesise(cut, st, cfg.cutting, {})
    assert sig.chatters
    f_spin = speed / (2 * math.pi)
    f_c = sig.points[-1].frequency_hz
    assert abs(f_c - 6 * f_spin) < 2 * f_spin / 16

    def onset(harmonic_removal=True):
        det = detect_signal(sig.x, DetectorSettings(FS, 8, long_factor=0,
                                                    harmonic_removal=harmonic_removal),
                            sig.speed_readings, freqs, speed_times_s=sig.speed_times_s)
        return det.first_onset()
    heard = onset()
    assert heard is not None and 0.0 < heard.t_s - sig.onset_s < 0.15, heard
    assert heard.chatter_frequency_hz == pytest.approx(f_c, abs=15.0)
    assert onset(harmonic_removal=False) is None


def test_an_arc_ramp_is_not_chatter_with_the_harmonics_removed(model):
    """800 rad/s, a stable cut at half the map's limit whose arc's far edge ramps from the
    configuration's to half of it over 1 s and holds (the engagement benchmark's ramp
    piece, 5 % uneven teeth): the high harmonics' phases turn with k x the exit angle, a
    frequency shift of k x 0.125 Hz (0.8 bin at harmonic 52) that no fit at k f takes.
    Inside a 16-revolution segment the masked comb covers it; the fine analysis's 4x
    longer segments see the arc move by 22 deg, and listening there with the harmonics
    removed was decided as chatter at 0.91 s (6118 Hz, 48 dB, beside harmonic 48) -- the
    fine analysis listens in the masked spectrum."""
    m, cfg, st, freqs = model
    c = cfg.cutting
    a0, b0 = float(c.entry_angle_deg), float(c.exit_angle_deg)
    speed = 800.0
    lim = float(m.intervals_at(speed)[:, 0].min())
    knots = ((0.0, a0, b0), (1.0, a0, a0 + 0.5 * (b0 - a0)), (2.0, a0, a0 + 0.5 * (b0 - a0)))
    offsets = tuple(0.05 * np.random.default_rng(5003).standard_normal(c.teeth))
    cut = SyntheticCut(FS, 1.6, [(0.0, speed)], [(0.0, 0.5 * lim)], snr_db=40.0, runout=0.1,
                       seed=5003, tooth_offsets=offsets, engagement_knots=knots)
    sig = synthesise(cut, st, c, {})
    assert not sig.chatters
    det = detect_signal(sig.x, DetectorSettings(FS, c.teeth, harmonic_removal=True),
                        sig.speed_readings, freqs, speed_times_s=sig.speed_times_s)
    assert det.first_onset() is None, det.first_onset()
