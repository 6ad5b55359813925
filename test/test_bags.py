"""Bundled scenario bags and the rosbag2 MCAP reader/writer (no ROS needed).

The bags are checked with the independent ``rosbags`` reader and typestore,
regenerated to prove the generator is deterministic and that the committed
bags are what it makes today, and the reader is exercised on damaged bags.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from chatter_monitor.bags import rosbag2, scenarios
from chatter_monitor.core.errors import BagError
from chatter_monitor.recording.schemas import TYPE_HASHES
from chatter_monitor.stability.stability_map import StabilityMap

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"
BAG_MAP = BAGS / "stability_map.json.gz"
NAMES = scenarios.SCENARIOS
REGENERATE = "regenerate them: chatter-monitor make-bags --map bags/stability_map.json.gz --out bags"


@pytest.fixture(scope="module")
def bag_map() -> StabilityMap:
    return StabilityMap.load(BAG_MAP)


# --------------------------------------------------------------------------- bundled bags
@pytest.mark.parametrize("name", NAMES)
def test_bundled_bag_reads_with_rosbags(name):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    values: dict[str, list[tuple[int, float]]] = {"/spindle_speed": [], "/depth_of_cut": []}
    with Reader(BAGS / name) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {
            "/spindle_speed": "std_msgs/msg/Float64", "/depth_of_cut": "std_msgs/msg/Float64"}
        for conn in reader.connections:
            assert conn.ext.serialization_format == "cdr"
            (qos,) = conn.ext.offered_qos_profiles
            assert qos.reliability.name == "RELIABLE" and qos.durability.name == "VOLATILE"
            assert conn.digest.startswith("RIHS01_")
        for conn, stamp, raw in reader.messages():
            msg = typestore.deserialize_cdr(raw, conn.msgtype)
            values[conn.topic].append((stamp, msg.data))
        assert reader.message_count == sum(len(v) for v in values.values())
    speed_t = np.diff([t for t, _ in values["/spindle_speed"]]) / 1e6   # ms
    depth_t = np.diff([t for t, _ in values["/depth_of_cut"]]) / 1e6
    assert np.median(speed_t) == pytest.approx(10.0, abs=0.5)          # ~100 Hz
    assert np.median(depth_t) == pytest.approx(100.0, abs=1.0)         # ~10 Hz
    assert speed_t.min() > 8.0 and depth_t.min() > 98.0                 # jitter, never bunched
    speeds = np.array([v for _, v in values["/spindle_speed"]])
    depths = np.array([v for _, v in values["/depth_of_cut"]])
    assert np.all(speeds > 0) and np.all(depths > 0)
    assert np.std(np.diff(speeds)) > 0                                  # noisy, not a staircase


@pytest.mark.parametrize("name", NAMES)
def test_bundled_bag_metadata_is_rosbag2_jazzy(name):
    from mcap.reader import make_reader

    meta = yaml.safe_load((BAGS / name / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == [f"{name}.mcap"]     # rosbags' writer names it so
    for entry in meta["topics_with_message_count"]:
        tm = entry["topic_metadata"]
        assert tm["serialization_format"] == "cdr"
        assert isinstance(tm["offered_qos_profiles"], list)            # v9: a list, not a string
        assert tm["type_description_hash"] == TYPE_HASHES[tm["type"]]
    assert meta["custom_data"]["chatter_monitor.scenario"] == name
    with open(BAGS / name / f"{name}.mcap", "rb") as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        for channel in summary.channels.values():
            assert yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]["reliability"] == "reliable"
        assert summary.statistics.message_count == meta["message_count"]
        assert any(m.name == "rosbag2" for m in reader.iter_metadata())


def test_bundled_bags_are_small_and_documented():
    total = sum(f.stat().st_size for f in BAGS.rglob("*") if f.is_file())
    assert total < 2_000_000, f"bags/ holds {total} bytes"
    readme = (BAGS / "README.md").read_text()
    for name in NAMES:
        lines = [line for line in readme.splitlines() if line.startswith(f"- `{name}/`")]
        assert len(lines) == 1, f"README has no line for {name}"
        meta = rosbag2.open_bag(BAGS / name)
        expected = meta.custom_data["chatter_monitor.expected_verdicts"].split()
        assert all(v in lines[0] for v in expected)


def test_make_bags_only_some_keeps_the_readme_lines_of_the_others(tmp_path, bag_map):
    """``make-bags --only NAME``: the README keeps the other bags' lines (it used to be
    rewritten with NAME's line alone, and with none for the vibration bags alone)."""
    out = tmp_path / "bags"
    scenarios.make_bags(bag_map, out, names=scenarios.SCENARIOS, map_label="m.json.gz")
    full = (out / "README.md").read_text()
    scenarios.make_bags(bag_map, out, names=("depth_step",), map_label="m.json.gz")
    assert (out / "README.md").read_text() == full
    assert all(f"- `{name}/`" in full for name in scenarios.SCENARIOS)
    (out / "README.md").write_text(full.replace("then chatter at 6.0 s", "then chatter at 6.6 s"))
    scenarios.make_bags(bag_map, out, names=("depth_step",), map_label="m.json.gz")
    assert (out / "README.md").read_text() == full          # its own line is rewritten
    scenarios.make_bags(bag_map, tmp_path / "empty", names=(), map_label="m.json.gz")
    assert not (tmp_path / "empty" / "README.md").exists()


