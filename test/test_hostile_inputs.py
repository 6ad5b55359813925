"""Issue 13: the red-team cases that failed, one test each (the property-based versions
are in test_fuzz.py).  Every refusal: exit 2, one line naming the key or file, no
traceback, bounded time and memory (test/hostile.py)."""

from __future__ import annotations

import gzip
import json
import math
import os
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml

from chatter_monitor.core import yamlio
from chatter_monitor.core.errors import BagError, ChatterMonitorError, ConfigError, MapFileError
from chatter_monitor.model import config
from chatter_monitor.monitor import mapcache
from chatter_monitor.monitor.evaluation import ERROR, OK
from chatter_monitor.monitor.evaluator import Evaluator
from chatter_monitor.stability import map_integrity
from chatter_monitor.stability.stability_map import StabilityMap
from hostile import assert_refused, one_line_error, run_cli
from synthetic_maps import make_map

ROOT = Path(__file__).resolve().parents[1]
BAR = ROOT / "config" / "example2_sigma05.yaml"
LUMPED = ROOT / "config" / "example4_lumped.yaml"
BAGS = ROOT / "bags"
BUNDLED_MAP = BAGS / "stability_map.json.gz"


def alias_bomb(levels: int = 9, width: int = 10) -> str:
    """The issue's 470-byte config: name: *i over nine levels of ten aliases (10**9 nodes)."""
    lines = ["a: &a [" + ", ".join(["x"] * width) + "]"]
    for i in range(1, levels):
        prev, cur = chr(96 + i), chr(97 + i)
        lines.append(f"{cur}: &{cur} [" + ", ".join([f"*{prev}"] * width) + "]")
    lines.append(f"name: *{chr(96 + levels)}")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- configs
@pytest.mark.parametrize("text, fragment", [
    (alias_bomb(), "aliases expand the document to more than"),
    ("[" * 200_000, "nested deeper than"),
    ("modes: " + "9" * 5000 + "\n", "integer with 5000 digits"),
    ("modes: 3\nmodes: 4\n", "duplicate key 'modes'"),
    ("a: &a [*a]\n", "recursive"),
])
def test_hostile_yaml_config_is_one_line_exit_2(tmp_path, text, fragment):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    assert len(alias_bomb().encode()) < 470
    assert_refused(["lobes", p, "-o", tmp_path / "m.json"], str(p), fragment, max_seconds=5)


def test_bar_config_with_bomb_in_metadata_string_values(tmp_path):
    # a bomb below the size limit inside a valid config is still refused, the name is never printed
    p = tmp_path / "c.yaml"
    p.write_text(BAR.read_text() + "\n" + alias_bomb().replace("name:", "description:"))
    assert_refused(["lobes", p, "-o", tmp_path / "m.json"], "aliases expand")


@pytest.mark.parametrize("override, fragment", [
    ("bar.layup=[0]_10000000000", "bar.layup: more than 1000 plies"),
    ("cutting.Kt=1e300", "cutting.Kt: must be within the plausible range 1e+07 to 2e+10 Pa, got 1e+300"),
    ("map.speed_max_rad_s=1e300", "map.speed_max_rad_s: must be within the plausible range 1 to 1e+06 rad/s"),
    ("material.density=1e-300", "material.density: must be within the plausible range 100 to 25000 kg/m^3"),
    ("bar.length=1e300", "bar.length: must be within the plausible range 0.005 to 5 m"),
    ("modes=" + "9" * 5000, "modes: must be an integer, got '9999"),
    ("name=" + "x" * 5000, "name: longer than 200 characters"),
    ("map.speed_points=200000", "the map would take about"),
])
def test_absurd_values_are_refused_with_the_range(tmp_path, override, fragment):
    extra = ["--set", "modes=12"] if "speed_points" in override else []
    line = assert_refused(["lobes", BAR, *extra, "--set", override, "-o", tmp_path / "m.json"],
                          fragment, max_seconds=5)
    assert "9" * 100 not in line and "x" * 100 not in line      # values are shortened


