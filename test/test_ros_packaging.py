"""Issue 11 pieces that need no DDS: tool library and ``lobes --tools``, bag indexing
(``metadata.yaml`` on close / after a crash / ``reindex``), the rosbag2 metadata record,
path resolution against the share directory, domain ids, the aggregator example."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml

from chatter_monitor import cli
from chatter_monitor.core.errors import ChatterMonitorError, ConfigError
from chatter_monitor.monitor import tools as T

ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- tool library
def _tiny_config(path: Path, y_hz: float) -> Path:
    text = (ROOT / "config" / "example4_lumped.yaml").read_text()
    text = text.replace("frequency_hz: 389", f"frequency_hz: {y_hz:g}")
    text = text.replace("speed_points: 1000", "speed_points: 40")
    path.write_text(text)
    return path


def test_bundled_tool_library_is_valid():
    lib = T.load_library(ROOT / "config" / "tools.yaml")
    assert lib.default_tool == 1 and set(lib.tools) == {1, 2}
    for tool in lib.tools.values():
        assert Path(tool.cutter_config).is_file()
        # caches outside the package: computing a map never rewrites the bundled one
        assert tool.stability_map.startswith(str(Path.home() / ".cache" / "chatter_monitor"))


@pytest.mark.parametrize("text, fragment", [
    ("tools: {one: {cutter_config: a.yaml}}", "tools.one: tool numbers are integers, got 'one'"),
    ("tools: {3: {cuter_config: a.yaml}}", "tools.3.cuter_config: unknown key"),
    ("tools: {3: {name: x}}", "tools.3: give cutter_config and/or stability_map"),
    ("tools: {3: {cutter_config: nowhere.yaml}}", "tools.3.cutter_config:"),
    ("default_tool: 9\ntools: {3: {stability_map: m.json}}", "default_tool: 9 is not in tools (3)"),
    ("tool: {}", "tool: unknown key"),
    ("tools: []", "tools: expected a mapping"),
    ("tools: {-1: {stability_map: m.json}}", "tools.-1: tool numbers are 0 to 2147483647, got -1"),
    ("tools: {" + "1" * 29 + ": {stability_map: m.json}}",
     "tool numbers are 0 to 2147483647, got an integer of about 29 digits"),
    ("tools: [&b [&a [x, x, x, x, x, x, x, x], *a, *a, *a, *a, *a, *a, *a], *b, *b, *b, *b, *b, *b, *b]",
     "tools: expected a mapping"),
])
def test_bad_tool_library_names_key_and_value(tmp_path, text, fragment):
    path = tmp_path / "tools.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        T.load_library(path)
    assert fragment in str(info.value) and str(path) in str(info.value)
    assert len(str(info.value)) < 400          # (an alias list was printed: 116 KB)


def test_lobes_tools_builds_every_map_in_parallel_then_reuses_them(tmp_path, capsys):
    from chatter_monitor.stability.lobes import compute_map
    from chatter_monitor.model import config as config_module
    from chatter_monitor.stability.stability_map import StabilityMap
    a = _tiny_config(tmp_path / "a.yaml", 389)
    b = _tiny_config(tmp_path / "b.yaml", 450)
    (tmp_path / "tools.yaml").write_text(
        "default_tool: 0\ntools:\n"
        "  0: {cutter_config: a.yaml, stability_map: maps/a.json.gz}\n"
        "  17: {cutter_config: b.yaml, stability_map: maps/b.json.gz, name: second}\n")
    assert cli.main(["lobes", "--tools", str(tmp_path / "tools.yaml")]) == 0
    out = capsys.readouterr().out
    cores = os.cpu_count() or 1                      # default: one process per core
    assert "computing 2 stability map(s)" in out and f"with {min(cores, 2)} process(es)" in out
    for name, cfg in (("a", a), ("b", b)):
        cached = StabilityMap.load(tmp_path / "maps" / f"{name}.json.gz")
        # the same map the single-config path computes
        direct = compute_map(config_module.load(cfg))
        assert cached.config_hash == config_module.load(cfg).hash()
        assert cached.critical_depth == pytest.approx(direct.critical_depth, rel=1e-12)
    assert cli.main(["lobes", "--tools", str(tmp_path / "tools.yaml")]) == 0
    out = capsys.readouterr().out
    assert "computing" not in out and out.count("is current") == 2
    assert cli.main(["lobes", "--tools", str(tmp_path / "tools.yaml"), str(a)]) == 2


# --------------------------------------------------------------------------- bag index
def _record(directory: Path, n: int = 5, close: bool = True):
    from chatter_monitor.recording.mcap_log import McapRecorder
    rec = McapRecorder(directory, chunk_interval_s=None)
    for i in range(n):
        rec.write("/spindle_speed", "std_msgs/msg/Float64", {"data": float(i)}, 10**18 + i * 10**6)
    rec.flush()
    if close:
        rec.close()
    return rec


def test_rosbag2_metadata_record_carries_the_ros_distro(tmp_path, monkeypatch):
    from mcap.reader import make_reader
    monkeypatch.delenv("ROS_DISTRO", raising=False)
    rec = _record(tmp_path)
    with open(rec.paths[0], "rb") as f:
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert records["rosbag2"] == {"ROS_DISTRO": "jazzy"}
    monkeypatch.setenv("ROS_DISTRO", "rolling")
    rec = _record(tmp_path / "r")
    with open(rec.paths[0], "rb") as f:
        assert {m.name: m.metadata for m in make_reader(f).iter_metadata()}["rosbag2"] == \
            {"ROS_DISTRO": "rolling"}


def test_recorders_index_on_close_and_after_a_crash(tmp_path):
    from rosbags.rosbag2 import Reader
    from chatter_monitor.recording import bag_index
    from chatter_monitor.recording.sinks import Recorders
    from synthetic_maps import make_map
    said = []
    settings = {"mcap_dir": str(tmp_path), "cutter_config": "", "rerun_mode": "off",
                "rerun_url": "", "rerun_path": ""}
    crashed = _record(tmp_path, n=7, close=False)       # SIGKILL: no footer, no metadata.yaml
    assert not (tmp_path / "metadata.yaml").exists() and bag_index.needs_index(tmp_path)
    rec = Recorders(settings, make_map(), qos_profiles={}, chunk_size=4096,
                    say=lambda text, level: said.append((level, text)))
    assert any("ended without metadata.yaml" in t for _, t in said)
    assert bag_index.indexed_files(tmp_path) == [crashed.paths[0].name]
    with Reader(tmp_path) as reader:                    # the independent reader opens it
        assert reader.message_count == 7
    rec.record("/depth_of_cut", "std_msgs/msg/Float64", {"data": 1e-3}, 2 * 10**18)
    new_file = rec.mcap.current_path
    rec.close()
    assert bag_index.indexed_files(tmp_path) == [new_file.name]
    assert not bag_index.needs_index(tmp_path)
    with Reader(tmp_path) as reader:
        assert [c.topic for c in reader.connections] == ["/depth_of_cut"]
        assert reader.message_count == 1


def test_reindex_command(tmp_path, capsys):
    crashed = _record(tmp_path / "rec", n=4, close=False)
    assert cli.main(["reindex", str(tmp_path / "rec")]) == 0
    assert crashed.paths[0].name in capsys.readouterr().out
    info = yaml.safe_load((tmp_path / "rec" / "metadata.yaml").read_text())
    assert info["rosbag2_bagfile_information"]["message_count"] == 4
    assert info["rosbag2_bagfile_information"]["ros_distro"]
    assert cli.main(["reindex", str(tmp_path / "nowhere")]) == 2
    (tmp_path / "empty").mkdir()
    assert cli.main(["reindex", str(tmp_path / "empty")]) == 2
    assert "no .mcap files" in capsys.readouterr().err
    # a file that is no MCAP (junk, or empty) is refused and left alone (before: renamed
    # to .truncated and replaced by an empty bag, exit 0)
    for name, content in (("junk", bytes(range(256)) * 20), ("zero", b"")):
        d = tmp_path / name
        d.mkdir()
        (d / "a.mcap").write_bytes(content)
        assert cli.main(["reindex", str(d)]) == 2
        err = capsys.readouterr().err
        assert "not an MCAP file" in err and "nothing was changed" in err
        assert sorted(p.name for p in d.iterdir()) == ["a.mcap"]
        assert (d / "a.mcap").read_bytes() == content


def test_reindex_on_a_full_disk_leaves_nothing_half_written(tmp_path, capsys, monkeypatch):
    """The repaired copy cannot be written (ENOSPC): exit 2 naming the file, no partial
    .mcap.repair left behind, the crashed file untouched (before: "No space left on
    device" naming no file, and a 245 KB .repair)."""
    import errno
    from chatter_monitor.recording import bag_index
    crashed = _record(tmp_path / "rec", n=4, close=False)
    before = crashed.paths[0].read_bytes()

    def full(path, tmp):
        tmp.write_bytes(b"\x89MCAP0\r\n partial")
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(bag_index, "_copy_readable", full)
    assert cli.main(["reindex", str(tmp_path / "rec")]) == 2
    err = capsys.readouterr().err
    assert crashed.paths[0].name in err and "No space left on device" in err
    assert "the file is unchanged" in err
    assert sorted(p.name for p in (tmp_path / "rec").iterdir()) == [crashed.paths[0].name]
    assert crashed.paths[0].read_bytes() == before


# --------------------------------------------------------------------------- paths
def test_relative_paths_resolve_against_the_share_directory(tmp_path):
    from chatter_monitor.ros import paths
    share = paths.package_share_directory()
    assert (share / "config" / "monitor.yaml").is_file()        # source checkout here
    assert paths.resolve("config/x.yaml", share) == str(share / "config" / "x.yaml")
    assert paths.resolve("/abs/m.json", share) == "/abs/m.json"
    assert paths.resolve("", share) == ""
    assert paths.base_directory(str(tmp_path)) == tmp_path.resolve()
    # every relative path of the shipped params file exists under the share directory
    values = yaml.safe_load((ROOT / "config" / "monitor.yaml").read_text())["/**"]["ros__parameters"]
    for key in ("stability_map", "cutter_config", "tools_file"):
        if values[key]:
            assert Path(paths.resolve(values[key], share)).is_file(), key


def test_installed_share_directory_wins(tmp_path, monkeypatch):
    from chatter_monitor.ros import paths
    prefix = tmp_path / "install"
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / "chatter_monitor").touch()
    (prefix / "share" / "chatter_monitor").mkdir()
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert paths.package_share_directory() == prefix / "share" / "chatter_monitor"