def test_bundled_bags_are_what_the_generator_makes(tmp_path, bag_map):
    """Deterministic generation, and the committed bags are current (else: regenerate)."""
    first = scenarios.make_bags(bag_map, tmp_path / "a", map_label="bags/stability_map.json.gz")
    scenarios.make_bags(bag_map, tmp_path / "b", map_label="bags/stability_map.json.gz")
    for r in first:
        name = r["name"]
        for f in (f"{name}.mcap", "metadata.yaml"):
            a = (tmp_path / "a" / name / f).read_bytes()
            assert a == (tmp_path / "b" / name / f).read_bytes(), f"{name}/{f} is not deterministic"
            bundled = (BAGS / name / f).read_bytes()
            if a != bundled:    # another machine: the same bag but for the last bits of floats
                same = _same_mcap if f.endswith(".mcap") else _same_metadata
                same(tmp_path / "a" / name / f, BAGS / name / f, f"bags/{name}/{f} is out of date; "
                                                               f"{REGENERATE}")
    assert (tmp_path / "a" / "README.md").read_text() == (BAGS / "README.md").read_text(), REGENERATE


def test_bundled_map_is_the_current_default_map(bag_map):
    """The bags were made from the map the monitor computes for the default preset."""
    from chatter_monitor.model import config
    from chatter_monitor.stability.lobes import compute_map

    cfg = config.load(ROOT / "config" / "example2_sigma05.yaml")
    assert bag_map.config_hash == cfg.hash(), f"preset changed; recompute the map and {REGENERATE}"
    fresh = compute_map(cfg)
    same = (np.allclose(np.minimum(fresh.first_unstable_depth, fresh.depth_max),
                        np.minimum(bag_map.first_unstable_depth, bag_map.depth_max), rtol=1e-6)
            and fresh.system_threshold == pytest.approx(bag_map.system_threshold, rel=1e-9))
    assert same, ("the solver now gives another map: chatter-monitor lobes "
                  "config/example2_sigma05.yaml -o bags/stability_map.json.gz, then " + REGENERATE)


# --------------------------------------------------------------------------- scenarios on other maps
def _lobed_map(threshold: float | None = 9000.0) -> StabilityMap:
    """A hand-built map: three lobes between 1000 and 8000 rad/s, threshold above."""
    speeds = np.linspace(500.0, 12000.0, 600)
    limit = 1e-3 * (1.0 + 0.8 * np.cos(2 * np.pi * (speeds - 500.0) / 2500.0)) + 2e-4
    intervals = []
    for s, lim in zip(speeds, limit):
        if threshold is not None and s >= threshold:
            intervals.append([[0.0, 5e-5], [lim, 1e-2]])
        else:
            intervals.append([[lim, 1e-2]])
    return StabilityMap(speeds=speeds, depth_max=1e-2, intervals=intervals,
                        system_threshold=threshold, config={"name": "hand-built"},
                        config_hash="handbuilt")


def test_scenarios_follow_the_map(tmp_path):
    m = _lobed_map()
    results = {r["name"]: r for r in scenarios.make_bags(m, tmp_path)}
    sweep = results["speed_sweep"]["verdicts"]
    assert sweep.count("chatter") >= 2 and sweep[0] == "stable" and sweep[-1] == "stable"
    assert results["depth_step"]["verdicts"] == ["stable", "near_limit", "chatter", "stable"]
    assert results["high_speed"]["verdicts"] == ["stable", "near_threshold", "above_threshold",
                                                 "near_threshold", "stable"]
    for name in NAMES:
        assert rosbag2.open_bag(tmp_path / name).message_count == results[name]["messages"]