def test_lumped_stiffness_1e_160_is_refused():
    raw = yaml.safe_load(LUMPED.read_text())
    raw["lumped"]["y"][0]["stiffness"] = 1e-160
    one_line_error(lambda: config.from_dict(raw), ConfigError,
                   "lumped.y[0].stiffness: must be within the plausible range 1 to 1e+13 N/m")


def test_2000_lumped_modes_are_refused():
    mode = {"frequency_hz": 389.0, "stiffness": 5.54e7, "damping_ratio": 0.04}
    one_line_error(lambda: config.from_dict({"lumped": {"y": [mode] * 2000, "z": [mode]}}),
                   ConfigError, "lumped.y: at most 50 entries, got 2000")


def test_undamped_bar_is_refused_up_front_with_both_keys(tmp_path):
    line = assert_refused(["lobes", BAR, "--set", "damping.internal=false", "--set",
                           "damping.external=false", "-o", tmp_path / "m.json"],
                          "damping.internal, damping.external: both false", max_seconds=5)
    assert "marginal" in line


def test_frf_csv_special_files_and_no_echo(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    secret = tmp_path / "secret.txt"
    secret.write_text("password=hunter2,alpha,beta\n")
    for target, fragment in (("/dev/zero", "not a regular file"), ("fifo", "not a regular file"),
                             ("secret.txt", "header must be")):
        p = tmp_path / f"c_{Path(target).name}.yaml"
        p.write_text(f"frf_csv: {target}\n")
        line = assert_refused(["lobes", p, "-o", tmp_path / "m.json"], "frf_csv:", fragment,
                              max_seconds=5)
        assert "hunter2" not in line
        if target != "/dev/zero":                      # relative to the config file
            assert str(tmp_path / target) in line


# --------------------------------------------------------------------------- simulate
@pytest.mark.parametrize("args, fragment", [
    (["--duration", "1e9"], "--duration: must be within 0 to 10 s"),
    (["--speed", "1e-6"], "--speed: must be within 1 to 1e+06 rad/s"),
    (["--speed", "nan"], "--speed"),
])
def test_simulate_limits(args, fragment):
    assert_refused(["simulate", LUMPED, "--speed-unit", "rad_s", "--depth-unit", "m", "--speed", "1000",
                    "--depth", "1e-4", "--quiet", *args],
                   fragment, max_seconds=5)


def test_timedomain_refuses_before_allocating():
    from chatter_monitor.stability.receptance import build_structure
    from chatter_monitor.stability.timedomain import simulate
    cfg = config.load(LUMPED)
    one_line_error(lambda: simulate(build_structure(cfg), cfg.cutting, 1e-6, [1e-4], duration=0.5),
                   ChatterMonitorError, "time steps", "exceed")


# --------------------------------------------------------------------------- maps
def _map_dict(m: StabilityMap | None = None) -> dict:
    return json.loads(json.dumps((m or make_map()).to_json_dict()))


def _write(path: Path, d: dict, *, rechecksum: bool) -> Path:
    if rechecksum:
        d[map_integrity.CHECKSUM_KEY] = map_integrity.canonical_checksum(d)
    path.write_text(json.dumps(d))
    return path


def test_bundled_map_loads_and_carries_its_checksum():
    m = StabilityMap.load(BUNDLED_MAP)
    d = json.loads(gzip.decompress(BUNDLED_MAP.read_bytes()))
    assert d[map_integrity.CHECKSUM_KEY] == map_integrity.canonical_checksum(d)
    assert m.speeds.size >= 2


# (edit, reason) -- each edit applied with a recomputed checksum, so the invariant
# check (not the checksum) must refuse it
EDITS = [
    (lambda d: d["speeds_rad_s"].__setitem__(3, float("nan")), "speeds_rad_s[3] must be finite"),
    (lambda d: d["speeds_rad_s"].__setitem__(3, d["speeds_rad_s"][2]), "increase strictly"),
    (lambda d: d["speeds_rad_s"].__setitem__(0, -5.0), "speeds_rad_s[0] must be > 0"),
    (lambda d: d.__setitem__("instability_threshold_rad_s", float("nan")), "instability_threshold_rad_s must be finite"),
    (lambda d: d.__setitem__("instability_threshold_rad_s", -1.0), "instability_threshold_rad_s must be > 0"),
    (lambda d: d.__setitem__("instability_threshold_rad_s", 0.0), "instability_threshold_rad_s must be > 0"),
    (lambda d: d.pop("instability_threshold_rad_s"), "instability_threshold_rad_s missing (null when absent)"),
    (lambda d: d["unstable_intervals_m"].__setitem__(0, [[0.004, 0.001]]), "inverted"),
    (lambda d: d["unstable_intervals_m"].__setitem__(0, [[float("nan"), 0.001]]), "must be finite"),
    (lambda d: d["unstable_intervals_m"].__setitem__(0, [[-0.001, 0.001]]), "must be >= 0"),
    (lambda d: d["unstable_intervals_m"].__setitem__(0, [[0.001, 0.02]]), "beyond depth_max_m"),
    (lambda d: d["unstable_intervals_m"].__setitem__(0, [[0.003, 0.004], [0.001, 0.002]]), "out of order"),
    (lambda d: d["unstable_intervals_m"].pop(), "interval lists for"),
    (lambda d: d.__setitem__("depth_max_m", float("inf")), "depth_max_m must be finite"),
    (lambda d: d.__setitem__("depth_max_m", "0.005"), "depth_max_m must be a number"),
    (lambda d: d.__setitem__("config", {"modes": 3}), "config_hash is not the hash of the embedded config"),
]


@pytest.mark.parametrize("edit, reason", EDITS)
def test_edited_map_is_refused_with_a_named_reason(tmp_path, edit, reason):
    d = _map_dict()
    edit(d)
    # the file may not even be JSON-compliant (NaN): written as Python's json writes it
    _write(tmp_path / "m.json", d, rechecksum=False)
    one_line_error(lambda: StabilityMap.load(tmp_path / "m.json"), MapFileError, "checksum mismatch")
    try:
        _write(tmp_path / "r.json", d, rechecksum=True)
    except ValueError:       # NaN cannot be in a canonical checksum: refused as above
        return
    one_line_error(lambda: StabilityMap.load(tmp_path / "r.json"), MapFileError, reason)


def test_bit_flips_and_missing_checksum_are_refused(tmp_path):
    d = _map_dict()
    text = json.dumps(d)
    at = text.index('"unstable_intervals_m"') + 40
    flipped = text[:at] + ("1" if text[at] != "1" else "2") + text[at + 1:]
    (tmp_path / "f.json").write_text(flipped)
    one_line_error(lambda: StabilityMap.load(tmp_path / "f.json"), MapFileError, "corrupt")
    del d[map_integrity.CHECKSUM_KEY]
    _write(tmp_path / "n.json", d, rechecksum=False)
    one_line_error(lambda: StabilityMap.load(tmp_path / "n.json"), MapFileError, "no integrity checksum")


def test_gzip_bomb_map_is_refused_at_the_cap(tmp_path):
    # 100 MiB of zeros (the cap is 64 MiB; reading stops there whatever the total, 5 GB included)
    comp = zlib.compressobj(1, zlib.DEFLATED, 31)
    chunk = b"\0" * (1 << 20)
    data = b"".join(comp.compress(chunk) for _ in range(100)) + comp.flush()
    (tmp_path / "bomb.json.gz").write_bytes(data)
    msg = one_line_error(lambda: StabilityMap.load(tmp_path / "bomb.json.gz"), MapFileError,
                         "decompresses to more than 64 MiB")
    assert len(msg) < 200


@pytest.mark.parametrize("content", [b"[" * 200_000, b'{"format": ' + b"9" * 5000 + b"}",
                                     b"\xff\xfe", b"{}"])
def test_unparseable_map_json_is_a_map_file_error(tmp_path, content):
    (tmp_path / "m.json").write_bytes(content)
    one_line_error(lambda: StabilityMap.load(tmp_path / "m.json"), MapFileError, str(tmp_path))


def test_map_from_a_fifo_is_refused(tmp_path):
    os.mkfifo(tmp_path / "m.json")
    one_line_error(lambda: StabilityMap.load(tmp_path / "m.json"), MapFileError, "not a regular file")


@pytest.mark.parametrize("damage", ["deep", "nan_threshold", "flip", "bomb", "empty"])
def test_corrupt_cache_is_recomputed_for_every_kind_of_damage(tmp_path, monkeypatch, damage):
    cache = tmp_path / "cache.json"
    if damage == "deep":
        cache.write_bytes(b"[" * 200_000)
    elif damage == "nan_threshold":
        d = _map_dict()
        d["instability_threshold_rad_s"] = float("nan")
        cache.write_text(json.dumps(d))
    elif damage == "flip":
        cache.write_text(json.dumps(_map_dict()).replace("0.001", "0.002", 1))
    elif damage == "bomb":
        cache = tmp_path / "cache.json.gz"
        comp = zlib.compressobj(1, zlib.DEFLATED, 31)
        cache.write_bytes(b"".join(comp.compress(b"\0" * (1 << 20)) for _ in range(70)) + comp.flush())
    else:
        cache.write_bytes(b"")
    computed = []

    def fake(cfg, progress):
        computed.append(cfg.hash())
        m = make_map()
        m.config_hash = cfg.hash()
        return m
    monkeypatch.setattr(mapcache, "_compute", fake)
    notes = []
    m = mapcache.load_or_compute(cache, LUMPED, log=notes.append)
    assert computed == [config.load(LUMPED).hash()] and m.speeds.size == 20
    assert StabilityMap.load(cache).config_hash == computed[0]       # rewritten, and valid
    assert any("computing it from" in n for n in notes), notes


def test_evaluate_bag_refuses_a_nan_map_before_recording(tmp_path):
    d = _map_dict(StabilityMap.load(BUNDLED_MAP))
    d["instability_threshold_rad_s"] = float("nan")
    (tmp_path / "m.json").write_text(json.dumps(d))
    assert_refused(["evaluate-bag", BAGS / "depth_step", "--map", tmp_path / "m.json",
                    "--mcap", tmp_path / "o.mcap"], "corrupt stability map")
    assert not (tmp_path / "o.mcap").exists()


# --------------------------------------------------------------------------- units
def test_depth_in_m_to_a_mm_setting_is_not_green():
    r = run_cli(["evaluate-bag", BAGS / "depth_step", "--map", BUNDLED_MAP, "--depth-unit", "mm",
                 "--json"])
    assert r.rc == 0, r.stderr
    doc = json.loads(r.stdout)
    verdicts = {t["verdict"] for t in doc["transitions"]}
    assert verdicts == {"invalid_input"}, verdicts
    assert all("depth_unit is probably wrong (set to mm; the topic looks like m)" in t["message"]
               for t in doc["transitions"])


def test_every_map_depth_sent_in_m_to_a_mm_node_is_caught():
    m = make_map()
    ev = Evaluator(m, input_units=("rad_s", "mm"))
    for depth in np.geomspace(1e-6, m.depth_max, 40):       # true depths on the map, m
        e = ev.evaluate(1100.0, depth * 1e-3)                 # the number read as mm
        assert e.verdict == "invalid_input" and "depth_unit" in e.message, (depth, e.message)


def test_rpm_to_a_rad_s_node_with_spindle_limits_is_caught():
    m = make_map()
    spindle_max = 2000.0 / 1.2                                # rad/s (~15900 rpm)
    ev = Evaluator(m, input_units=("rad_s", "m"), spindle_max_rad_s=spindle_max)
    truth = Evaluator(m, spindle_max_rad_s=spindle_max)
    for omega in np.linspace(1.1 * 1.1 * spindle_max / 9.549, spindle_max, 30):
        rpm = omega * 60 / (2 * math.pi)
        if rpm > m.speeds[-1]:                                # off the map anyway: invalid
            continue
        e = ev.evaluate(rpm, 0.5e-3)
        assert e.level >= truth.evaluate(omega, 0.5e-3).level
        assert e.verdict == "invalid_input" and "speed_unit is probably wrong" in e.message


def test_plausible_inputs_keep_their_verdicts():
    ev = Evaluator(make_map(), input_units=("rad_s", "m"))
    assert ev.evaluate(1100.0, 2e-3).level == OK
    assert ev.evaluate(500.0, 2e-3).level == ERROR and ev.evaluate(500.0, 2e-3).verdict == "chatter"
    assert ev.evaluate(1100.0, 0.0).level == OK                 # not cutting is not implausible


# --------------------------------------------------------------------------- bags
def _bag_copy(tmp_path, name="depth_step") -> Path:
    import shutil
    dst = tmp_path / name
    shutil.copytree(BAGS / name, dst)
    return dst


@pytest.mark.parametrize("edit, fragment", [
    (lambda info: info.__setitem__("custom_data", "abc"), "custom_data must be a mapping of strings"),
    (lambda info: info.__setitem__("relative_file_paths", 5), "relative_file_paths must be a list"),
    (lambda info: info.__setitem__("message_count", "many"), "message_count must be an integer"),
    (lambda info: info.__setitem__("topics_with_message_count", {"a": 1}), "topics_with_message_count must be a list"),
])
def test_metadata_fields_of_the_wrong_type(tmp_path, edit, fragment):
    bag = _bag_copy(tmp_path)
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())
    edit(doc["rosbag2_bagfile_information"])
    (bag / "metadata.yaml").write_text(yaml.safe_dump(doc))
    assert_refused(["evaluate-bag", bag, "--map", BUNDLED_MAP], "metadata.yaml", fragment)


