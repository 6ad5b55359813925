"""Fusion of measured chatter with the model (monitor/fusion.py), observed boundary
points (monitor/observed.py) and the ``chatter-monitor detect`` command."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from chatter_monitor.detection.detector import CHATTER, CLEAN, WAITING, Detection
from chatter_monitor.detection.signalfile import write_wav
from chatter_monitor.monitor.evaluation import (CHATTER as MODEL_CHATTER, CHATTER_DETECTED, ERROR,
                                                MISMATCH_NOT_MEASURED, MISMATCH_UNPREDICTED, STABLE)
from chatter_monitor.monitor.evaluator import Evaluator
from chatter_monitor.monitor.fusion import Fusion
from chatter_monitor.monitor.observed import ObservedPoint, append_point, default_path, read_points

sys.path.insert(0, str(Path(__file__).parent))
from synthetic_maps import MM, make_map  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _det(status, indicator=30.0, f=1234.0, speed=700.0):
    chatter = status == CHATTER
    return Detection(t_s=1.0, status=status, chatter=chatter, indicator_db=indicator,
                     threshold_db=15.0, release_db=10.0,
                     chatter_frequency_hz=f if chatter else None, onset_s=1.0 if chatter else None,
                     spindle_speed_rad_s=speed)


@pytest.fixture
def fusion():
    ev = Evaluator(make_map())
    return Fusion(ev, teeth=4, mismatch_time_s=2.0), ev


def test_measured_chatter_where_map_stable(fusion):
    fu, ev = fusion
    model = ev.evaluate(700.0, 0.5 * MM)
    assert model.verdict == STABLE
    st = fu.fuse(model, _det(CHATTER, f=1234.0), now_s=0.0)
    assert st.evaluation.verdict == CHATTER_DETECTED and st.evaluation.level == ERROR
    assert st.mismatch == MISMATCH_UNPREDICTED and st.model_mismatch
    msg = st.evaluation.message
    assert "1234 Hz" in msg and "stable" in msg and msg.count(";") >= 2
    # the recommendation puts a tooth-passing harmonic on 1234 Hz and is stable at
    # 0.5 mm on the map (every grid speed is, below 1 mm; threshold band excluded)
    rec = st.evaluation.recommended_spindle_speed_rad_s
    assert st.recommended_by == "chatter_frequency"
    j = 2 * math.pi * 1234.0 / (4 * rec)
    assert j == pytest.approx(round(j), abs=1e-9)
    # nearest such speed to 700 rad/s: j = 3 gives 646, j = 2 gives 969
    cands = [2 * math.pi * 1234.0 / (4 * k) for k in range(1, 20)]
    allowed = [c for c in cands if 100 <= c <= (0.9 - 0.02) * 1800]
    assert rec == pytest.approx(min(allowed, key=lambda c: abs(c - 700.0)))
    assert model.verdict == STABLE                    # the model's own is kept beside
    assert st.model.verdict == STABLE


def test_chatter_held_while_the_detector_waits(fusion):
    """After a gap or a forced-level step during chatter the detector holds the decision
    with no fresh indicator (``indicator_db`` None): the warning still says what was
    measured and why it is held, never fails on the missing number."""
    fu, ev = fusion
    model = ev.evaluate(700.0, 0.5 * MM)
    held = Detection(t_s=2.0, status=WAITING, chatter=True, indicator_db=None, threshold_db=15.0,
                     release_db=10.0, chatter_frequency_hz=1234.0, onset_s=1.0,
                     spindle_speed_rad_s=700.0,
                     reason="forced vibration stepped (3.1 dB inside the window)")
    st = fu.fuse(model, held, now_s=0.0)
    assert st.evaluation.verdict == CHATTER_DETECTED and st.evaluation.level == ERROR
    msg = st.evaluation.message
    assert "1234 Hz" in msg and "held: forced vibration stepped" in msg and "None" not in msg


def test_recommendation_respects_map_bands(fusion):
    """At 2 mm only the pocket 1000-1200 rad/s is stable (with the margin): a harmonic speed in it wins;
    with a chatter frequency whose harmonic speeds all miss it, the map's pocket."""
    fu, ev = fusion
    model = ev.evaluate(700.0, 2.0 * MM)
    assert model.verdict == MODEL_CHATTER
    f_in = 4 * 1100.0 / (2 * math.pi) * 1      # j = 1 at exactly 1100 rad/s
    st = fu.fuse(model, _det(CHATTER, f=f_in), now_s=0.0)
    assert st.evaluation.recommended_spindle_speed_rad_s == pytest.approx(1100.0)
    assert st.recommended_by == "chatter_frequency" and st.mismatch is None
    f_out = 4 * 1300.0 / (2 * math.pi)         # harmonic speeds 1300, 650, 433...: none in the pocket
    st = fu.fuse(model, _det(CHATTER, f=f_out), now_s=0.0)
    assert st.recommended_by == "map"
    assert 1000.0 <= st.evaluation.recommended_spindle_speed_rad_s <= 1200.0


