"""A spindle speed typed in the wrong unit is told from the signal (detection/speed_check.py).

The ground truth is the speed each signal was made at; the wrong unit is the same
number read as rpm instead of rad/s (9.55 times off) or the other way round."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from chatter_monitor.bags import rosbag2
from chatter_monitor.bags import vibration as V
from chatter_monitor.core.units import RAD_S_PER_RPM
from chatter_monitor.detection.speed_check import harmonic_share, strong_lines_hz, unit_slip
from chatter_monitor.detection.synthetic import SyntheticCut, synthesise
from chatter_monitor.model.config import reconstruct
from chatter_monitor.recording.multiarray import FLOAT32_MULTI_ARRAY, decode_multi_array
from chatter_monitor.stability.receptance import build_structure
from chatter_monitor.stability.stability_map import StabilityMap

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from test_fusion import _tone_signal  # noqa: E402

ROOT = HERE.parent
FS = 20000.0


def _typings(speed):
    """(right, right in rpm, rpm typed as rad/s, rad/s typed with --speed-unit rpm):
    (speed rad/s as the command reads it, the unit flag)."""
    return ((speed, "rad_s"), (speed, "rpm"),
            (speed / RAD_S_PER_RPM, "rad_s"), (speed * RAD_S_PER_RPM, "rpm"))


def test_harmonic_share_and_its_chance():
    lines = np.array([100.0, 200.0, 300.5, 437.0])
    share, chance = harmonic_share(lines, 100.0, bin_hz=1.0)
    assert share == 0.75                                  # 437 Hz is no harmonic of 100 Hz
    assert chance == pytest.approx(0.04)                  # +-2 Hz of every 100 Hz
    share, chance = harmonic_share(lines, 1.0, bin_hz=1.0)
    assert share == 1.0 and chance == 1.0                 # 1 Hz harmonics catch anything


@pytest.mark.parametrize("speed", [800.0, 1500.0, 3000.0, 6000.0])
@pytest.mark.parametrize("onset", [None, 0.5])
def test_the_unit_is_told_from_the_spindle_harmonics(speed, onset):
    x = _tone_signal(speed=speed, onset=onset)
    right, right_rpm, rpm_as_rad_s, rad_s_as_rpm = _typings(speed)
    assert unit_slip(x, FS, *right) is None
    assert unit_slip(x, FS, right_rpm[0], right_rpm[1]) is None      # the true speed, in rpm
    typed = speed / RAD_S_PER_RPM
    msg = unit_slip(x, FS, *rpm_as_rad_s)
    assert msg is not None and f"{typed:g} rad/s does not fit" in msg
    assert msg.endswith("add --speed-unit rpm") and f"({speed:.0f} rad/s)" in msg
    msg = unit_slip(x, FS, *rad_s_as_rpm)
    assert msg is not None and f"{speed:g} rpm does not fit" in msg and "drop --speed-unit rpm" in msg


def test_no_judgement_without_lines():
    x = np.random.default_rng(0).standard_normal(int(FS))
    assert strong_lines_hz(x, FS).size == 0
    for typed in _typings(3000.0):
        assert unit_slip(x, FS, *typed) is None
    assert unit_slip(np.zeros(4000), FS, 3000.0) is None


@pytest.fixture(scope="module")
def model():
    m = StabilityMap.load(ROOT / "bags" / "stability_map.json.gz")
    cfg = reconstruct(m.config)
    return m, cfg, build_structure(cfg), {}


@pytest.mark.parametrize("speed", [800.0, 1935.0, 3487.0, 4681.0])
def test_simulated_cuts_stable_and_chattering(model, speed):
    """The generator's cuts (time-domain model, runout, sensor noise): stable (half the
    map's limit) and chattering (3x), at 10 and 30 dB SNR.  The right speed is never
    refused, whatever chatter adds; at 30 dB, where the forced lines stand clear, either
    slip is told."""
    m, cfg, st, cache = model
    lim = float(m.first_unstable_depth[np.searchsorted(m.speeds, speed)])
    for factor in (0.5, 3.0):
        for snr in (10.0, 30.0):
            cut = SyntheticCut(FS, 1.2, [(0.0, speed)],
                               [(0.0, 0.5 * lim), (0.4, 0.5 * lim), (0.41, factor * lim)],
                               snr_db=snr, seed=3)
            sig = synthesise(cut, st, cfg.cutting, cache)
            assert sig.chatters == (factor > 1)
            right, right_rpm, rpm_as_rad_s, rad_s_as_rpm = _typings(speed)
            assert unit_slip(sig.x, FS, *right) is None
            assert unit_slip(sig.x, FS, *right_rpm) is None
            if snr == 30.0:
                assert unit_slip(sig.x, FS, *rpm_as_rad_s) is not None
                assert unit_slip(sig.x, FS, *rad_s_as_rpm) is not None


@pytest.mark.parametrize("name", ["vibration_chatter", "vibration_forced"])
def test_the_bundled_vibration_bags(name):
    info = rosbag2.open_bag(ROOT / "bags" / name)
    items = [(m.topic, m.data) for m in rosbag2.BagReader(info).messages()]
    speed = float(np.median([rosbag2.decode_float64(d) for t, d in items if t == V.SPEED_TOPIC]))
    x = np.concatenate([decode_multi_array(d, FLOAT32_MULTI_ARRAY)
                        for t, d in items if t == V.VIBRATION_TOPIC])
    right, right_rpm, rpm_as_rad_s, rad_s_as_rpm = _typings(speed)
    assert unit_slip(x, FS, *right) is None and unit_slip(x, FS, *right_rpm) is None
    assert "add --speed-unit rpm" in unit_slip(x, FS, *rpm_as_rad_s)
    assert "drop --speed-unit rpm" in unit_slip(x, FS, *rad_s_as_rpm)
    if name == "vibration_chatter":      # in the chatter alone (3.5-4.5 s) too
        part = x[int(3.5 * FS):int(4.5 * FS)]
        assert unit_slip(part, FS, *right) is None
        assert unit_slip(part, FS, *rpm_as_rad_s) is not None


def _bag_signal(name):
    info = rosbag2.open_bag(ROOT / "bags" / name)
    items = [(m.log_time_ns, m.topic, m.data) for m in rosbag2.BagReader(info).messages()]
    return info.custom_data, items


def _rescaled(items, factor):
    """The bag's messages with every speed reading multiplied by ``factor``."""
    return [(t, topic, rosbag2.float64_cdr(rosbag2.decode_float64(d) * factor) if topic == V.SPEED_TOPIC else d)
            for t, topic, d in items]


