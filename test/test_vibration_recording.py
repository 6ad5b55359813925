"""Rerun logging of the vibration analysis (recording/rerun_vibration.py): the spectrum
with tooth-passing and predicted-chatter markers and the indicator with its threshold
under ``vibration/...``, read back from a saved .rrd; the blueprint panel."""

from __future__ import annotations

import re
from collections import defaultdict

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from chatter_monitor.detection.detector import ChatterDetector, DetectorSettings  # noqa: E402
from chatter_monitor.recording.rerun_log import RerunRecorder  # noqa: E402
from chatter_monitor.recording.rerun_vibration import VibrationRerun  # noqa: E402

T0 = 1_750_000_000_000_000_000


def _rows(path):
    rows = defaultdict(int)
    for line in RrdReader(path).stream().collect().summary().splitlines():
        m = re.match(r"(\S+)\s+rows=(\d+)\s+static=(True|False)", line)
        if m:
            rows[(m.group(1), m.group(3) == "True")] += int(m.group(2))
    return dict(rows)


FS = 20000.0


def chatter_signal() -> np.ndarray:
    """0.6 s at FS: unit white noise, a chatter line at 1234.5 Hz and 14 harmonics of the
    spindle at 3000 rad/s (477.46 Hz) -- the forced response."""
    t = np.arange(int(0.6 * FS)) / FS
    return np.random.default_rng(0).standard_normal(t.size) + 2.0 * np.sin(2 * np.pi * 1234.5 * t) \
        + sum(10.0 / k * np.sin(2 * np.pi * k * 477.46 * t) for k in range(1, 15))


def test_spectrum_and_indicator_in_the_rrd(tmp_path):
    det = ChatterDetector(DetectorSettings(FS, 8))
    det.set_speed(3000.0, 0.0)
    x = chatter_signal()
    path = tmp_path / "v.rrd"
    rec = RerunRecorder("save", path=path, vibration=True)
    vr = VibrationRerun(rec, spectrum_period_s=0.1)
    decided = watched = 0
    for i in range(0, x.size, 1024):
        st = det.add_chunk(x[i:i + 1024])
        vr.log(st, det.spectrum, T0 + int(st.t_s * 1e9))
        decided += st.indicator_db is not None
        watched += st.flip_rise_db is not None
    vr.log_event("chatter onset at 1234 Hz", T0 + 500_000_000, "ERROR")
    rec.close()
    assert det.state.chatter and det.spectrum is not None
    assert det.spectrum.tooth_harmonics_hz[0] == pytest.approx(8 * 3000.0 / (2 * np.pi), rel=1e-3)
    rows = _rows(path)
    for entity in ("/vibration/spectrum/psd", "/vibration/spectrum/threshold",
                   "/vibration/spectrum/tooth_passing", "/vibration/spectrum/predicted",
                   "/vibration/spectrum/peak", "/vibration/indicator/value_db",
                   "/vibration/indicator/threshold_db", "/vibration/events"):
        assert rows.get((entity, False), 0) >= 1, (entity, sorted(rows))
    assert rows[("/vibration/indicator/value_db", False)] == decided
    # 8 teeth: the period-doubling watch's rise beside the indicator, every analysis it made
    assert watched > 0 and rows[("/vibration/indicator/half_tooth_rise_db", False)] == watched
    assert rows[("/vibration/indicator/threshold_db", False)] == vr.rows
    # decimated spectrum: at most one per 0.1 s of signal (+1)
    assert rows[("/vibration/spectrum/psd", False)] <= 0.6 / 0.1 + 1
    assert ("/vibration/indicator/threshold_db", True) in rows      # series style, static


def test_blueprint_has_the_vibration_panel_only_with_a_vibration_input():
    with_panel = _origins(RerunRecorder("off", vibration=True).blueprint())
    without = _origins(RerunRecorder("off").blueprint())
    assert {"vibration/spectrum", "vibration/indicator", "map"} <= with_panel
    assert "vibration/spectrum" not in without and "map" in without


def _origins(bp) -> set:
    found = set()

    def walk(node):
        origin = getattr(node, "origin", None)
        if origin is not None:
            found.add(str(origin).lstrip("/"))
        for child in getattr(node, "contents", []) or []:
            walk(child)
    walk(bp.root_container)
    return found
