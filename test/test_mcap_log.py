"""McapRecorder and read_messages: round trips, embedded map/config, rotation,
file-system failures, SIGKILL and truncation, and rosbag2 compatibility."""

from __future__ import annotations

import errno
import json
import math
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader
from mcap.exceptions import EndOfFile
from mcap_ros2.decoder import DecoderFactory

from chatter_monitor.core.errors import BagError, ConfigError
from chatter_monitor.monitor.evaluation import CHATTER, ERROR, NEAR_LIMIT, STABLE, WARN, Evaluation
from chatter_monitor.recording import mcap_log, schemas
from chatter_monitor.recording.mcap_log import McapRecorder, qos_profile_yaml
from chatter_monitor.recording.mcap_read import read_messages, read_summary, write_rosbag2_metadata
from chatter_monitor.stability.stability_map import LobeCurve, StabilityMap

ROOT = Path(__file__).resolve().parents[1]
T0 = 1_750_000_000_123_456_789


def small_map() -> StabilityMap:
    speeds = np.linspace(500.0, 6000.0, 12)
    lower = 0.002 + 0.001 * np.sin(speeds / 700.0)
    return StabilityMap(speeds=speeds, depth_max=0.01,
                        intervals=[np.array([[lo, 0.01]]) for lo in lower],
                        system_threshold=5200.0, config_hash="abc123", solver_version="test",
                        lobes=[LobeCurve("lobe", 0, speeds, lower, speeds * 8)])


def evaluation(verdict=NEAR_LIMIT, level=WARN, speed=1000.0, depth=0.002, **kw) -> Evaluation:
    fields = dict(verdict=verdict, level=level, message=f"{verdict} at {speed} rad/s",
                  spindle_speed_rad_s=speed, depth_of_cut_m=depth, limit_depth_m=0.0025,
                  depth_margin=0.2, instability_threshold_rad_s=5200.0, threshold_margin=0.8,
                  recommended_spindle_speed_rad_s=1100.5, stamp_ns=T0)
    fields.update(kw)
    return Evaluation(**fields)


def write_run(rec: McapRecorder, n: int) -> None:
    for i in range(n):
        t = T0 + i * 1_000_000
        rec.write("/spindle_speed", schemas.FLOAT64, schemas.float64(1000.0 + i), t)
        rec.write("/diagnostics", schemas.DIAGNOSTIC_ARRAY,
                  schemas.diagnostic_array(evaluation(speed=1000.0 + i), hardware_id="cell-7", stamp_ns=t),
                  t, publish_time_ns=t - 5)
        if i % 10 == 0:
            rec.write("/chatter_monitor/warning", schemas.STRING, schemas.string(f"warning {i}"), t)


# ----------------------------------------------------------------- schemas
def test_diagnostic_array_formats_every_key_with_one_rule():
    ev = evaluation(verdict=CHATTER, level=ERROR, limit_depth_m=None, depth_margin=float("nan"),
                    threshold_margin=None, recommended_spindle_speed_rad_s=None)
    msg = schemas.diagnostic_array(ev, hardware_id="hw", stamp_ns=-1)
    assert msg["header"]["stamp"] == {"sec": -1, "nanosec": 999_999_999}
    (status,) = msg["status"]
    assert status["level"] == ERROR and status["name"] == "chatter_monitor: cutting stability"
    assert status["message"] == ev.message and status["hardware_id"] == "hw"
    values = {kv["key"]: kv["value"] for kv in status["values"]}
    assert list(values) == list(schemas.DIAGNOSTIC_KEYS)
    assert values == {"verdict": "chatter", "spindle_speed_rad_s": "1000.0", "depth_of_cut_m": "0.002",
                      "limit_depth_m": "none", "depth_margin": "nan",
                      "instability_threshold_rad_s": "5200.0", "threshold_margin": "none",
                      "recommended_spindle_speed_rad_s": "none"}
    assert schemas.parse_value("none") is None and schemas.parse_value("0.002") == 0.002
    assert schemas.format_value(float("-inf")) == "-inf" and schemas.format_value(1e-5) == "1e-05"
    # default stamp: the evaluation's
    assert schemas.diagnostic_array(ev, hardware_id="hw")["header"]["stamp"]["sec"] == T0 // 10**9


