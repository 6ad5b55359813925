"""Property-based fuzzing of every parser a careless or hostile input reaches (issue 13).

Classes covered (README "Hostile input"): YAML text; configuration values and whole
documents; stability-map files (value edits, byte damage, invariant edits with a
recomputed checksum); bag metadata.yaml fields; MCAP byte damage; Float64 CDR payloads;
node inputs (evaluator values, unit confusion, JointState messages, settings).

Each property asserts: a refusal is the module's error class with ONE bounded line
(no other exception, so no traceback at the command line, whose exit status 2 is
checked in test_hostile_inputs.py), bounded time (a 10 s deadline per example: a bomb or
hang exceeds it by orders of magnitude, a loaded machine does not) and, for maps
and inputs, never a less severe verdict than the undamaged case.  Derandomized (the
same examples on every run, no example database written): 300 examples per property
(100 for MCAP damage), about 15 s on the 2-core CI machine.
"""

from __future__ import annotations

import copy
import gzip
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chatter_monitor.bags import rosbag2
from chatter_monitor.core import yamlio
from chatter_monitor.core.errors import BagError, ConfigError, MapFileError
from chatter_monitor.core.jsonio import clean_json
from chatter_monitor.model import config
from chatter_monitor.monitor.evaluation import ERROR
from chatter_monitor.monitor.evaluator import Evaluator
from chatter_monitor.monitor.settings import SETTINGS, validate_value
from chatter_monitor.stability import map_integrity
from chatter_monitor.stability.stability_map import StabilityMap
from synthetic_maps import make_map

ROOT = Path(__file__).resolve().parents[1]
FUZZ = settings(derandomize=True, database=None, deadline=10_000, max_examples=300,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                       HealthCheck.data_too_large])
MAX_MESSAGE = 1000


def one_line(exc: BaseException) -> str:
    msg = str(exc)
    assert "\n" not in msg and 0 < len(msg) < MAX_MESSAGE, msg[:300]
    return msg


# ---------------------------------------------------------------------------- values
HOSTILE_FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 5e-324, 1e-300, 1e-160, 1e300, 1.7976931348623157e308, -1.0]),
)
HOSTILE_SCALARS = st.one_of(
    HOSTILE_FLOATS,
    st.integers(min_value=-(10 ** 40), max_value=10 ** 40),
    st.sampled_from([10 ** 400, -(10 ** 400), True, False, None, "", "abc", "1e3", "x" * 5000,
                     "[0]_10000000000", "[±0]_8", "\n\n", "*a"]),
    st.text(max_size=30),
)
JSONISH = st.recursive(HOSTILE_SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=12), inner, max_size=4)),
    max_leaves=12)

BASE = yamlio.load_file(ROOT / "config" / "example2_sigma05.yaml")
KEYS = [row[0].replace("[]", "") for row in config.schema_rows()] + [
    "bar", "map", "cutting", "material.sdc", "lumped", "spindle", "nonsense", "bar.nonsense"]


def _set(doc: dict, dotted: str, value) -> None:
    node = doc
    parts = dotted.split(".")
    for p in parts[:-1]:
        if not isinstance(node.get(p), dict):
            node[p] = {}
        node = node[p]
    node[parts[-1]] = value


# ---------------------------------------------------------------------------- YAML / config
YAML_ALPHABET = st.sampled_from(list("[]{}:,-&*!|>'\"#%@` \n\t0123456789.eE+abcxyz<="))


@FUZZ
@given(st.one_of(st.text(YAML_ALPHABET, max_size=200), st.text(max_size=100)))
def test_yaml_text_parses_or_is_one_config_error(text):
    try:
        yamlio.loads(text, source="fuzz.yaml")
    except ConfigError as exc:
        assert one_line(exc).startswith("fuzz.yaml")


@FUZZ
@given(st.sampled_from(KEYS), JSONISH)
def test_any_value_for_any_key_validates_or_names_the_key(key, value):
    doc = copy.deepcopy(BASE)
    _set(doc, key, value)
    try:
        cfg = config.from_dict(doc)
    except ConfigError as exc:
        msg = one_line(exc)
        assert msg.split(":")[0].split(".")[0].split("[")[0] in (key.split(".")[0], "config"), (key, msg)
        return
    # accepted: the schema round trip is exact and the hash stable
    assert config.reconstruct(cfg.to_dict()) == cfg
    assert config.reconstruct(cfg.to_dict()).hash() == cfg.hash()


@FUZZ
@given(JSONISH)
def test_any_document_validates_or_is_one_config_error(doc):
    try:
        config.validate(doc)
    except ConfigError as exc:
        one_line(exc)


@FUZZ
@given(st.lists(st.text(st.sampled_from(list("abcmodes.=[]_0123456789e-")), max_size=30), max_size=4))
def test_set_overrides_never_crash(items):
    try:
        config.from_dict(BASE, items)
    except ConfigError as exc:
        one_line(exc)