@pytest.mark.parametrize("text, fragment", [
    (alias_bomb(), "aliases expand"), ("[" * 200_000, "nested deeper"),
    ("rosbag2_bagfile_information: {version: 9}\nrosbag2_bagfile_information: {}\n", "duplicate key"),
])
def test_hostile_metadata_yaml(tmp_path, text, fragment):
    bag = _bag_copy(tmp_path)
    (bag / "metadata.yaml").write_text(text)
    assert_refused(["evaluate-bag", bag, "--map", BUNDLED_MAP], "corrupt metadata", fragment)


def test_float64_channel_carrying_string_data(tmp_path):
    from chatter_monitor.bags.rosbag2 import BagWriter, float64_cdr, string_cdr
    with BagWriter(tmp_path / "b") as bag:
        bag.add_topic("/spindle_speed", "std_msgs/msg/Float64")
        bag.add_topic("/depth_of_cut", "std_msgs/msg/Float64")
        for i in range(10):
            t = 1_700_000_000_000_000_000 + i * 10_000_000
            bag.write("/depth_of_cut", float64_cdr(1e-4), t)
            bag.write("/spindle_speed", string_cdr("fast as you can"), t + 1)
    assert_refused(["evaluate-bag", tmp_path / "b", "--map", BUNDLED_MAP],
                   "/spindle_speed", "is not a std_msgs/msg/Float64")


