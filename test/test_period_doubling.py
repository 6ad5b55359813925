"""Period-doubling (flip) chatter of an even-toothed cutter, heard (issue 9).

A flip chatter's lines f_T / 2 + j f_T are, for an even number of teeth S, the spindle
harmonics k = (S/2)(2m + 1): inside the comb that the line indicator ignores.  The
detector watches those harmonics' power over the other harmonics' (``half_tooth_levels``;
constant through a depth step while the cut is stable) and decides on a rise of
``flip_rise_db``.  The cut: Example 4's tool, 8 teeth, down-milling 160-180 deg at
600 rad/s, where the semi-discretisation's first unstable depth is a flip lobe at
8.43 mm (test_semidiscretization.py checks it against the multi-frequency method and
the time-domain simulation; chatter at exactly f_T / 2 = 382 Hz).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from chatter_monitor.detection.detector import (PERIOD_DOUBLING, ChatterDetector, DetectorSettings,
                                                Detection, detect_signal, feed_signal)
from chatter_monitor.detection.spectrum import (harmonic_comb, half_tooth_levels, noise_floor,
                                                segment_psds)
from chatter_monitor.detection.synthetic import SyntheticCut, synthesise
from chatter_monitor.model import config
from chatter_monitor.stability.receptance import build_structure

CONFIG = Path(__file__).parents[1] / "config"
FS = 20000.0
SPEED = 600.0                       # rad/s; f_spin 95.5 Hz, f_T 764 Hz
FLIP_LIMIT = 8.43e-3                # m, sd at 600 rad/s (test_semidiscretization: 8.4 mm)


@pytest.fixture(scope="module")
def flip_model():
    cfg = config.load(CONFIG / "example4_lumped.yaml",
                      ["cutting.entry_angle_deg=160", "cutting.exit_angle_deg=180"])
    return cfg, build_structure(cfg), {}


def _cut(flip_model, depth_knots, duration=2.0, snr_db=20.0, seed=5, **kw):
    cfg, st, cache = flip_model
    cut = SyntheticCut(FS, duration, [(0.0, SPEED)], depth_knots, snr_db=snr_db, runout=0.1,
                       simulation_s=0.5, seed=seed, **kw)
    return synthesise(cut, st, cfg.cutting, cache)


def _detect(sig, **kw):
    return detect_signal(sig.x, DetectorSettings(FS, 8, **kw), sig.speed_readings,
                         speed_times_s=sig.speed_times_s)


def _rises(sig):
    """The default detector over ``sig`` and every half-tooth rise it published."""
    det = ChatterDetector(DetectorSettings(FS, 8), keep_spectrum=False)
    rises = []
    orig = det._analyse

    def watch(t):
        out = orig(t)
        if out.flip_rise_db is not None:
            rises.append(out.flip_rise_db)
        return out
    det._analyse = watch
    feed_signal(det, sig.x, sig.speed_readings, 1024, sig.speed_times_s)
    return det, rises


# ----------------------------------------------------------------- the measure
def test_half_tooth_levels_are_power_ratios_of_their_neighbours():
    """Pure harmonics of a 100 Hz spindle, 8 teeth: orders 4 and 12 are the half-tooth
    ones; each one's reference is its nearest measurable other harmonic on either side
    (3 and 8 for 4; 8 and 16 for 12): 10 log10(A_k^2 / (A_below^2 + A_above^2)) to
    within 0.1 dB, whatever the overall scale; a reference under the line level counts
    0 (no look), one outside the spectrum None."""
    f0 = 100.0
    seg = 4000                                   # 20 revolutions
    t = np.arange(int(1.5 * seg)) / FS
    amps = {3: 0.3, 4: 0.05, 8: 1.0, 12: 0.02, 16: 0.5}
    rng = np.random.default_rng(1)
    for scale in (1.0, 7.0):
        x = sum(scale * a * np.cos(2 * np.pi * k * f0 * t + k) for k, a in amps.items())
        x = x + 1e-5 * scale * rng.standard_normal(t.size)
        freqs, psds = segment_psds(x, FS, seg, 2)
        psd = psds.mean(axis=0)
        comb = harmonic_comb(freqs, psd, f0, f0, f_min_hz=20.0, f_max_hz=0.45 * FS)
        h = half_tooth_levels(psd, noise_floor(psd, ~comb.mask), comb, 8)
        assert h.orders.tolist() == [4, 12, 20, 28, 36, 44, 52, 60, 68, 76, 84]
        assert h.neighbours(4, 20.0) == (3, 8) and h.neighbours(12, 20.0) == (8, 16)
        got = [10 * np.log10(h.power[i] / h.reference(h.neighbours(k, 20.0)))
               for i, k in enumerate((4, 12))]
        want = [10 * math.log10(amps[4] ** 2 / (amps[3] ** 2 + amps[8] ** 2)),
                10 * math.log10(amps[12] ** 2 / (amps[8] ** 2 + amps[16] ** 2))]
        assert got == pytest.approx(want, abs=0.1)
        # the empty half-tooth harmonics hold only noise: far under the clamp
        assert np.all(h.power[2:] < 100 * h.noise[2:])
        # 20 holds only noise: its nearest measurable neighbours are 16 and none above
        assert h.neighbours(20, 20.0) == (16,)
        assert h.reference((3, 5), 10.0) == 0.0          # harmonic 5 is noise only
        assert h.reference((3, 400), 10.0) is None       # beyond the band
    assert half_tooth_levels(psd, noise_floor(psd, ~comb.mask), comb, 7) is None   # odd S


# ----------------------------------------------------------------- heard, and not imagined
def test_flip_chatter_is_heard_and_the_line_indicator_alone_misses_it(flip_model):
    sig = _cut(flip_model, [(0.0, 0.5 * FLIP_LIMIT), (0.5, 0.5 * FLIP_LIMIT),
                            (0.5005, 1.3 * FLIP_LIMIT)])
    assert sig.chatters and sig.onset_s == pytest.approx(0.5, abs=0.002)
    f_half = 8 * SPEED / (2 * math.pi) / 2
    assert sig.points[-1].frequency_hz == pytest.approx(f_half, abs=0.5)   # exactly f_T / 2
    det = _detect(sig)
    on = det.first_onset()
    assert on is not None and on.heard == PERIOD_DOUBLING
    assert sig.onset_s < on.t_s < sig.onset_s + 0.6          # bench_flip: 250-500 ms
    assert on.chatter_frequency_hz == pytest.approx(f_half, abs=2.0)
    assert det.state.chatter and det.state.kind == PERIOD_DOUBLING
    assert det.state.flip_rise_db > 20.0
    assert "period doubling: spindle harmonic 4 (382 Hz, half the tooth-passing" in det.state.reason
    # the line indicator alone never hears it (the lines are on spindle harmonics)
    assert _detect(sig, flip_rise_db=0.0).events == []


def test_stable_cut_with_hard_depth_steps_is_not_a_period_doubling(flip_model):
    """10 % <-> 90 % of the flip limit every 0.5 s (a 19 dB forced-level step): the
    half-tooth ratio does not move with the depth, so no decision and no rise near
    the threshold; the same at a steady half limit."""
    knots = []
    for j in range(12):
        d = (0.1 if j % 2 == 0 else 0.9) * FLIP_LIMIT
        knots += [(0.5 * j, d), (0.5 * j + 0.4995, d)]
    for depth in (knots, [(0.0, 0.5 * FLIP_LIMIT)]):
        sig = _cut(flip_model, depth, duration=6.0, snr_db=40.0, seed=11)
        assert not sig.chatters
        det, rises = _rises(sig)
        assert det.events == []
        assert len(rises) > 50 and max(rises) < 10.0 - 4.0      # bench_flip: at most 3.6 dB


def test_uneven_teeth_and_engagement_steps_are_not_a_period_doubling(flip_model):
    """Uneven teeth (each tooth's feed 5 % off at random) force every spindle harmonic,
    the half-tooth ones too, and the arc stepping 20 <-> 45 deg (entry 160 <-> 135)
    moves harmonic 4's share of all the others by about 8 dB (the one-tooth pulse's
    spectrum changes shape) -- over the 10 dB threshold with the old all-harmonics
    reference after a dip, and measured here on the signal -- but its power over its
    nearest measurable neighbours' by about 1 dB: no decision, rises well under the
    threshold."""
    cfg, st, cache = flip_model
    offsets = tuple(0.05 * np.random.default_rng(51).standard_normal(8))
    knots = []
    for j in range(8):
        a = 160.0 if j % 2 == 0 else 135.0
        knots += [(0.5 * j, a, 180.0), (0.5 * j + 0.4995, a, 180.0)]
    sig = _cut(flip_model, [(0.0, 0.5 * FLIP_LIMIT)], duration=4.0, snr_db=40.0, seed=78,
               tooth_offsets=offsets, engagement_knots=tuple(knots))
    assert not sig.chatters
    # the two references on 8-revolution pieces inside either engagement
    seg = int(round(8 * FS * 2 * math.pi / SPEED))
    shares, locals_ = [], []
    for t0 in (0.2, 0.7):                            # 160-180 deg, then 135-180 deg
        x = sig.x[int(t0 * FS):int(t0 * FS) + seg]
        freqs, psds = segment_psds(x, FS, seg, 1)
        comb = harmonic_comb(freqs, psds[0], SPEED / (2 * math.pi), SPEED / (2 * math.pi),
                             f_min_hz=47.0, f_max_hz=0.45 * FS)
        floor = noise_floor(psds[0], ~comb.mask)
        if not np.isfinite(floor).all():             # no free bin: the floor from a longer piece
            f2, p2 = segment_psds(sig.x[int(t0 * FS):int(t0 * FS) + 3 * seg], FS, 3 * seg, 1)
            c2 = harmonic_comb(f2, p2[0], SPEED / (2 * math.pi), SPEED / (2 * math.pi),
                               f_min_hz=47.0, f_max_hz=0.45 * FS)
            floor = np.interp(freqs, f2, noise_floor(p2[0], ~c2.mask))
        h = half_tooth_levels(psds[0], floor, comb, 8)
        shares.append(10 * math.log10(h.power[0] / h.other_power.sum()))
        locals_.append(10 * math.log10(h.power[0] / h.reference(h.neighbours(4, 20.0))))
    assert shares[1] - shares[0] > 6.0
    assert abs(locals_[1] - locals_[0]) < 2.0
    det, rises = _rises(sig)
    assert det.events == []
    assert len(rises) > 40 and max(rises) < 10.0 - 4.0      # bench_flip --tooth-runout: <= 3.3 dB


def test_a_line_grown_out_of_the_noise_is_measured_from_the_clamp():
    """A half-tooth harmonic below the noise clamp that then grows: its rise counts from
    the clamp (not from where it was first measurable), so a fast growth that jumps past
    the clamp between two looks is still decided -- and a depth step that lifts it and
    the reference together is not."""
    f0, fs = 100.0, FS
    n = int(4.0 * fs)
    t = np.arange(n) / fs
    rng = np.random.default_rng(3)
    theta = 2 * np.pi * f0 * t
    base = np.cos(8 * theta) + 0.5 * np.cos(16 * theta) + 0.3 * np.cos(3 * theta)
    noise = 1e-3 * rng.standard_normal(n)
    # a line at 4 f0 switched on at 2.03 s (between two looks), ~16 dB over the clamp (the
    # noise in its lobe + 20 dB): the look ending 10 ms later sees too little of it, the
    # next one nearly all -- measured from where it was first seen it has not risen
    on = np.clip((t - 2.03) / 1e-3, 0.0, 1.0)
    x = base + noise + 8.4e-3 * on * np.cos(4 * theta + 0.3)
    det = detect_signal(x, DetectorSettings(fs, 8), 2 * np.pi * f0)
    on = det.first_onset()
    assert on is not None and on.heard == PERIOD_DOUBLING and 2.03 < on.t_s < 2.2
    assert on.chatter_frequency_hz == pytest.approx(400.0, abs=2.0)
    # a 20 dB step in everything at 2 s, the half-tooth harmonic from under the clamp to
    # over it (as a strong runout harmonic does when the cut deepens): not chatter
    runout = 1e-3 * np.cos(4 * theta + 0.3)            # 30 dB under the tooth line
    gain = np.where(t > 2.0, 10.0, 1.0)
    y = gain * (base + runout) + noise
    det = detect_signal(y, DetectorSettings(fs, 8), 2 * np.pi * f0)
    assert det.events == [], [(e.kind, e.t_s, e.heard) for e in det.events]


def test_odd_teeth_and_the_switch_leave_the_watch_off():
    """Noise and a few forced harmonics of a 600 rad/s spindle (3, 5, 8, 16: references
    for the half-tooth harmonic 4): watched with 8 teeth, not with 7 nor with the switch
    off; with noise alone there is no reference harmonic, so nothing is measured."""
    t = np.arange(int(FS)) / FS
    f0 = 600.0 / (2 * math.pi)
    noise = np.random.default_rng(0).standard_normal(t.size)
    x = noise + sum(np.cos(2 * np.pi * k * f0 * t + k) for k in (3, 5, 8, 16))
    for settings in (DetectorSettings(FS, 7), DetectorSettings(FS, 8, flip_rise_db=0.0)):
        det = detect_signal(x, settings, 600.0)
        assert det.state.flip_rise_db is None
    det = detect_signal(x, DetectorSettings(FS, 8), 600.0)
    assert det.state.flip_rise_db is not None and det.state.flip_rise_db < 0.0
    assert detect_signal(noise, DetectorSettings(FS, 8), 600.0).state.flip_rise_db is None
    with pytest.raises(Exception, match="flip_release_db: must not exceed flip_rise_db"):
        DetectorSettings(FS, 8, flip_rise_db=4.0, flip_release_db=5.0)
    with pytest.raises(Exception, match=r"flip_rise_db: must be a number in \[0, 60\], got -1"):
        DetectorSettings(FS, 8, flip_rise_db=-1.0)


def test_the_warning_says_period_doubling(flip_model):
    """What the machinist reads: the fused warning names a period doubling at 382 Hz,
    and the measured frequency is what the speed advice works from."""
    from chatter_monitor.monitor.evaluator import Evaluator
    from chatter_monitor.monitor.fusion import Fusion
    from chatter_monitor.stability.lobes import compute_map
    cfg, _, _ = flip_model
    over = ["cutting.entry_angle_deg=160", "cutting.exit_angle_deg=180",
            "map.speed_min_rad_s=560", "map.speed_max_rad_s=960", "map.speed_points=21",
            "map.depth_max_m=0.05"]
    smap = compute_map(config.load(CONFIG / "example4_lumped.yaml", over))
    fusion = Fusion(Evaluator(smap), teeth=8)
    model = fusion.evaluator.evaluate(SPEED, 1.3 * FLIP_LIMIT)
    det = Detection(t_s=1.0, status="chatter", chatter=True, indicator_db=2.0, threshold_db=15.0,
                    release_db=10.0, chatter_frequency_hz=382.0, onset_s=0.9,
                    spindle_speed_rad_s=SPEED, flip_rise_db=31.0, kind=PERIOD_DOUBLING)
    st = fusion.fuse(model, det, 1.0)
    assert st.evaluation.verdict == "chatter_detected"
    msg = st.evaluation.message
    assert msg.startswith("chatter measured: a period doubling at 382 Hz (an odd multiple of half "
                          "the tooth-passing frequency, on a spindle harmonic), 31 dB over the "
                          "level the stable cut gives there;"), msg
    assert replace(det, kind="line").kind == "line"


def test_detect_cli_names_the_period_doubling(flip_model, tmp_path):
    """``chatter-monitor detect`` on the flip cut (a WAV, speed in rad/s like every
    command): chatter, heard as a period doubling at f_T / 2, in the JSON and the text."""
    import json
    import subprocess
    import sys

    from chatter_monitor.detection.signalfile import write_wav
    sig = _cut(flip_model, [(0.0, 0.5 * FLIP_LIMIT), (0.5, 0.5 * FLIP_LIMIT),
                            (0.5005, 1.6 * FLIP_LIMIT)], seed=7)
    wav = write_wav(tmp_path / "flip.wav", sig.x, FS)
    argv = [sys.executable, "-m", "chatter_monitor.cli", "detect", str(wav), "--sample-rate-hz",
            "20000", "--speed", str(SPEED), "--teeth", "8"]
    r = subprocess.run(argv + ["--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["chatter"] is True and out["heard"] == "period_doubling"
    assert out["chatter_frequency_hz"] == pytest.approx(382.0, abs=2.0)
    assert sig.onset_s < out["onset_s"] < sig.onset_s + 0.6
    assert out["half_tooth_rise_db"] > 20.0
    r = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "at 382 Hz: a period doubling on a spindle harmonic" in r.stdout, r.stdout