@pytest.mark.parametrize("factor", [1.0 / RAD_S_PER_RPM, RAD_S_PER_RPM])
def test_the_detector_waits_on_a_speed_in_the_wrong_unit(factor):
    """The chatter bag's readings 9.55 times off either way: the detector decides nothing
    -- not the tooth-passing lines, not the bag's real chatter at the wrong speed -- and
    says why; the same readings in the right unit decide the bag's chatter."""
    from chatter_monitor.detection.detector import WAITING, ChatterDetector, DetectorSettings
    meta, items = _bag_signal("vibration_chatter")
    truth = float(meta["chatter_monitor.ground_truth_onset_s"])
    results = {}
    for f in (1.0, factor):
        det = ChatterDetector(DetectorSettings(FS, 8), keep_spectrum=False)
        for t_ns, topic, data in _rescaled(items, f):
            t = (t_ns - V.EPOCH_NS) / 1e9
            if topic == V.SPEED_TOPIC:
                det.set_speed(rosbag2.decode_float64(data), t)
            elif topic == V.VIBRATION_TOPIC:
                det.add_chunk(decode_multi_array(data, FLOAT32_MULTI_ARRAY), t_end_s=t)
        results[f] = det
    right, wrong = results[1.0], results[factor]
    assert right.first_onset() is not None and right.first_onset().t_s > truth
    assert right.state.speed_slip_factor is None
    assert wrong.events == [] and wrong.analyses == 0
    st = wrong.state
    assert st.status == WAITING and not st.chatter
    assert st.speed_slip_factor == pytest.approx(1.0 / factor)
    assert "is the speed in the wrong unit?" in st.reason


@pytest.mark.parametrize("factor, looks_like", [(1.0 / RAD_S_PER_RPM, "rpm")])
def test_the_fusion_calls_a_speed_in_the_wrong_unit_invalid_input(factor, looks_like):
    """Offline fusion of the chatter bag (the node's, without ROS) with its readings in rpm
    to an evaluator reading rad/s: invalid_input naming speed_unit from the first analysis
    on, never chatter_detected; in the right unit the bag's own verdicts, chatter_detected
    among them."""
    from chatter_monitor.bags.vibration import replay_offline
    m = StabilityMap.load(ROOT / "bags" / "stability_map.json.gz")
    meta, items = _bag_signal("vibration_chatter")
    right, _ = replay_offline(m, items)
    assert any(s.verdict == "chatter_detected" for s in right)
    assert not any(s.verdict == "invalid_input" for s in right)
    wrong, det = replay_offline(m, _rescaled(items, factor))
    verdicts = [s.verdict for s in wrong]
    first = verdicts.index("invalid_input")
    assert wrong[first].t_s < 0.2                        # the first analysis (62 ms of signal)
    assert set(verdicts[first:]) == {"invalid_input"}
    assert "chatter_detected" not in verdicts and det.events == []
    from chatter_monitor.monitor.evaluator import Evaluator
    from chatter_monitor.monitor.fusion import Fusion
    fu = Fusion(Evaluator(m, input_units=("rad_s", "m")), 8)
    ev = fu.fuse(Evaluator(m).evaluate(23176.0, 2e-5, 0), det.state, 0.0).evaluation
    assert ev.verdict == "invalid_input" and ev.level == 2
    assert f"speed_unit is probably wrong (set to rad_s; the topic looks like {looks_like})" in ev.message