def _chunked_mcap(tmp_path) -> tuple[Path, list]:
    from mcap.reader import make_reader
    from test_bags import _write_bag
    mcap = _write_bag(tmp_path / "b", n=300, chunk_size=1024)
    with open(mcap, "rb") as fh:
        return mcap, make_reader(fh).get_summary().chunk_indexes


def test_mcap_chunk_claiming_1_gib_is_refused_at_once(tmp_path):
    from chatter_monitor.bags.rosbag2 import BagReader
    mcap, chunks = _chunked_mcap(tmp_path)
    data = bytearray(mcap.read_bytes())
    at = chunks[1].chunk_start_offset + 1 + 8 + 16                # uncompressed_size field
    data[at:at + 8] = struct.pack("<Q", 1 << 30)
    mcap.write_bytes(bytes(data))
    assert mcap.stat().st_size < 200_000
    reader = BagReader(tmp_path / "b")
    msgs = list(reader.messages())
    assert reader.stopped is not None and "more than the 64 MiB allowed" in reader.stopped.reason
    assert 0 < len(msgs) < 400


def test_zstd_frame_claiming_more_than_the_cap_is_not_decompressed():
    import zstandard
    from mcap.records import Chunk
    from chatter_monitor.recording.mcap_read import ChunkTooLarge, chunk_records
    import io as _io
    buf = _io.BytesIO()
    with zstandard.ZstdCompressor(level=1).stream_writer(buf, size=256 << 20, closefd=False) as w:
        block = b"\0" * (1 << 20)
        for _ in range(256):
            w.write(block)
    frame = buf.getvalue()
    assert zstandard.frame_content_size(frame) == 256 << 20 and len(frame) < 100_000
    chunk = Chunk(compression="zstd", data=frame, message_start_time=0, message_end_time=0,
                  uncompressed_crc=0, uncompressed_size=1000)      # the chunk header lies
    one_line_error(lambda: chunk_records(chunk), ChunkTooLarge, "268435456 bytes")