def test_clean_signal_inside_lobe_for_long_enough(fusion):
    fu, ev = fusion
    model = ev.evaluate(700.0, 2.0 * MM)       # deep inside the lobe from 1 mm
    assert model.verdict == MODEL_CHATTER and model.depth_margin <= -0.1
    assert fu.fuse(model, _det(CLEAN, indicator=3.0), now_s=10.0).mismatch is None
    assert fu.fuse(model, _det(WAITING, indicator=None), now_s=11.0).mismatch is None
    st = fu.fuse(model, _det(CLEAN, indicator=3.0), now_s=12.0)
    assert st.mismatch == MISMATCH_NOT_MEASURED
    assert st.evaluation.verdict == MODEL_CHATTER and "model mismatch" in st.evaluation.message
    # shallow in the lobe: no mismatch however long
    shallow = ev.evaluate(700.0, 1.05 * MM)
    fu2 = Fusion(ev, teeth=4, mismatch_time_s=2.0)
    for t in range(10):
        assert fu2.fuse(shallow, _det(CLEAN, indicator=3.0), now_s=float(t)).mismatch is None
    # a chatter decision in between restarts the clock
    fu3 = Fusion(ev, teeth=4, mismatch_time_s=2.0)
    fu3.fuse(model, _det(CLEAN), now_s=0.0)
    fu3.fuse(model, _det(CHATTER), now_s=1.5)
    assert fu3.fuse(model, _det(CLEAN), now_s=2.5).mismatch is None


def test_no_signal_is_the_model(fusion):
    fu, ev = fusion
    model = ev.evaluate(700.0, 0.5 * MM)
    st = fu.fuse(model, None, now_s=0.0)
    assert st.evaluation is model and st.mismatch is None


def test_observed_points_file(tmp_path):
    assert default_path(tmp_path / "stability_map.json.gz") == tmp_path / "stability_map.observed.csv"
    assert default_path(tmp_path / "m.json") == tmp_path / "m.observed.csv"
    p = default_path(tmp_path / "m.json")
    append_point(p, ObservedPoint(1_736_150_400_000_000_000, 1393.0, 6.2e-5, 374.5, 30.1,
                                  "stable", 4.7e-5, True))
    append_point(p, ObservedPoint(1_736_150_401_000_000_000, 2000.0, None, None, None,
                                  "chatter", None, False))
    rows = read_points(p)
    assert len(rows) == 2
    assert rows[0]["utc"].startswith("2025-01-06T08:00:00.000")
    assert float(rows[0]["spindle_speed_rad_s"]) == 1393.0
    assert float(rows[0]["chatter_frequency_hz"]) == 374.5
    assert rows[0]["model_mismatch"] == "true" and rows[1]["depth_of_cut_m"] == ""