def test_high_speed_needs_a_threshold(tmp_path):
    with pytest.raises(BagError, match="no system instability threshold"):
        scenarios.make_bags(_lobed_map(threshold=None), tmp_path, names=("high_speed",))


# --------------------------------------------------------------------------- reader / writer
def _write_bag(path: Path, n: int = 2000, type_name: str = "std_msgs/msg/Float64",
               chunk_size: int = 4096) -> Path:
    """A bag as the node's recordings become one (McapRecorder with small chunks, then
    metadata.yaml); returns the .mcap file."""
    from chatter_monitor.recording.mcap_log import McapRecorder
    from chatter_monitor.recording.mcap_read import write_rosbag2_metadata

    rec = McapRecorder(path, prefix="b", chunk_size=chunk_size, chunk_interval_s=None,
                       clock_ns=lambda: 1_000_000_000_000)
    for i in range(n):
        t = 1_000_000_000_000 + i * 10_000_000
        rec.write("/spindle_speed", type_name,
                  {"data": 1000.0 + i if type_name.endswith("Float64") else str(i)}, t)
        if i % 10 == 0:
            rec.write("/depth_of_cut", "std_msgs/msg/Float64", {"data": 1e-3}, t + 5_000_000)
    rec.close()
    write_rosbag2_metadata(path)
    (mcap,) = rec.paths
    return mcap


def test_bag_writer_round_trip(tmp_path):
    """BagWriter (rosbags) -> BagReader, and the independent rosbags reader agrees."""
    from rosbags.rosbag2 import Reader

    with rosbag2.BagWriter(tmp_path / "w", custom_data={"k": "v"}) as bag:
        bag.add_topic("/spindle_speed", "std_msgs/msg/Float64",
                      (rosbag2.QosProfile(depth=1000, durability="transient_local"),))
        for i in range(50):
            bag.write("/spindle_speed", rosbag2.float64_cdr(1000.0 + i), 10**18 + i * 10**7)
    info = rosbag2.open_bag(tmp_path / "w")
    assert info.custom_data == {"k": "v"} and info.message_count == 50
    (q,) = info.topics["/spindle_speed"].offered_qos_profiles
    assert (q.depth, q.durability, q.reliability) == (1000, "transient_local", "reliable")
    assert info.topics["/spindle_speed"].type_description_hash == TYPE_HASHES[
        "std_msgs/msg/Float64"]
    msgs = list(rosbag2.BagReader(info).messages())
    assert [rosbag2.decode_float64(m.data) for m in msgs] == [1000.0 + i for i in range(50)]
    with Reader(tmp_path / "w") as reader:
        assert reader.message_count == 50
    with pytest.raises(BagError, match="already exists"):
        rosbag2.BagWriter(tmp_path / "w")


def test_writer_reader_round_trip(tmp_path):
    _write_bag(tmp_path / "b")
    reader = rosbag2.BagReader(tmp_path / "b")
    msgs = list(reader.messages())
    assert reader.stopped is None
    assert len(msgs) == 2200 == reader.info.message_count
    speeds = [rosbag2.decode_float64(m.data) for m in msgs if m.topic == "/spindle_speed"]
    assert speeds == [1000.0 + i for i in range(2000)]
    assert [m.log_time_ns for m in msgs] == sorted(m.log_time_ns for m in msgs)
    later = list(reader.messages(topics={"/depth_of_cut"},
                                 start_time_ns=reader.info.starting_time_ns + 10_000_000_000))
    assert len(later) == 100 and all(m.topic == "/depth_of_cut" for m in later)


def test_truncated_mcap_reads_up_to_last_complete_chunk(tmp_path):
    mcap = _write_bag(tmp_path / "b")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 6 // 10])
    reader = rosbag2.BagReader(tmp_path / "b")
    msgs = list(reader.messages())
    stop = reader.stopped
    assert stop is not None and 0 < len(msgs) < 2200
    assert stop.messages_read == len(msgs) and stop.offset <= len(data) * 6 // 10
    text = stop.describe(reader.info)
    assert "truncated" in text and f"of {len(data) * 6 // 10}" in text and "of 2200 messages" in text
    # every message read is intact
    speeds = [rosbag2.decode_float64(m.data) for m in msgs if m.topic == "/spindle_speed"]
    assert speeds == [1000.0 + i for i in range(len(speeds))]