# --------------------------------------------------------------------------- other CLI
@pytest.mark.parametrize("argv, fragment", [
    (["replay", BAGS / "depth_step", "--rate", "1e-300"], "--rate: rate must be within 0.01 to 100"),
    (["replay", BAGS / "depth_step", "--remap", "/spindle_speed:=/bad name!"],
     "--remap: invalid topic name '/bad name!'"),
    (["demo", "--out", "/proc/nope"], "--out /proc/nope: cannot create or write"),
    (["demo", "--rate", "1e-300", "--out", "/proc/nope"], "--rate: must be within 0.01 to 100"),
])
def test_named_cli_errors(argv, fragment):
    assert_refused(argv, fragment, max_seconds=5)


def test_duplicate_yaml_keys_are_errors():
    one_line_error(lambda: yamlio.loads("bar: {length: 0.6, length: 0.7}\n"), ConfigError,
                   "duplicate key 'length'")
    assert yamlio.loads("base: &b {x: 1}\nd:\n  <<: *b\n  x: 2\n")["d"] == {"x": 2}   # merge keys


@pytest.mark.parametrize("text, fragment", [
    ("bar: {length: 1:30}\n", "'1:30' is a base-60 number in YAML 1.1 (it would load as 90)"),
    ("a: -2:00.5\n", "'-2:00.5' is a base-60 number in YAML 1.1 (it would load as -120.5)"),
    ("a: 0x" + "f" * 300 + "\n", "integer with 302 digits"),
])
def test_yaml_numbers_that_would_load_as_other_numbers_are_errors(text, fragment):
    """YAML 1.1 reads 1:30 as 90 (an exit angle "1:30" loaded as 90 degrees), and a hex
    integer's digits were not counted (0xfff... overflowed a float later); a quoted
    "1:30" stays a string."""
    one_line_error(lambda: yamlio.loads(text), ConfigError, fragment)
    assert yamlio.loads('a: "1:30"\n') == {"a": "1:30"}
    assert yamlio.loads("a: 0x1f\n") == {"a": 31}