# ---------------------------------------------------------------------------- maps
MAP = make_map()
MAP_DICT = json.loads(json.dumps(MAP.to_json_dict()))
GRID = [(float(s), float(d)) for s in np.linspace(50.0, 2100.0, 23)
        for d in (0.0, 0.3e-3, 0.9e-3, 2e-3, 3.5e-3, 4.9e-3, 6e-3)]
BASELINE = [Evaluator(MAP).evaluate(s, d).level for s, d in GRID]


def _numbers(d, path=()):
    """Paths to every number in the map content (not the checksum)."""
    if isinstance(d, dict):
        for k, v in d.items():
            if k != map_integrity.CHECKSUM_KEY:
                yield from _numbers(v, path + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _numbers(v, path + (i,))
    elif isinstance(d, (int, float)) and not isinstance(d, bool):
        yield path


NUMBER_PATHS = list(_numbers(MAP_DICT))


def _put(d, path, value):
    node = d
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


def _never_less_severe(stability_map: StabilityMap) -> None:
    ev = Evaluator(stability_map)
    for (s, d), base in zip(GRID, BASELINE):
        assert ev.evaluate(s, d).level >= base, (s, d)


@FUZZ
@given(st.sampled_from(NUMBER_PATHS), JSONISH)
def test_edited_map_numbers_are_refused(tmp_path_factory, path, value):
    d = copy.deepcopy(MAP_DICT)
    _put(d, path, value)
    p = tmp_path_factory.mktemp("m") / "m.json"
    p.write_text(json.dumps(d, default=str))
    try:
        m = StabilityMap.load(p)
    except MapFileError as exc:
        one_line(exc)
        return
    _never_less_severe(m)            # only an edit that changed nothing gets here


INVALID_NUMBERS = st.sampled_from([-1.0, -1e-9, 1e3, 1e300, 5e-324 * -1])


@FUZZ
@given(st.integers(0, len(MAP_DICT["unstable_intervals_m"]) - 1), st.integers(0, 1), INVALID_NUMBERS,
       st.booleans())
def test_invalid_intervals_are_refused_even_with_a_valid_checksum(tmp_path_factory, i, j, value, swap):
    d = copy.deepcopy(MAP_DICT)
    ivs = d["unstable_intervals_m"][i]
    if swap:
        ivs[0] = [ivs[0][1] + 1e-4, ivs[0][0]]                    # inverted
    else:
        ivs[0][j] = value                                         # negative or beyond depth_max
    d[map_integrity.CHECKSUM_KEY] = map_integrity.canonical_checksum(d)
    p = tmp_path_factory.mktemp("m") / "m.json"
    p.write_text(json.dumps(d))
    with pytest.raises(MapFileError) as info:
        StabilityMap.load(p)
    one_line(info.value)


@FUZZ
@given(st.sampled_from(["instability_threshold_rad_s", "critical_speed_rad_s", "depth_max_m",
                        "critical_depth_m"]),
       st.sampled_from([0.0, -1.0, -1e300, "5000", [1.0], {}, True]))
def test_bad_thresholds_are_refused_even_with_a_valid_checksum(tmp_path_factory, key, value):
    d = copy.deepcopy(MAP_DICT)
    d[key] = value
    d[map_integrity.CHECKSUM_KEY] = map_integrity.canonical_checksum(d)
    p = tmp_path_factory.mktemp("m") / "m.json"
    p.write_text(json.dumps(d))
    with pytest.raises(MapFileError) as info:
        StabilityMap.load(p)
    one_line(info.value)


MAP_BYTES = json.dumps(MAP_DICT).encode()
MAP_GZ = gzip.compress(MAP_BYTES, mtime=0)


@FUZZ
@given(st.booleans(), st.lists(st.tuples(st.floats(0, 1), st.integers(0, 255)), min_size=1, max_size=6),
       st.floats(0.05, 1.0))
def test_damaged_map_bytes_are_refused_or_harmless(tmp_path_factory, gz, flips, keep):
    data = bytearray(MAP_GZ if gz else MAP_BYTES)
    for where, byte in flips:
        data[min(int(where * len(data)), len(data) - 1)] = byte
    data = data[:max(1, int(keep * len(data)))]
    p = tmp_path_factory.mktemp("m") / ("m.json.gz" if gz else "m.json")
    p.write_bytes(bytes(data))
    try:
        m = StabilityMap.load(p)
    except MapFileError as exc:
        one_line(exc)
        return
    _never_less_severe(m)


# ---------------------------------------------------------------------------- node inputs
INPUTS = st.one_of(HOSTILE_FLOATS, st.floats(0, 3000), st.floats(0, 0.01))


@FUZZ
@given(INPUTS, INPUTS, st.sampled_from(["rad_s", "rpm"]), st.sampled_from(["m", "mm"]))
def test_evaluator_answers_every_input_in_one_line(speed, depth, su, du):
    ev = Evaluator(MAP, input_units=(su, du), spindle_max_rad_s=1900.0)
    e = ev.evaluate(speed, depth)
    assert "\n" not in e.message and len(e.message) < MAX_MESSAGE
    json.dumps(clean_json(e.to_dict()), allow_nan=False)
    if not (math.isfinite(speed) and math.isfinite(depth)) or speed < 0 or depth < 0:
        assert e.level == ERROR


@FUZZ
@given(st.floats(150.0, 1950.0), st.floats(1e-6, 5e-3))
def test_depth_in_m_on_a_mm_node_is_never_less_severe(speed, depth):
    truth = Evaluator(MAP).evaluate(speed, depth)
    confused = Evaluator(MAP, input_units=("rad_s", "mm")).evaluate(speed, depth * 1e-3)
    assert confused.level >= truth.level
    assert confused.verdict == "invalid_input" and "depth_unit" in confused.message


@FUZZ
@given(st.floats(1.1 * 1.1 * 1900.0 / 9.5493, 1900.0), st.floats(0.0, 5e-3))
def test_rpm_on_a_rad_s_node_is_never_less_severe(omega, depth):
    truth = Evaluator(MAP, spindle_max_rad_s=1900.0).evaluate(omega, depth)
    confused = Evaluator(MAP, input_units=("rad_s", "m"), spindle_max_rad_s=1900.0).evaluate(
        omega * 60.0 / (2.0 * math.pi), depth)
    assert confused.level >= truth.level


@FUZZ
@given(st.floats(100.0, 2000.0), st.floats(0.0, 5e-3), st.sampled_from([math.nan, math.inf, -math.inf,
                                                                         -1.0]), st.booleans())
def test_damaged_input_is_never_less_severe(speed, depth, bad, which):
    ev = Evaluator(MAP)
    base = ev.evaluate(speed, depth).level
    ev.reset()
    e = ev.evaluate(bad, depth) if which else ev.evaluate(speed, bad)
    assert e.level >= base and e.level == ERROR


@FUZZ
@given(st.sampled_from([s.name for s in SETTINGS]), JSONISH)
def test_settings_validate_or_name_the_setting(name, value):
    try:
        validate_value(name, value)
    except ConfigError as exc:
        assert name in one_line(exc)


JOINT = st.builds(lambda names, vel: type("JointState", (), {"name": names, "velocity": vel})(),
                  st.lists(st.text(max_size=300), max_size=300), st.lists(HOSTILE_FLOATS, max_size=5))


@FUZZ
@given(JOINT)
def test_joint_state_speed_is_a_float_or_one_bounded_input_error(msg):
    input_types = pytest.importorskip("chatter_monitor.ros.input_types")
    extract = input_types.speed_extractor(input_types.SPEED_TYPES["joint_state"], "spindle")
    try:
        assert isinstance(extract(msg), float)
    except input_types.InputError as exc:
        one_line(exc)


# ---------------------------------------------------------------------------- bags
BAG = ROOT / "bags" / "depth_step"
META = yaml.safe_load((BAG / "metadata.yaml").read_text())
META_FIELDS = list(META["rosbag2_bagfile_information"]) + ["nonsense"]


@pytest.fixture(scope="module")
def bag_copy(tmp_path_factory):
    dst = tmp_path_factory.mktemp("bag") / "b"
    shutil.copytree(BAG, dst)
    return dst


@FUZZ
@given(st.sampled_from(META_FIELDS), JSONISH)
def test_metadata_fields_open_or_are_one_bag_error(bag_copy, field, value):
    doc = copy.deepcopy(META)
    doc["rosbag2_bagfile_information"][field] = value
    (bag_copy / "metadata.yaml").write_text(yaml.safe_dump(doc))
    try:
        rosbag2.open_bag(bag_copy)
    except BagError as exc:
        one_line(exc)


@FUZZ
@given(st.binary(max_size=40))
def test_float64_payload_is_a_float_or_one_bag_error(data):
    try:
        value = rosbag2.decode_float64(data, "/spindle_speed")
    except BagError as exc:
        one_line(exc)
    else:
        assert len(data) == 12 and isinstance(value, float)


@pytest.fixture(scope="module")
def small_bag(tmp_path_factory):
    from test_bags import _write_bag
    path = tmp_path_factory.mktemp("mcap") / "b"
    mcap = _write_bag(path, n=200, chunk_size=512)
    return path, mcap, mcap.read_bytes()


@settings(FUZZ, max_examples=100)
@given(st.lists(st.tuples(st.floats(0, 1), st.integers(0, 255)), min_size=1, max_size=8),
       st.floats(0.02, 1.0))
def test_damaged_mcap_reads_up_to_the_damage_or_is_one_bag_error(small_bag, flips, keep):
    path, mcap, original = small_bag
    data = bytearray(original)
    for where, byte in flips:
        data[min(int(where * len(data)), len(data) - 1)] = byte
    mcap.write_bytes(bytes(data[:max(8, int(keep * len(data)))]))
    try:
        reader = rosbag2.BagReader(path)
        msgs = list(reader.messages())
    except BagError as exc:
        one_line(exc)
        return
    finally:
        mcap.write_bytes(original)
    assert len(msgs) <= 220
    if reader.stopped is not None:
        assert "\n" not in reader.stopped.reason and len(reader.stopped.reason) < MAX_MESSAGE