def test_corrupt_chunk_stops_reading(tmp_path):
    from mcap.reader import make_reader

    mcap = _write_bag(tmp_path / "b")
    with open(mcap, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    assert len(chunks) > 3
    data = bytearray(mcap.read_bytes())
    at = chunks[2].chunk_start_offset + 9 + 60     # inside the third chunk's compressed records
    data[at:at + 32] = bytes(32)
    mcap.write_bytes(bytes(data))
    reader = rosbag2.BagReader(tmp_path / "b")
    msgs = list(reader.messages())
    assert reader.stopped is not None
    assert "corrupt" in reader.stopped.reason and reader.stopped.offset == chunks[2].chunk_start_offset
    assert 0 < len(msgs) < 2200


@pytest.mark.parametrize("damage, match", [
    ("nothing", "no such bag directory"),
    ("no_metadata", "no metadata.yaml"),
    ("bad_yaml", "invalid YAML"),
    ("no_info", "no rosbag2_bagfile_information"),
    ("missing_key", "missing key 'starting_time'"),
    ("sqlite", "storage 'sqlite3' is not supported"),
    ("missing_mcap", "storage file b_.*mcap listed in metadata.yaml is missing"),
    ("not_mcap", "not an MCAP file"),
    ("mcap_file", "is an MCAP file; give the bag directory"),
])
def test_damaged_bags_raise_bag_error(tmp_path, damage, match):
    bag = tmp_path / "b"
    mcap = _write_bag(bag, n=50)
    meta = bag / "metadata.yaml"
    target = bag
    if damage == "nothing":
        target = tmp_path / "nope"
    elif damage == "no_metadata":
        meta.unlink()
    elif damage == "bad_yaml":
        meta.write_text("rosbag2_bagfile_information: [unclosed\n")
    elif damage == "no_info":
        meta.write_text("something_else: 1\n")
    elif damage in ("missing_key", "sqlite"):
        doc = yaml.safe_load(meta.read_text())
        if damage == "missing_key":
            del doc["rosbag2_bagfile_information"]["starting_time"]
        else:
            doc["rosbag2_bagfile_information"]["storage_identifier"] = "sqlite3"
        meta.write_text(yaml.safe_dump(doc))
    elif damage == "missing_mcap":
        mcap.unlink()
    elif damage == "not_mcap":
        mcap.write_bytes(b"SQLite format 3\x00" + bytes(100))
    elif damage == "mcap_file":
        target = mcap
    with pytest.raises(BagError, match=match):
        list(rosbag2.BagReader(target).messages())


def test_schema_contradicting_metadata_is_an_error(tmp_path):
    _write_bag(tmp_path / "b", n=50, type_name="std_msgs/msg/String")
    meta = tmp_path / "b" / "metadata.yaml"
    meta.write_text(meta.read_text().replace("std_msgs/msg/String", "std_msgs/msg/Float64"))
    with pytest.raises(BagError, match="carries std_msgs/msg/String messages but metadata.yaml "
                                       "declares std_msgs/msg/Float64"):
        list(rosbag2.BagReader(tmp_path / "b").messages())


def test_require_topics(tmp_path):
    _write_bag(tmp_path / "b", n=20, type_name="std_msgs/msg/String")
    info = rosbag2.open_bag(tmp_path / "b")
    with pytest.raises(BagError, match="topic /spindle_speed has type std_msgs/msg/String, "
                                       "expected std_msgs/msg/Float64"):
        info.require_topics({"/spindle_speed": "std_msgs/msg/Float64"})
    with pytest.raises(BagError, match=r"bag has no topic /feed \(topics: /depth_of_cut, /spindle_speed\)"):
        info.require_topics({"/feed": "std_msgs/msg/Float64"})


def test_qos_from_older_metadata_versions():
    """Versions 4-8 stored offered_qos_profiles as a YAML string with enum numbers."""
    text = ("- history: 3\n  depth: 0\n  reliability: 2\n  durability: 2\n"
            "  deadline: {sec: 0, nsec: 0}\n  lifespan: {sec: 0, nsec: 0}\n  liveliness: 1\n"
            "  liveliness_lease_duration: {sec: 0, nsec: 0}\n  avoid_ros_namespace_conventions: false\n")
    (q,) = rosbag2.parse_qos_list(text, "test")
    assert (q.history, q.depth, q.reliability, q.durability, q.liveliness) == \
        ("unknown", 0, "best_effort", "volatile", "automatic")
    assert rosbag2.parse_qos_list("", "test") == []


def test_copy_of_bundled_bag_is_still_a_bag(tmp_path):
    shutil.copytree(BAGS / "depth_step", tmp_path / "renamed")
    info = rosbag2.open_bag(tmp_path / "renamed")
    assert info.files[0].name == "depth_step.mcap"
    assert sum(1 for _ in rosbag2.BagReader(info).messages()) == info.message_count


@pytest.mark.parametrize("name", NAMES)
def test_bundled_bag_opens_in_rerun(tmp_path, name):
    """Rerun's own MCAP loader (the ``rerun`` CLI shipped with rerun-sdk) reads the bags."""
    import subprocess
    import sys
    exe = Path(sys.executable).with_name("rerun")
    exe = exe if exe.exists() else shutil.which("rerun")
    if not exe:
        pytest.skip("no rerun CLI")
    mcap = BAGS / name / f"{name}.mcap"
    check = subprocess.run([str(exe), "mcap", "check", str(mcap)], capture_output=True, text=True,
                           timeout=60)
    assert check.returncode == 0, check.stderr
    rows = [line.split() for line in check.stdout.splitlines() if line.startswith("ok ")]
    assert sorted(r[-2] for r in rows) == ["/depth_of_cut", "/spindle_speed"], check.stdout
    rrd = tmp_path / f"{name}.rrd"
    convert = subprocess.run([str(exe), "mcap", "convert", str(mcap), "-o", str(rrd)],
                             capture_output=True, text=True, timeout=60)
    assert convert.returncode == 0 and rrd.stat().st_size > 10_000, convert.stderr


def _close(a, b, where: str, why: str) -> None:
    """Equal, floats (and strings that are floats) to 1e-9 relative -- the simulation's
    and numpy's last bits differ between CPUs; float32 arrays to float32 precision."""
    if isinstance(a, float) or isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-300), (where, a, b, why)
    elif isinstance(a, str) and isinstance(b, str) and a != b:
        try:
            fa, fb = float(a), float(b)
        except ValueError:
            raise AssertionError((where, a, b, why)) from None
        assert fa == pytest.approx(fb, rel=1e-9), (where, a, b, why)
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), (where, why)
        for k in a:
            _close(a[k], b[k], f"{where}.{k}", why)
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, (list, tuple)) and len(a) == len(b), (where, why)
        if a and all(isinstance(v, float) for v in a):
            x, y = np.asarray(a), np.asarray(b, dtype=float)
            assert np.allclose(x, y, rtol=1e-6, atol=1e-6 * float(np.abs(y).max())), (where, why)
        else:
            for i, (u, v) in enumerate(zip(a, b)):
                _close(u, v, f"{where}[{i}]", why)
    elif hasattr(a, "__slots__"):
        assert type(a).__name__ == type(b).__name__, (where, why)
        for k in a.__slots__:
            _close(getattr(a, k), getattr(b, k), f"{where}.{k}", why)
    else:
        assert a == b, (where, a, b, why)


def _same_mcap(made: Path, bundled: Path, why: str) -> None:
    """Same channels, schemas, stamps and metadata; each message the same bytes or, decoded,
    the same values (floats to 1e-9, float32 samples to float32 precision)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    def load(path):
        with open(path, "rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            msgs = [(c.topic, sch.name if sch else None, m.log_time, m.publish_time, m.data, d)
                    for sch, c, m, d in reader.iter_decoded_messages()]
            meta = [(r.name, dict(r.metadata)) for r in reader.iter_metadata()]
        return msgs, meta

    (ma, meta_a), (mb, meta_b) = load(made), load(bundled)
    assert len(ma) == len(mb), why
    _close(meta_a, meta_b, "metadata", why)
    for i, (x, y) in enumerate(zip(ma, mb)):
        assert x[:4] == y[:4], (i, x[:4], y[:4], why)
        if x[4] != y[4]:
            _close(x[5], y[5], f"{x[0]}#{i}", why)


def _same_metadata(made: Path, bundled: Path, why: str) -> None:
    _close(yaml.safe_load(made.read_text()), yaml.safe_load(bundled.read_text()), "metadata.yaml", why)