def test_bag_metadata_errors_are_bag_errors(tmp_path):
    from chatter_monitor.bags.rosbag2 import open_bag
    bag = _bag_copy(tmp_path)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: " + "9" * 5000 + "}\n")
    one_line_error(lambda: open_bag(bag), BagError, "integer with 5000 digits")


def test_readme_config_table_is_the_schema():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start, end = "<!-- config-table:start -->\n", "\n<!-- config-table:end -->"
    assert start in text and end in text
    got = text.split(start, 1)[1].split(end, 1)[0]
    assert got == config.markdown_table(), (
        "README configuration table is out of date; regenerate it with\n"
        "  python -c 'from chatter_monitor.model import config; print(config.markdown_table())'")


def test_settings_bound_strings_and_numbers():
    from chatter_monitor.monitor.settings import validate_value
    msg = one_line_error(lambda: validate_value("hardware_id", "x" * 1_000_000), ConfigError,
                         "hardware_id: longer than 256 characters")
    assert len(msg) < 200
    one_line_error(lambda: validate_value("warn_margin", 10 ** 400), ConfigError, "warn_margin: must be in")
    assert validate_value("hardware_id", "spindle-1") == "spindle-1"


# --------------------------------------------------------------------------- outputs over inputs
def test_a_command_never_writes_over_what_it_reads(tmp_path):
    """lobes -o CONFIG turned the configuration into a map, analyze --campbell CONFIG into
    CSV, evaluate-bag --mcap BAG/x.mcap replaced the bag's own recording: each is refused
    and the input is left as it was."""
    import shutil
    cfg = tmp_path / "bar.yaml"
    shutil.copy(BAR, cfg)
    before = cfg.read_bytes()
    assert_refused(["lobes", cfg, "-o", cfg], "-o/--output", "a map is written as .json")
    assert_refused(["lobes", cfg, "-o", tmp_path / "map.png"], "a map is written as .json or .json.gz")
    copy = tmp_path / "bar.json"
    shutil.copy(BAR, copy)
    assert_refused(["lobes", copy, "-o", copy], "would write over the input")
    assert_refused(["analyze", cfg, "--campbell", cfg], "--campbell", "would write over the input")
    assert cfg.read_bytes() == before
    bag = _bag_copy(tmp_path)
    files = {p.name: p.read_bytes() for p in bag.iterdir()}
    map_path = BAGS / "stability_map.json.gz"
    assert_refused(["evaluate-bag", bag, "--map", map_path, "--mcap", bag / "depth_step.mcap"],
                   "--mcap", "would write")
    assert_refused(["evaluate-bag", bag, "--map", map_path, "--mcap", bag / "other.mcap"],
                   "would write into the input directory")
    assert_refused(["evaluate-bag", bag, "--map", map_path, "--speed-topic", "/depth_of_cut"],
                   "--speed-topic / --depth-topic: both are /depth_of_cut")
    assert_refused(["evaluate-bag", bag, "--map", map_path, "--hardware-id", "x" * 300],
                   "--hardware-id: longer than 256 characters")
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == files


