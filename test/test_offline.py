"""``chatter-monitor evaluate-bag``: offline evaluation of bags (no ROS needed)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from chatter_monitor import cli
from chatter_monitor.bags import offline
from chatter_monitor.bags import rosbag2
from chatter_monitor.monitor.evaluator import Evaluator
from chatter_monitor.stability.stability_map import StabilityMap

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"
MAP = BAGS / "stability_map.json.gz"
NAMES = ("speed_sweep", "depth_step", "high_speed")


def run_cli(capsys, *argv):
    status = cli.main(list(map(str, argv)))
    out, err = capsys.readouterr()
    return status, out, err


@pytest.mark.parametrize("name", NAMES)
def test_evaluate_bag_reports_the_expected_transitions(capsys, name):
    status, out, err = run_cli(capsys, "evaluate-bag", BAGS / name, "--map", MAP, "--json")
    assert status == 0, err
    doc = json.loads(out)
    verdicts = [t["verdict"] for t in doc["transitions"]]
    expected = rosbag2.open_bag(BAGS / name).custom_data["chatter_monitor.expected_verdicts"].split()
    assert verdicts == expected
    assert doc["truncated"] is None
    assert doc["evaluations"] == rosbag2.open_bag(BAGS / name).message_count
    first = doc["transitions"][0]
    assert first["verdict"] == "stable" and first["time_s"] < 0.1
    for t in doc["transitions"]:
        assert t["spindle_speed_rad_s"] > 0 and t["depth_of_cut_m"] > 0 and t["limit_depth_m"] > 0
        if t["level"] in (1, 2):
            assert t["recommended_spindle_speed_rad_s"] is not None


def test_evaluate_bag_table(capsys):
    status, out, err = run_cli(capsys, "evaluate-bag", BAGS / "depth_step", "--map", MAP)
    assert status == 0, err
    lines = out.splitlines()
    assert "4 verdict transitions" in lines[0]
    # display units (rpm, mm by default), named in the column heads
    assert lines[1].split() == ["time_s", "verdict", "speed_rpm", "depth_mm", "limit_mm",
                                "recommended_rpm"]
    assert [line.split()[1] for line in lines[2:]] == ["stable", "near_limit", "chatter", "stable"]
    assert float(lines[4].split()[0]) == pytest.approx(6.0, abs=0.2)   # the step into chatter


def test_evaluate_bag_writes_the_node_recordings(capsys, tmp_path):
    from chatter_monitor.recording.mcap_read import read_messages
    mcap, rrd = tmp_path / "o" / "eval.mcap", tmp_path / "o" / "eval.rrd"
    (tmp_path / "o").mkdir()
    status, out, err = run_cli(capsys, "evaluate-bag", BAGS / "high_speed", "--map", MAP,
                               "--mcap", mcap, "--rrd", rrd, "--json")
    assert status == 0, err
    doc = json.loads(out)
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["eval.mcap", "eval.rrd"]
    counts: dict[str, int] = {}
    verdicts = []
    stream = read_messages(mcap)
    for m in stream:
        counts[m.topic] = counts.get(m.topic, 0) + 1
        if m.topic == "/diagnostics":
            values = {kv.key: kv.value for kv in m.message.status[0].values}
            if not verdicts or verdicts[-1] != values["verdict"]:
                verdicts.append(values["verdict"])
    assert stream.complete
    info = rosbag2.open_bag(BAGS / "high_speed")
    assert counts["/spindle_speed"] == info.topics["/spindle_speed"].message_count
    assert counts["/depth_of_cut"] == info.topics["/depth_of_cut"].message_count
    assert counts["/diagnostics"] == counts["/chatter_monitor/stability_margin"] == doc["evaluations"]
    warnings = [t for t in doc["transitions"] if t["level"] in (1, 2)]
    assert counts["/chatter_monitor/warning"] == len(warnings)
    assert verdicts[1:] == [t["verdict"] for t in doc["transitions"]]   # first record: waiting (stale)
    assert rrd.stat().st_size > 10_000


def test_truncated_bag_evaluates_what_is_readable(capsys, tmp_path):
    from bag_helpers import recorded_copy
    bag = tmp_path / "cut"
    mcap = recorded_copy(BAGS / "speed_sweep", bag)
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    status, out, err = run_cli(capsys, "evaluate-bag", bag, "--map", MAP, "--json")
    assert status == 0
    doc = json.loads(out)
    assert "truncated" in doc["truncated"] and "truncated" in err
    assert 0 < doc["evaluations"] < rosbag2.open_bag(BAGS / "speed_sweep").message_count
    assert doc["transitions"][0]["verdict"] == "stable"


def _bag(tmp_path, topics: dict[str, str], n: int = 20) -> Path:
    path = tmp_path / "bag"
    with rosbag2.BagWriter(path, overwrite=True) as bag:
        for topic, type_name in topics.items():
            bag.add_topic(topic, type_name)
        for i in range(n):
            for topic, type_name in topics.items():
                data = rosbag2.float64_cdr(1000.0) if type_name.endswith("Float64") \
                    else rosbag2.string_cdr("x")
                bag.write(topic, data, 10**18 + i * 10**7)
    return path


@pytest.mark.parametrize("case, match", [
    ("missing", "no such bag directory"),
    ("no_metadata", "not a rosbag2 bag (no metadata.yaml)"),
    ("no_topics", "bag has no topic /spindle_speed, /depth_of_cut (topics: /feed)"),
    ("wrong_type", "topic /spindle_speed has type std_msgs/msg/String, expected std_msgs/msg/Float64"),
    ("missing_map", "no such stability map file"),
    ("bad_margin", "warn_margin: must be in"),
])
def test_bad_input_is_one_line_exit_2(capsys, tmp_path, case, match):
    bag, map_path, extra = tmp_path / "bag", MAP, []
    if case == "missing":
        bag = tmp_path / "nowhere"
    elif case == "no_metadata":
        bag.mkdir()
    elif case == "no_topics":
        _bag(tmp_path, {"/feed": "std_msgs/msg/Float64"})
    elif case == "wrong_type":
        _bag(tmp_path, {"/spindle_speed": "std_msgs/msg/String", "/depth_of_cut": "std_msgs/msg/Float64"})
    elif case in ("missing_map", "bad_margin"):
        _bag(tmp_path, {"/spindle_speed": "std_msgs/msg/Float64", "/depth_of_cut": "std_msgs/msg/Float64"})
        if case == "missing_map":
            map_path = tmp_path / "nomap.json"
        else:
            extra = ["--warn-margin", "2"]
    status, out, err = run_cli(capsys, "evaluate-bag", bag, "--map", map_path, *extra)
    assert status == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1 and match in err, err


# --------------------------------------------------------------------------- the shared semantics
def _ev():
    return Evaluator(StabilityMap.load(MAP))


def test_waiting_and_stale_like_the_node():
    V = offline.ValueMessage
    s = 10**18
    msgs = [V("/spindle_speed", s, 1393.0), V("/depth_of_cut", s + 5_000_000, 2e-5),
            V("/spindle_speed", s + 10_000_000, 1393.0),
            # depth_of_cut stops; speed goes on for 1.5 s -> stale once depth is 1 s old
            *[V("/spindle_speed", s + 10_000_000 * k, 1393.0) for k in range(2, 152)],
            V("/depth_of_cut", s + 1_600_000_000, 2e-5), V("/spindle_speed", s + 1_610_000_000, 1393.0)]
    evs = list(offline.evaluate_messages(msgs, _ev()))
    assert evs[0].verdict == "stale" and "waiting for depth_of_cut" in evs[0].message
    assert [e.verdict for e in offline.transitions(evs)] == ["stable", "stale", "stable"]
    stale = next(e for e in evs[1:] if e.verdict == "stale")
    assert stale.stamp_ns == s + 5_000_000 + 1_000_000_000 and "no depth_of_cut" in stale.message
    assert offline.verdict_sequence(evs) == ["stable", "stale", "stable"]


def test_units_scale_like_the_node():
    V = offline.ValueMessage
    rpm = 1393.0 * 60 / (2 * 3.141592653589793)
    msgs = [V("/spindle_speed", 1, rpm), V("/depth_of_cut", 2, 0.02)]
    ev = list(offline.evaluate_messages(msgs, _ev(), speed_scale=2 * 3.141592653589793 / 60,
                                        depth_scale=1e-3))[-1]
    assert ev.spindle_speed_rad_s == pytest.approx(1393.0) and ev.depth_of_cut_m == pytest.approx(2e-5)