def test_schema_texts_are_rosbag2_style_and_match_jazzy_type_hashes():
    text = schemas.SCHEMAS[schemas.DIAGNOSTIC_ARRAY]
    for dep in ("std_msgs/Header", "builtin_interfaces/Time", "diagnostic_msgs/DiagnosticStatus",
                "diagnostic_msgs/KeyValue"):
        assert f"{'=' * 80}\nMSG: {dep}\n" in text
    # the texts parse back to the same types: their hashes (computed from the parsed text
    # in an empty store) are Jazzy's published RIHS01 hashes
    typesys = pytest.importorskip("rosbags.typesys")
    store = typesys.get_typestore(typesys.Stores.EMPTY)
    for name in schemas.FAST_ENCODERS:
        store.register(typesys.get_types_from_msg(schemas.SCHEMAS[name], name))
    published = {   # ROS 2 Jazzy's type_description .json files
        schemas.FLOAT64: "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a",
        schemas.STRING: "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
        schemas.DIAGNOSTIC_ARRAY:
            "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e"}
    for name in schemas.FAST_ENCODERS:
        assert store.hash_rihs01(name) == schemas.TYPE_HASHES[name]
    for name, digest in published.items():
        assert schemas.TYPE_HASHES[name] == digest
    assert "nope/msg/Nothing" not in schemas.SCHEMAS and schemas.SCHEMAS.get("nope/msg/X") is None


def test_fast_encoders_are_byte_identical_to_mcap_ros2():
    generic = {t: schemas.generic_encoder(t, schemas.SCHEMAS[t]) for t in schemas.FAST_ENCODERS}
    for frame_id in ("", "a", "ab", "abc", "abcd"):
        for hardware_id in ("", "x", "cell-7 é"):
            for ev in (evaluation(), evaluation(limit_depth_m=None, message="")):
                msg = schemas.diagnostic_array(ev, hardware_id=hardware_id, stamp_ns=-3, frame_id=frame_id)
                assert schemas.FAST_ENCODERS[schemas.DIAGNOSTIC_ARRAY](msg) == generic[schemas.DIAGNOSTIC_ARRAY](msg)
    empty = {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}, "status": []}
    assert schemas.FAST_ENCODERS[schemas.DIAGNOSTIC_ARRAY](empty) == generic[schemas.DIAGNOSTIC_ARRAY](empty)
    # several statuses, keys and values of every length modulo 4 (a level byte follows a
    # string that ends anywhere), keys repeated so the encoder's constant-string cache is hit
    import random
    rnd = random.Random(7)

    def text():
        return "".join(rnd.choice("ab é€") for _ in range(rnd.randint(0, 9)))
    for _ in range(300):
        msg = {"header": {"stamp": {"sec": rnd.randint(-5, 2**31 - 1),
                                    "nanosec": rnd.randint(0, 999_999_999)}, "frame_id": text()},
               "status": [{"level": rnd.randint(0, 3), "name": text(), "message": text(),
                           "hardware_id": text(),
                           "values": [{"key": text(), "value": text()}
                                      for _ in range(rnd.randint(0, 5))]}
                          for _ in range(rnd.randint(0, 3))]}
        assert schemas.FAST_ENCODERS[schemas.DIAGNOSTIC_ARRAY](msg) == \
            generic[schemas.DIAGNOSTIC_ARRAY](msg), msg
    for text in ("", "a", "hello", "ü" * 3):
        msg = schemas.string(text)
        assert schemas.FAST_ENCODERS[schemas.STRING](msg) == generic[schemas.STRING](msg)
    for value in (0.0, -1.5, math.inf, math.nan, 1e300):
        msg = schemas.float64(value)
        assert schemas.FAST_ENCODERS[schemas.FLOAT64](msg) == generic[schemas.FLOAT64](msg)


def test_message_objects_and_partial_dicts_take_the_generic_encoder(tmp_path):
    from types import SimpleNamespace
    with McapRecorder(tmp_path) as rec:
        assert rec.write("/a", schemas.FLOAT64, SimpleNamespace(data=3.0), T0)     # like an rclpy message
        assert rec.write("/b", schemas.DIAGNOSTIC_ARRAY, {"status": []}, T0)       # missing header: defaults
    msgs = {m.topic: m.message for m in read_messages(rec.paths[0])}
    assert msgs["/a"].data == 3.0
    assert msgs["/b"].header.stamp.sec == 0 and msgs["/b"].status == []