# ----------------------------------------------------------------- the detect command
def _cli(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "chatter_monitor.cli", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def _tone_signal(fs=20000.0, duration=1.0, onset=0.5, speed=3000.0, seed=0):
    """Strong spindle harmonics (forced, every k f_spin) + noise; a line at 1234.5 Hz
    from ``onset`` (None: never)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(duration * fs)) / fs
    f_spin = speed / (2 * math.pi)
    x = sum(30.0 / k * np.sin(2 * np.pi * k * f_spin * t + k) for k in range(1, 20)
            if k * f_spin < 0.45 * fs)
    x = x + rng.standard_normal(t.size)
    if onset is not None:
        x = x + 3.0 * (t >= onset) * np.sin(2 * np.pi * 1234.5 * t)
    return x


def test_detect_cli_wav_and_csv(tmp_path):
    x = _tone_signal()
    wav = write_wav(tmp_path / "cut.wav", x, 20000.0)
    csv = tmp_path / "cut.csv"
    csv.write_text("acceleration\n" + "\n".join(f"{v:.6g}" for v in x) + "\n")
    for path in (wav, csv):
        r = _cli("detect", str(path), "--sample-rate-hz", "20000", "--speed", "3000",
                 "--teeth", "4", "--json")
        assert r.returncode == 0, r.stderr
        out = json.loads(r.stdout)
        assert {"chatter", "onset_s", "chatter_frequency_hz", "indicator", "threshold"} <= set(out)
        assert out["chatter"] is True
        assert 0.5 < out["onset_s"] < 0.5 + out["needed_s"] + 0.1
        assert out["chatter_frequency_hz"] == pytest.approx(1234.5, abs=5.0)
        assert out["indicator"] > out["threshold"] == 15.0
    clean = write_wav(tmp_path / "clean.wav", _tone_signal(onset=None), 20000.0)
    r = _cli("detect", str(clean), "--sample-rate-hz", "20000", "--speed", "3000", "--teeth", "4",
             "--json")
    out = json.loads(r.stdout)
    assert out["chatter"] is False and out["onset_s"] is None and out["chatter_frequency_hz"] is None
    assert out["indicator"] < out["threshold"]
    r = _cli("detect", str(clean), "--sample-rate-hz", "20000", "--speed", "3000", "--teeth", "4")
    assert r.returncode == 0 and r.stdout.startswith("no chatter")


def test_detect_cli_reads_the_speed_in_rpm_when_told(tmp_path):
    """--speed-unit rpm: the same decision as the speed in rad/s (3000 rad/s = 28647.9 rpm)."""
    wav = write_wav(tmp_path / "cut.wav", _tone_signal(), 20000.0)
    outs = []
    for speed in (["--speed", "3000"], ["--speed", "28647.89", "--speed-unit", "rpm"]):
        r = _cli("detect", str(wav), "--sample-rate-hz", "20000", "--teeth", "4", "--json", *speed)
        assert r.returncode == 0, r.stderr
        outs.append(json.loads(r.stdout))
    assert outs[1]["speed_rad_s"] == pytest.approx(3000.0, rel=1e-6)
    assert outs[0]["chatter"] and outs[0]["onset_s"] == outs[1]["onset_s"]
    assert outs[0]["chatter_frequency_hz"] == pytest.approx(outs[1]["chatter_frequency_hz"], rel=1e-6)


def test_detect_cli_text_says_why_the_final_indicator_is_missing(tmp_path):
    """Chatter, then the forced lines step up 4x in the last 40 ms: the last analysis
    waits for steady cutting (no indicator), and the text line says so instead of
    ending in a dangling separator."""
    x = _tone_signal()
    forced = x - _tone_signal(onset=None)            # the chatter tone alone
    base = _tone_signal(onset=None)
    tail = int(0.04 * 20000)
    base[-tail:] *= 4.0
    wav = write_wav(tmp_path / "step.wav", base + forced, 20000.0)
    r = _cli("detect", str(wav), "--sample-rate-hz", "20000", "--speed", "3000", "--teeth", "4")
    assert r.returncode == 0, r.stderr
    first = r.stdout.splitlines()[0]
    assert first.startswith("CHATTER from")
    assert "final: forced vibration stepped" in first and not first.rstrip().endswith(";")


@pytest.mark.parametrize("args, key", [
    (["missing.wav"], "SIGNAL"),
    (["WAV", "--sample-rate-hz", "44100"], "--sample-rate-hz"),
    (["TWO"], "one column"),
    (["WAV", "--speed", "-3"], "--speed"),
    (["WAV", "--threshold-db", "0.5"], "--threshold-db"),
    (["WAV", "--speed", "28648"], "the speed looks typed in rpm: add --speed-unit rpm"),
    (["WAV", "--speed-unit", "rpm"], "the speed looks typed in rad/s: drop --speed-unit rpm"),
    (["WAV", "--speed", "0", "--speed-unit", "rpm"], "--speed: must be a positive number of rpm"),
    (["WAV", "--speed", "1e50"], "above half the sample rate (10000 Hz)"),
    (["WAV", "--speed", "1e-4"], "is a spindle at rest"),
    (["NANWAV"], "sample 51 is not a finite number (nan; 79 such samples)"),
    (["FLAT"], "every sample is 0: a dead, disconnected or muted sensor?"),
    (["PCM64"], "64-bit PCM is not read"),
    (["DIR"], "not a regular file"),
])
def test_detect_cli_errors(tmp_path, args, key):
    from scipy.io import wavfile
    x = _tone_signal(duration=0.2, onset=None)
    wav = write_wav(tmp_path / "s.wav", x, 20000.0)
    two = tmp_path / "two.csv"
    two.write_text("1,2\n3,4\n")
    files = {"WAV": wav, "TWO": two, "DIR": tmp_path}
    y = x.astype(np.float32)
    y[50::50] = np.nan                                  # a float WAV with holes
    wavfile.write(tmp_path / "nan.wav", 20000, y)
    files["NANWAV"] = tmp_path / "nan.wav"
    wavfile.write(tmp_path / "flat.wav", 20000, np.zeros(4000, np.int16))
    files["FLAT"] = tmp_path / "flat.wav"
    # a 64-bit PCM header (fmt 1, 8 bytes a sample) over 32-bit data
    raw = bytearray(wav.read_bytes())
    raw[32:36] = (8).to_bytes(2, "little") + (64).to_bytes(2, "little")      # block align, bits
    raw[28:32] = (20000 * 8).to_bytes(4, "little")                          # byte rate
    (tmp_path / "pcm64.wav").write_bytes(bytes(raw))
    files["PCM64"] = tmp_path / "pcm64.wav"
    argv = [str(files[a]) if a in files else a for a in args]
    base = {"--sample-rate-hz": "20000", "--speed": "3000", "--teeth": "4"}
    for k, v in base.items():
        if k not in argv:
            argv += [k, v]
    r = _cli("detect", *argv)
    assert r.returncode == 2
    assert key in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
