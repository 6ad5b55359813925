"""``chatter-monitor demo``: map, live node, replay, warnings, and what it leaves in out/."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import isolated_domain_id

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "chatter_monitor.cli"]


def _env():
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")


@pytest.fixture
def seeded_out(tmp_path):
    """An out/ whose map cache is the bundled map (the demo's 'reuse' path; saves a solve)."""
    out = tmp_path / "out"
    (out / "maps").mkdir(parents=True)
    shutil.copy2(ROOT / "bags" / "stability_map.json.gz", out / "maps" / "example2_sigma05.json.gz")
    return out


@pytest.mark.ros
@pytest.mark.slow
def test_demo_end_to_end(seeded_out):
    from chatter_monitor.recording.mcap_read import read_messages

    proc = subprocess.run([*CLI, "demo", "--out", str(seeded_out), "--rate", "3",
                           "--bag", "depth_step", "--bag", "high_speed",
                           "--domain-id", str(isolated_domain_id(75))],
                          cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    out = proc.stdout
    assert "stability map is current" in out                    # the cached map was reused
    assert out.count("WARNING: ") >= 5                          # printed as they arrived
    assert "WARNING: chatter:" in out and "WARNING: above threshold:" in out
    summary = (seeded_out / "summary.txt").read_text()
    assert summary.count("[matches evaluate-bag]") == 2, summary
    assert "exit status 0" in summary
    (mcap,) = seeded_out.glob("chatter_monitor_*.mcap")
    stream = read_messages(mcap, decode=False)
    topics = {m.topic for m in stream}
    assert stream.complete
    assert {"/spindle_speed", "/depth_of_cut", "/diagnostics", "/chatter_monitor/warning"} <= topics
    assert (seeded_out / "metadata.yaml").is_file()              # out/ is a rosbag2 bag too
    assert (seeded_out / "chatter_monitor.rrd").stat().st_size > 10_000
    assert "rerun " in summary and "Foxglove" in summary
    # the lobe diagram with each bag's operating points, named in the summary (issue 10)
    for bag in ("depth_step", "high_speed"):
        picture = seeded_out / f"lobes_{bag}.png"
        assert picture.stat().st_size > 10_000 and f"picture {picture}" in summary


@pytest.mark.ros
@pytest.mark.slow
def test_demo_ctrl_c_stops_the_node(seeded_out):
    proc = subprocess.Popen([*CLI, "demo", "--out", str(seeded_out), "--bag", "speed_sweep",
                             "--domain-id", str(isolated_domain_id(76))],
                            cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    lines = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if "WARNING" in line or not line:
            break
    os.killpg(proc.pid, signal.SIGINT)          # Ctrl-C goes to the whole foreground group
    rest, _ = proc.communicate(timeout=40)
    text = "".join(lines) + rest
    assert proc.returncode == 130, text
    assert "interrupted" in text
    summary = (seeded_out / "summary.txt").read_text()
    assert "(interrupted)" in summary
    # the node's recording survives the Ctrl-C, finalised (footer and summary written).  This
    # used to be only a warning: rclpy's own SIGINT handler shut the context down in the
    # middle of a callback, so the node sometimes never reached its close.  ros/node.py now
    # defers the signal to between two callbacks (test_node_process); and a Ctrl-C while the
    # sinks were being opened left the new MCAP without a footer (recording/sinks.py,
    # test_recorders.py).
    from chatter_monitor.recording.mcap_read import read_messages
    (mcap,) = seeded_out.glob("chatter_monitor_*.mcap")
    stream = read_messages(mcap, decode=False)
    assert sum(1 for _ in stream) > 0
    assert stream.complete, stream.describe() + "\n" + (seeded_out / "node.log").read_text()[-2000:]
    ps = subprocess.run(["pgrep", "-f", str(seeded_out)], capture_output=True, text=True)
    assert ps.stdout.strip() == "", "a demo process is still running"


def test_demo_bad_bag_is_one_line_exit_2(tmp_path, capsys):
    from chatter_monitor import cli
    status = cli.main(["demo", "--out", str(tmp_path / "out"), "--bag", str(tmp_path / "nope")])
    err = capsys.readouterr().err
    assert status == 2 and len(err.strip().splitlines()) == 1 and "not a path" in err


def test_bundled_files_are_found_from_any_working_directory(tmp_path, monkeypatch):
    """The README installs the checkout in editable mode (no data_files): the demo's default
    cutter configuration and bundled bags resolve from the checkout, not only from its root
    (before: 'cutter configuration config/example2_sigma05.yaml: not found' elsewhere)."""
    from chatter_monitor.cli.demo import DEFAULT_BAGS, DEFAULT_CONFIG, _bag_path, find_resource
    root = Path(__file__).resolve().parents[1]
    monkeypatch.chdir(tmp_path)
    found = find_resource(DEFAULT_CONFIG)
    assert found is not None, "the default cutter configuration is not found outside the checkout"
    # the checkout's file, or the one an install put under <prefix>/share/chatter_monitor
    assert found.resolve() == (root / DEFAULT_CONFIG).resolve() \
        or found.resolve().parts[-3:] == ("chatter_monitor", "config", "example2_sigma05.yaml")
    for name in DEFAULT_BAGS:
        assert (_bag_path(name) / "metadata.yaml").is_file()