# --------------------------------------------------------------------------- domain ids
def test_demo_domain_id_full_range_and_exported(monkeypatch):
    from chatter_monitor.cli import demo
    assert demo.parse_domain_id("0") == 0 and demo.parse_domain_id("232") == 232
    for bad in ("233", "-1", "x"):
        with pytest.raises(ChatterMonitorError, match="--domain-id: must be"):
            demo.parse_domain_id(bad)
    monkeypatch.setenv("ROS_DOMAIN_ID", "201")
    assert demo.default_domain_id() == 201
    monkeypatch.delenv("ROS_DOMAIN_ID")
    assert 80 <= demo.default_domain_id() <= 99


# --------------------------------------------------------------------------- aggregator example
def test_aggregator_example_routes_each_spindle_to_its_own_analyzer():
    """GenericAnalyzer matches status names by prefix (startswith): every status of each
    monitor must land in exactly one analyzer, and both monitors' statuses differ."""
    from chatter_monitor.ros.naming import status_name
    doc = yaml.safe_load((ROOT / "config" / "diagnostic_aggregator_cell.yaml").read_text())
    params = doc["analyzers"]["ros__parameters"]
    analyzers = {k: v for k, v in params.items() if isinstance(v, dict)}
    assert all(a["type"] == "diagnostic_aggregator/GenericAnalyzer" for a in analyzers.values())
    seen = set()
    for ns in ("/cell_a/spindle_1", "/cell_a/spindle_2"):
        fqn = f"{ns}/chatter_monitor"
        for task in ("cutting stability", "recording"):
            name = status_name(fqn, task)
            hits = [k for k, a in analyzers.items() if any(name.startswith(p) for p in a["startswith"])]
            assert len(hits) == 1, (name, hits)
            seen.add(name)
    assert len(seen) == 4


def test_recovered_recording_directory_opens_in_replay(tmp_path):
    """After a crash and the next start's indexing, replay (as well as rosbags) opens the dir."""
    from chatter_monitor.recording import bag_index
    from chatter_monitor.ros.replay import ReplayPlan
    from chatter_monitor.recording.mcap_log import McapRecorder
    rec = McapRecorder(tmp_path, chunk_interval_s=None)
    for i in range(6):
        rec.write("/spindle_speed", "std_msgs/msg/Float64", {"data": 500.0 + i}, 10**18 + i * 10**7)
        rec.write("/depth_of_cut", "std_msgs/msg/Float64", {"data": 1e-4}, 10**18 + i * 10**7 + 1)
    rec.flush()                                   # then "SIGKILL": no close()
    bag_index.reindex(tmp_path)
    plan = ReplayPlan(str(tmp_path))
    assert plan.count == 12 and set(plan.topics) == {"/spindle_speed", "/depth_of_cut"}
    assert list(tmp_path.glob("*.mcap.truncated"))          # the original is kept