# ----------------------------------------------------------------- round trip
def test_round_trip_decodes_every_message(tmp_path):
    config = "name: test\nmap: {depth_max_m: 0.01}\n"
    with McapRecorder(tmp_path, stability_map=small_map(), config_text=config,
                      qos_profiles={"/spindle_speed": qos_profile_yaml(reliability="best_effort", depth=5)}) as rec:
        write_run(rec, 300)
        assert rec.healthy and rec.error is None
    (path,) = rec.paths
    assert path.name.startswith("chatter_monitor_") and path.name.endswith("Z_0.mcap")
    rec.close()  # idempotent

    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == 300 + 300 + 30
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            schemas.FLOAT64: "ros2msg", schemas.DIAGNOSTIC_ARRAY: "ros2msg", schemas.STRING: "ros2msg"}
        channels = {c.topic: c for c in summary.channels.values()}
        assert all(c.message_encoding == "cdr" for c in channels.values())
        assert "reliability: best_effort" in channels["/spindle_speed"].metadata["offered_qos_profiles"]
        assert "reliability: reliable" in channels["/diagnostics"].metadata["offered_qos_profiles"]
        assert channels["/diagnostics"].metadata["topic_type_hash"] == schemas.TYPE_HASHES[schemas.DIAGNOSTIC_ARRAY]
        speeds, diags, warnings = [], [], []
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            if channel.topic == "/spindle_speed":
                speeds.append((message.log_time, decoded.data))
            elif channel.topic == "/diagnostics":
                diags.append((message.log_time, message.publish_time, decoded))
            else:
                warnings.append(decoded.data)
    assert speeds == [(T0 + i * 1_000_000, 1000.0 + i) for i in range(300)]
    assert warnings == [f"warning {i}" for i in range(0, 300, 10)]
    log_time, publish_time, last = diags[-1]
    assert publish_time == log_time - 5
    (status,) = last.status
    assert status.level == WARN and status.hardware_id == "cell-7"
    assert {kv.key: kv.value for kv in status.values}["spindle_speed_rad_s"] == "1299.0"
    assert (last.header.stamp.sec, last.header.stamp.nanosec) == divmod(log_time, 10**9)

    # the tolerant reader gives the same messages
    stream = read_messages(path)
    mine = [(m.topic, m.log_time_ns) for m in stream]
    assert stream.complete and not stream.truncated and stream.message_count == 630
    assert mine[:3] == [("/spindle_speed", T0), ("/diagnostics", T0), ("/chatter_monitor/warning", T0)]
    raw = next(iter(read_messages(path, topics=["/spindle_speed"], decode=False)))
    assert isinstance(raw.message, bytes) and raw.topic == "/spindle_speed"


def test_map_and_config_are_embedded(tmp_path):
    m = small_map()
    config = "name: embedded\n"
    with McapRecorder(tmp_path, stability_map=m, config_text=config) as rec:
        write_run(rec, 3)
    with open(rec.paths[0], "rb") as fh:
        reader = make_reader(fh)
        attachments = {a.name: a for a in reader.iter_attachments()}
        metadata = {md.name: md.metadata for md in reader.iter_metadata()}
    assert attachments["config.yaml"].data.decode() == config
    assert attachments["stability_map.json"].media_type == "application/json"
    restored = StabilityMap.from_json_dict(json.loads(attachments["stability_map.json"].data))
    np.testing.assert_allclose(restored.speeds, m.speeds)
    assert restored.system_threshold == m.system_threshold
    assert metadata["chatter_monitor"]["stability_map_config_hash"] == "abc123"
    assert metadata["chatter_monitor"]["file_index"] == "0"
    # the streaming reader sees them too (needed for truncated files)
    stream = read_messages(rec.paths[0])
    list(stream)
    assert set(stream.attachments) == {"stability_map.json", "config.yaml"}
    assert stream.metadata["chatter_monitor"]["stability_map_solver_version"] == "test"


def test_rotation_by_size_makes_several_valid_files(tmp_path):
    with McapRecorder(tmp_path, prefix="rot", max_bytes=40_000, chunk_size=8 * 1024,
                      config_text="x: 1\n") as rec:
        write_run(rec, 3000)
    paths = rec.paths
    assert len(paths) >= 3
    assert [p.name.rsplit("_", 1)[1] for p in paths] == [f"{i}.mcap" for i in range(len(paths))]
    total = 0
    for i, p in enumerate(paths):
        summary = read_summary(p)
        assert summary is not None and summary.statistics.message_count > 0
        total += summary.statistics.message_count
        stream = read_messages(p)
        assert len(list(stream)) == summary.statistics.message_count and stream.complete
        assert stream.metadata["chatter_monitor"]["file_index"] == str(i)
        assert "config.yaml" in stream.attachments
        if i < len(paths) - 1:
            assert p.stat().st_size < 40_000 * 1.5
    assert total == 3000 + 3000 + 300


