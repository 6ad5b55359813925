"""The bundled bags with a /vibration topic (bags/vibration.py) and the MultiArray
schemas/encoders (recording/multiarray.py).

Expectations come from each bag's recorded ground truth (custom_data, written by the
generator from the time-domain simulation), so regenerating the bags from a new map
keeps these tests meaningful.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from chatter_monitor.bags import rosbag2
from chatter_monitor.bags import vibration as V
from chatter_monitor.monitor.evaluation import CHATTER_DETECTED
from chatter_monitor.recording import schemas
from chatter_monitor.recording.multiarray import (FLOAT32_MULTI_ARRAY, FLOAT64_MULTI_ARRAY,
                                                  chunk_message, decode_multi_array)
from chatter_monitor.stability.stability_map import StabilityMap

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"
REGENERATE = "regenerate: chatter-monitor make-bags --map bags/stability_map.json.gz --out bags"


def _items(name):
    info = rosbag2.open_bag(BAGS / name)
    reader = rosbag2.BagReader(info)
    items = [(m.log_time_ns, m.topic, m.data) for m in reader.messages()]
    return info, items


@pytest.fixture(scope="module")
def bag_map():
    return StabilityMap.load(BAGS / "stability_map.json.gz")


def test_multiarray_encoders_match_mcap_ros2_and_rosbags():
    from mcap_ros2._dynamic import serialize_dynamic
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    for t in (FLOAT32_MULTI_ARRAY, FLOAT64_MULTI_ARRAY):
        assert schemas.TYPE_HASHES[t] == ts.hash_rihs01(t)
        enc = serialize_dynamic(t, schemas.SCHEMAS[t])[t]
        for data in (np.arange(7) * 0.25, np.zeros(0)):
            msg = chunk_message(data)
            ref = enc({"layout": msg["layout"], "data": list(data)})
            assert schemas.FAST_ENCODERS[t](msg) == ref
            back = ts.deserialize_cdr(ref, t)
            assert np.allclose(back.data, data) and back.layout.dim[0].label == "samples"
            assert np.allclose(decode_multi_array(ref, t), data)


@pytest.mark.parametrize("name", V.SCENARIOS)
def test_bundled_vibration_bag_layout(name):
    info, items = _items(name)
    chunks = [(t, d) for t, topic, d in items if topic == V.VIBRATION_TOPIC]
    assert len(chunks) > 100
    topic = info.topics[V.VIBRATION_TOPIC]
    assert topic.type == FLOAT32_MULTI_ARRAY and topic.type_description_hash.startswith("RIHS01_")
    assert topic.offered_qos_profiles[0].reliability == "best_effort"
    times = np.array([t for t, _ in chunks]) / 1e9
    period = V.CHUNK / V.SAMPLE_RATE_HZ
    assert np.median(np.diff(times)) == pytest.approx(period, rel=0.02)
    assert np.all(np.diff(times) > 0)
    x = decode_multi_array(chunks[0][1], FLOAT32_MULTI_ARRAY)
    assert x.size == V.CHUNK and np.all(np.isfinite(x))
    meta = info.custom_data
    assert meta["chatter_monitor.vibration_sample_rate_hz"] == "20000"
    assert meta["chatter_monitor.scenario"] == name


def test_bundled_bags_replay_to_their_recorded_outcome(bag_map):
    """Offline fusion over the bundled bags reproduces what the generator recorded, and
    the detection follows the ground truth: chatter decided after the simulated growth
    starts (within 0.5 s), none in the forced-vibration bag."""
    for name in V.SCENARIOS:
        info, items = _items(name)
        meta = info.custom_data
        steps, det = V.replay_offline(bag_map, items)
        trans = V.transitions(steps)
        assert " ".join(s.verdict for s in trans) == meta["chatter_monitor.expected_verdicts"], REGENERATE
        onsets = [e for e in det.events if e.kind == "onset"]
        truth = meta["chatter_monitor.ground_truth_onset_s"]
        if truth == "none":
            assert onsets == [] and meta["chatter_monitor.expected_detection_onset_s"] == "none"
            assert all(s.verdict != CHATTER_DETECTED for s in steps)
            assert det.analyses > 100
        else:
            assert onsets, name
            assert repr(onsets[0].t_s) == meta["chatter_monitor.expected_detection_onset_s"], REGENERATE
            assert 0.0 < onsets[0].t_s - float(truth) < 0.5
            assert any(s.verdict == CHATTER_DETECTED for s in steps)
            f = onsets[0].chatter_frequency_hz
            assert f == pytest.approx(float(meta["chatter_monitor.expected_chatter_frequency_hz"]))
            # not a spindle harmonic
            speed = np.median([rosbag2.decode_float64(d) for _, topic, d in items
                               if topic == V.SPEED_TOPIC])
            f_spin = speed / (2 * math.pi)
            assert abs(f / f_spin - round(f / f_spin)) * f_spin > 20.0


def test_readme_points_to_vibration_notes():
    assert "VIBRATION.md" in (BAGS / "README.md").read_text()
    notes = (BAGS / "VIBRATION.md").read_text()
    for name in V.SCENARIOS:
        assert f"- `{name}/`" in notes


def test_make_bags_reproduces_the_bundled_vibration_bags(tmp_path, bag_map):
    """The bundled vibration bags are what ``make-bags`` makes from the bundled map today
    (the generator once changed without them: the README says 'generated, do not edit').
    Same messages, topics and stamps; the samples to float32 precision (the simulation's
    floating point may differ in the last bits between machines); the recorded outcome."""
    V.make_vibration_bags(bag_map, tmp_path, map_label="bags/stability_map.json.gz")
    for name in V.SCENARIOS:
        bundled, items = _items(name)
        made = rosbag2.open_bag(tmp_path / name)
        fresh = [(m.log_time_ns, m.topic, m.data) for m in rosbag2.BagReader(made).messages()]
        assert [(t, topic) for t, topic, _ in fresh] == [(t, topic) for t, topic, _ in items], REGENERATE
        for (_, topic, a), (_, _, b) in zip(fresh, items):
            if topic == V.VIBRATION_TOPIC:
                xa, xb = decode_multi_array(a, FLOAT32_MULTI_ARRAY), decode_multi_array(b, FLOAT32_MULTI_ARRAY)
                assert np.allclose(xa, xb, rtol=1e-5, atol=1e-5 * float(np.abs(xb).max())), REGENERATE
            else:
                assert rosbag2.decode_float64(a) == pytest.approx(rosbag2.decode_float64(b), rel=1e-9)
        for key, value in bundled.custom_data.items():
            other = made.custom_data[key]
            try:
                assert float(other) == pytest.approx(float(value), rel=1e-6), (key, REGENERATE)
            except ValueError:
                assert other == value, (key, REGENERATE)
    assert (tmp_path / "VIBRATION.md").read_text() == (BAGS / "VIBRATION.md").read_text(), REGENERATE


@pytest.mark.parametrize("lost_s", [6.604, 6.655])
def test_a_chunk_lost_as_the_chatter_decays_does_not_start_a_second_episode(bag_map, lost_s):
    """The chatter bag fed as a node does (sample clock, the chunks' stamps), with the one
    chunk at the depth step-down (6.6 s) lost: after the gap the short window refilled
    first and cleared the decaying chatter, then the long (fine) window, refilled, still
    held that chatter's older, stronger part (28 dB over the noise) and decided it again --
    a second onset, and in the node a false observed boundary point at the reduced depth
    with model_mismatch (seen once in four demo runs).  One episode, one onset."""
    from chatter_monitor.detection.detector import ChatterDetector, DetectorSettings
    from chatter_monitor.detection.listening import ChatterFrequencies
    info = rosbag2.open_bag(BAGS / "vibration_chatter")
    items = [(m.log_time_ns, m.topic, m.data) for m in rosbag2.BagReader(info).messages()]
    t0 = items[0][0]
    det = ChatterDetector(DetectorSettings(V.SAMPLE_RATE_HZ, 8), ChatterFrequencies(bag_map),
                          keep_spectrum=False)
    lost = 0
    for t, topic, data in items:
        if topic == V.SPEED_TOPIC:
            det.set_speed(rosbag2.decode_float64(data))
        elif topic == V.VIBRATION_TOPIC:
            if abs((t - t0) / 1e9 - lost_s) < 1e-3:
                lost += 1
                continue
            det.add_chunk(decode_multi_array(data), stamp_s=(t - t0) / 1e9)
    assert lost == 1 and det.clock.gaps == 1
    kinds = [e.kind for e in det.events]
    assert kinds == ["onset", "cleared"], [(e.kind, round(e.t_s, 3)) for e in det.events]