def test_a_bag_with_nothing_readable_is_an_error(tmp_path):
    """A recording truncated inside its first record: exit 2 naming the file, for
    evaluate-bag and plot --bag (before: a warning, "0 evaluations" or "operating points 0",
    and exit 0); one truncated later is evaluated and drawn as far as it can be read, with
    a warning."""
    bag = _bag_copy(tmp_path)
    mcap = bag / "depth_step.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[:100])
    assert_refused(["evaluate-bag", bag, "--map", BAGS / "stability_map.json.gz"],
                   "depth_step.mcap", "nothing could be evaluated")
    assert_refused(["plot", BAGS / "stability_map.json.gz", "-o", tmp_path / "p.png", "--bag", bag],
                   "depth_step.mcap", "no operating point could be read")
    mcap.write_bytes(data[:len(data) // 2])
    r = run_cli(["evaluate-bag", bag, "--map", BAGS / "stability_map.json.gz"])
    assert r.rc == 0 and "evaluated what was readable" in r.stderr
    r = run_cli(["plot", BAGS / "stability_map.json.gz", "-o", tmp_path / "p.png", "--bag", bag])
    assert r.rc == 0 and "drew what was readable" in r.stderr and (tmp_path / "p.png").is_file()


@pytest.mark.parametrize("extra, fragment", [
    (["--margin", "2"], "--margin: must be in [0, 0.9], got 2"),
    (["--threshold-fraction", "5"], "--threshold-fraction: must be in [0.1, 1], got 5"),
    (["--spindle-min-rpm", "20000", "--spindle-max-rpm", "1000"],
     "--spindle-max-rpm: must be above --spindle-min-rpm, got 1000 rpm <= 20000 rpm"),
    (["--spindle-min-rpm", "1e300"], "--spindle-min-rpm: must be a speed in [0, 1e6] rpm, got 1e+300"),
    (["--depth", "0.00001"], "--depth-unit is probably wrong (set to m"),
])
def test_check_names_its_own_flags(extra, fragment):
    """check's errors name check's flags as typed (it said warn_margin, spindle_max_rpm in
    rad/s, "the depth_unit setting (is the topic in m?)")."""
    argv = ["check", BAGS / "stability_map.json.gz", "--speed", "1500", "--depth", "0.00003"]
    line = assert_refused(argv + extra, fragment)
    assert "warn_margin" not in line and "topic" not in line