# ----------------------------------------------------------------- failures
def test_unwritable_directory_disables_recording(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    rec = McapRecorder(blocker / "mcap")
    assert not rec.healthy
    assert "cannot create MCAP directory" in rec.error and str(blocker) in rec.error
    assert rec.write("/spindle_speed", schemas.FLOAT64, schemas.float64(1.0), T0) is False
    assert rec.paths == [] and rec.dropped_count == 1
    rec.close()
    rec.close()


def test_unknown_type_is_a_config_error_and_bad_message_is_dropped(tmp_path):
    with McapRecorder(tmp_path) as rec:
        with pytest.raises(ConfigError, match="no schema for message type 'my_msgs/msg/Thing'"):
            rec.write("/x", "my_msgs/msg/Thing", {"data": 1}, T0)
        assert rec.write("/i", "std_msgs/msg/Int8", {"data": 1}, T0)   # any Jazzy type
        assert rec.write("/x", schemas.FLOAT64, {"data": "not a number"}, T0) is False
        assert rec.healthy and "cannot encode std_msgs/msg/Float64" in rec.last_warning
        assert rec.write("/x", schemas.FLOAT64, {"data": 2.0}, T0)
    assert [m.message.data for m in read_messages(rec.paths[0])] == [1, 2.0]


def test_enospc_from_the_kernel_disables_recording(tmp_path):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    rec = McapRecorder(tmp_path, chunk_size=2048)
    write_run(rec, 20)
    rec.flush()
    good = rec.paths[0].stat().st_size
    stream = rec._file.stream
    os.close(stream._fd)
    stream._fd = os.open("/dev/full", os.O_WRONLY)   # every further write fails with ENOSPC
    ok = [rec.write("/spindle_speed", schemas.FLOAT64, schemas.float64(i), T0 + i) for i in range(500)]
    assert not rec.healthy and not all(ok)
    assert "No space left on device (ENOSPC)" in rec.error and rec.paths[0].name in rec.error
    assert rec.write("/spindle_speed", schemas.FLOAT64, schemas.float64(1.0), T0) is False
    rec.close()
    stream = read_messages(rec.paths[0])
    assert len(list(stream)) == 20 + 20 + 2 and stream.truncated
    assert stream.stopped_at == good


def test_enospc_midway_through_a_chunk_is_readable_up_to_the_last_chunk(tmp_path, monkeypatch):
    rec = McapRecorder(tmp_path, chunk_size=4096)
    start = rec.paths[0].stat().st_size      # header and metadata
    real_write = os.write
    budget = {"bytes": 30_000}

    def limited_write(fd, data):
        if fd == rec._file.stream._fd:
            if budget["bytes"] <= 0:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            data = bytes(data)[:budget["bytes"]]      # a short write, then the disk is full
            budget["bytes"] -= len(data)
        return real_write(fd, data)

    monkeypatch.setattr(mcap_log.os, "write", limited_write)
    for i in range(3000):
        rec.write("/spindle_speed", schemas.FLOAT64, schemas.float64(i), T0 + i)   # never raises
    monkeypatch.setattr(mcap_log.os, "write", real_write)
    assert not rec.healthy and "ENOSPC" in rec.error
    rec.close()
    assert rec.paths[0].stat().st_size == start + 30_000
    stream = read_messages(rec.paths[0])
    values = [m.message.data for m in stream]
    assert stream.truncated and "incomplete or corrupt record" in stream.reason
    assert 0 < len(values) < 3000 and values == [float(i) for i in range(len(values))]
    assert stream.stopped_at < start + 30_000 and "truncated" in stream.describe()


def test_truncation_at_any_offset_yields_a_prefix(tmp_path):
    with McapRecorder(tmp_path, chunk_size=1024, stability_map=small_map()) as rec:
        write_run(rec, 200)
    data = rec.paths[0].read_bytes()
    full = [(m.topic, m.log_time_ns) for m in read_messages(rec.paths[0])]
    cut_path = tmp_path / "cut.mcap"
    previous = 0
    for cut in list(range(8, len(data), max(1, len(data) // 60))) + [len(data) - 1]:
        cut_path.write_bytes(data[:cut])
        stream = read_messages(cut_path)
        got = [(m.topic, m.log_time_ns) for m in stream]
        assert got == full[:len(got)]
        assert len(got) >= previous and stream.truncated and stream.stopped_at <= cut
        previous = len(got)
    assert previous > len(full) // 2


def test_read_messages_rejects_missing_and_non_mcap_files(tmp_path):
    with pytest.raises(BagError, match="no such MCAP file"):
        read_messages(tmp_path / "missing.mcap")
    with pytest.raises(BagError, match="is a directory"):
        read_messages(tmp_path)
    (tmp_path / "x.mcap").write_bytes(b"hello world, not mcap")
    with pytest.raises(BagError, match="not an MCAP file"):
        read_messages(tmp_path / "x.mcap")


def test_compression_falls_back_when_a_codec_is_missing(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "zstandard", None)
    assert mcap_log._compression("zstd") == mcap_log.CompressionType.LZ4
    monkeypatch.setitem(sys.modules, "lz4.frame", None)
    assert mcap_log._compression("zstd") == mcap_log.CompressionType.NONE
    with pytest.raises(ConfigError, match="mcap compression: 'gzip'"):
        mcap_log._compression("gzip")
    monkeypatch.undo()
    with McapRecorder(tmp_path, compression="lz4") as rec:
        write_run(rec, 50)
    assert len(list(read_messages(rec.paths[0]))) == 105


# ----------------------------------------------------------------- SIGKILL
WRITER = r"""
import sys, time
from chatter_monitor.recording import schemas
from chatter_monitor.recording.mcap_log import McapRecorder
rec = McapRecorder(sys.argv[1], chunk_size=4096, chunk_interval_s=0.05)
i = 0
while True:
    t = time.time_ns()
    rec.write("/spindle_speed", schemas.FLOAT64, schemas.float64(float(i)), t)
    i += 1
    if i == 2000:
        print(rec.paths[0], flush=True)
    if i % 100 == 0:
        time.sleep(0.001)
"""


def test_sigkill_leaves_a_file_readable_up_to_its_last_chunk(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(tmp_path)], stdout=subprocess.PIPE,
                            env=env, text=True)
    try:
        line = proc.stdout.readline().strip()
        assert line, "writer did not start"
        time.sleep(0.3)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    assert proc.returncode == -signal.SIGKILL
    path = Path(line)
    assert read_summary(path) is None          # no footer: the summary-based reader has nothing
    stream = read_messages(path)
    values = [m.message.data for m in stream]
    assert stream.truncated and not stream.complete
    assert len(values) >= 1000 and values == [float(i) for i in range(len(values))]
    assert 0 < stream.stopped_at <= path.stat().st_size
    # mcap's own streaming reader (file order) reads the same chunks, then raises at the cut
    with open(path, "rb") as fh:
        count = 0
        try:
            for _ in NonSeekingReader(fh).iter_messages(log_time_order=False):
                count += 1
        except (EndOfFile, ValueError, struct.error):  # the cut, wherever it falls
            pass
    assert count == len(values)


# ----------------------------------------------------------------- rosbag2 / rosbags
def test_recording_opens_with_the_rosbags_library(tmp_path):
    highlevel = pytest.importorskip("rosbags.highlevel")
    bag = tmp_path / "bag"
    with McapRecorder(bag, max_bytes=30_000, chunk_size=8192,
                      qos_profiles={"/spindle_speed": qos_profile_yaml(reliability="best_effort")}) as rec:
        write_run(rec, 1000)
    assert len(rec.paths) >= 2
    write_rosbag2_metadata(bag)
    with highlevel.AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {"/spindle_speed": 1000, "/diagnostics": 1000, "/chatter_monitor/warning": 100}
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
        assert qos["/spindle_speed"].reliability.name == "BEST_EFFORT"
        assert qos["/diagnostics"].reliability.name == "RELIABLE"
        levels = []
        for connection, _stamp, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            if connection.topic == "/diagnostics":
                levels.append(msg.status[0].level)
        assert levels == [WARN] * 1000


def test_float64_builder_and_stable_round_trip(tmp_path):
    ev = evaluation(verdict=STABLE, level=0, depth_margin=-0.0)
    with McapRecorder(tmp_path) as rec:
        rec.write("/d", schemas.DIAGNOSTIC_ARRAY, schemas.diagnostic_array(ev, hardware_id=""), T0)
        rec.write("/m", schemas.FLOAT64, schemas.float64(math.inf), T0)
    msgs = {m.topic: m.message for m in read_messages(rec.paths[0])}
    assert msgs["/m"].data == math.inf
    assert {kv.key: kv.value for kv in msgs["/d"].status[0].values}["depth_margin"] == "-0.0"


def test_concurrent_write_and_flush(tmp_path):
    import threading
    rec = McapRecorder(tmp_path, chunk_size=2048)
    stop = threading.Event()

    def timer():
        while not stop.is_set():
            rec.flush()

    worker = threading.Thread(target=timer)
    worker.start()
    for i in range(3000):
        rec.write("/spindle_speed", schemas.FLOAT64, schemas.float64(float(i)), T0 + i)
    stop.set()
    worker.join()
    rec.close()
    assert rec.healthy
    assert [m.message.data for m in read_messages(rec.paths[0])] == [float(i) for i in range(3000)]
