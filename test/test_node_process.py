"""The monitor node as its own process, over real DDS (isolated ROS_DOMAIN_ID).

``python -m chatter_monitor.cli node --ros-args --params-file config/monitor.yaml -p ...``
is started as a subprocess; this test publishes inputs, listens to
``/diagnostics`` and ``~/warning``, then stops the node with SIGINT/SIGTERM
and reads the finalised MCAP back with the ``mcap`` reader.  Start-up errors
must end the process with status 2 and one line on stderr.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from conftest import ROOT, isolated_domain_id, stop_and_collect  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import Float64, String  # noqa: E402

from chatter_monitor.stability.stability_map import StabilityMap  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
MM = 1e-3
DOMAIN_ID = isolated_domain_id(23)
PARAMS_FILE = ROOT / "config" / "monitor.yaml"


def make_map() -> StabilityMap:
    speeds = np.arange(100.0, 2001.0, 100.0)
    iv = [[[0.0, 0.5 * MM], [1.0 * MM, 5.0 * MM]] if s >= 1800 else
          [[3.0 * MM, 5.0 * MM]] if 1000 <= s <= 1200 else [[1.0 * MM, 5.0 * MM]] for s in speeds]
    return StabilityMap(speeds=speeds, depth_max=5.0 * MM, intervals=iv, system_threshold=1800.0)


def wait_for(predicate, timeout=10.0, what="condition", proc=None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"node exited with {proc.returncode} while waiting for {what}: "
                                 f"{proc.stderr.read() if proc.stderr else ''}")
        time.sleep(0.005)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def node_env() -> dict:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    return env


def start_node(cwd: Path, *params: str, entry=("-m", "chatter_monitor.cli", "node")):
    args = [sys.executable, *entry, "--ros-args", "--params-file", str(PARAMS_FILE)]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, cwd=cwd, env=node_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def listener():
    """A test node in this process, on the node's domain."""
    os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    node = Node("process_tester", context=ctx)
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    node.pub_speed = node.create_publisher(Float64, "spindle_speed", reliable)
    node.pub_depth = node.create_publisher(Float64, "depth_of_cut", reliable)
    node.statuses = []
    node.warnings = []

    def on_diag(msg):
        for st in msg.status:
            node.statuses.append((st.name, st.level[0], st.message,
                                  {kv.key: kv.value for kv in st.values}))
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, reliable)
    node.create_subscription(String, "/chatter_monitor/warning", lambda m: node.warnings.append(m.data),
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    thread = threading.Thread(target=lambda: _spin(executor), daemon=True)
    thread.start()
    yield node
    executor.shutdown(timeout_sec=2.0)
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _spin(executor):
    try:
        executor.spin()
    except Exception:
        pass


def stability(node, verdict=None):
    return [s for s in node.statuses if s[0] == "chatter_monitor: cutting stability"
            and (verdict is None or s[3].get("verdict") == verdict)]


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_node_process_end_to_end(listener, tmp_path, stop):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    map_path = make_map().save(tmp_path / "map.json")
    mcap_dir = tmp_path / "mcap"
    listener.statuses.clear()
    listener.warnings.clear()
    proc = start_node(tmp_path, f"stability_map:={map_path}", "cutter_config:=''",
                      f"mcap_dir:={mcap_dir}", "speed_unit:=rpm", "depth_unit:=mm",
                      "hardware_id:=cell-3", "warn_margn:=0.3")
    try:
        wait_for(lambda: listener.pub_speed.get_subscription_count() >= 1
                 and listener.pub_depth.get_subscription_count() >= 1, what="node discovery",
                 proc=proc)
        wait_for(lambda: stability(listener), what="first diagnostics", proc=proc)
        rpm = 60.0 / (2 * math.pi)
        sent = []

        def send(pub, value):
            pub.publish(Float64(data=value))
            sent.append(value)
        send(listener.pub_speed, 500.0 * rpm)
        send(listener.pub_depth, 0.3)                     # mm
        st = wait_for(lambda: stability(listener, "stable"), what="stable", proc=proc)[-1]
        assert st[1] == 0 and float(st[3]["spindle_speed_rad_s"]) == pytest.approx(500.0)
        assert float(st[3]["depth_of_cut_m"]) == pytest.approx(0.3e-3)
        send(listener.pub_depth, 2.0)
        st = wait_for(lambda: stability(listener, "chatter"), what="chatter", proc=proc)[-1]
        assert st[1] == 2 and st[2].startswith("chatter: depth 2.00 mm")
        warning = wait_for(lambda: listener.warnings, what="warning", proc=proc)[-1]
        assert warning.startswith("chatter: depth 2.00 mm") and "reduce depth below" in warning
        send(listener.pub_speed, float("nan"))
        wait_for(lambda: stability(listener, "invalid_input"), what="invalid_input", proc=proc)
        rec = [s for s in listener.statuses if s[0] == "chatter_monitor: recording"]
        rec = rec or wait_for(lambda: [s for s in listener.statuses
                                       if s[0] == "chatter_monitor: recording"],
                              what="recording status", proc=proc)
        assert rec[-1][1] == 0 and "MCAP recording to" in rec[-1][2]
    finally:
        out, err = stop_and_collect(proc, stop, timeout=15)
    assert proc.returncode == 0, err
    assert "Traceback" not in err, err
    assert "unknown parameter 'warn_margn' ignored" in err       # a misspelt name is reported
    assert "stopping: " in err and "inputs received" in err
    files = sorted(mcap_dir.glob("*.mcap"))
    assert len(files) == 1, files
    with open(files[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None, "MCAP not finalised (no summary)"
        topics = {c.topic for c in summary.channels.values()}
        decoded = [(channel.topic, msg) for _s, channel, _m, msg in reader.iter_decoded_messages()]
    assert {"/spindle_speed", "/depth_of_cut", "/diagnostics", "/chatter_monitor/warning",
            "/chatter_monitor/stability_margin",
            "/chatter_monitor/recommended_spindle_speed"} <= topics
    assert summary.statistics.message_count == len(decoded)
    inputs = [m.data for t, m in decoded if t in ("/spindle_speed", "/depth_of_cut")]
    assert len(inputs) == len(sent)                    # every input recorded, as received (rpm, mm)
    # (speed and depth were published back to back on two topics, whose order of arrival
    # DDS does not define: the first two in either order; the third came after "stable")
    assert sorted(inputs[:2]) == [0.3, pytest.approx(500.0 * 60 / (2 * math.pi))]
    assert inputs[2] == 2.0
    verdicts = [dict((kv.key, kv.value) for kv in m.status[0].values).get("verdict")
                for t, m in decoded if t == "/diagnostics"
                and m.status[0].name == "chatter_monitor: cutting stability"]
    assert verdicts[-3:] == ["stable", "chatter", "invalid_input"]
    assert all(m.status[0].hardware_id == "cell-3" for t, m in decoded if t == "/diagnostics")


def _run_to_exit(cwd, *params, entry=("-m", "chatter_monitor.cli", "node"), extra=()):
    args = [sys.executable, *entry, *extra, "--ros-args", "--params-file", str(PARAMS_FILE)]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, cwd=cwd, env=node_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_startup_errors_exit_2_with_one_line(tmp_path):
    good = make_map().save(tmp_path / "map.json")
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_bytes(b"\x1f\x8b\x08 truncated gzip")
    cases = {
        "speed_unit": ((f"stability_map:={good}", "cutter_config:=''", "speed_unit:=furlongs"), (),
                       "speed_unit: 'furlongs' is not one of rad_s, rpm"),
        "missing map": ((f"stability_map:={tmp_path / 'none.json'}", "cutter_config:=''"), (),
                        "no such stability map file"),
        "corrupt map": ((f"stability_map:={corrupt}", "cutter_config:=''"), (),
                        "corrupt stability map file"),
        "rerun_mode on": ((f"stability_map:={good}", "cutter_config:=''", "rerun_mode:=on"), (),
                          "rerun_mode: got the boolean true"),
        "stray argument": ((f"stability_map:={good}",), ("--speed-unit",),
                           "unexpected argument '--speed-unit'"),
    }
    malformed = tmp_path / "malformed.yaml"
    malformed.write_text("/**:\n  ros__parameters:\n    warn_margin: [0.2\n")
    procs = {name: _run_to_exit(tmp_path, *params, extra=extra)
             for name, (params, extra, _) in cases.items()}
    procs["malformed params file"] = _run_to_exit(tmp_path, f"stability_map:={good}",
                                                  extra=("--ros-args", "--params-file", str(malformed)))
    cases["malformed params file"] = ((), (), f"--params-file {malformed}: line 4, column 1: invalid YAML")
    # the `monitor` console script (ros2 run chatter_monitor monitor) takes the same path
    procs["monitor entry point"] = _run_to_exit(
        tmp_path, f"stability_map:={good}", "cutter_config:=''", "depth_unit:=furlongs",
        entry=("-c", "import sys; from chatter_monitor.ros.node import main; sys.exit(main())"))
    cases["monitor entry point"] = ((), (), "depth_unit: 'furlongs' is not one of m, mm")
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=30)
        lines = [line for line in err.splitlines() if line.strip()]
        assert proc.returncode == 2, (name, proc.returncode, err)
        assert len(lines) == 1, (name, err)
        assert cases[name][2] in lines[0], (name, lines[0])
        assert "Traceback" not in err


def test_help_lists_parameters(tmp_path):
    out = subprocess.run([sys.executable, "-m", "chatter_monitor.cli", "node", "--help"],
                         cwd=tmp_path, env=node_env(), capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    for name in ("stability_map", "speed_unit", "rerun_mode", "stale_timeout_s"):
        assert name in out.stdout


def test_signal_during_a_1khz_stream_finalises_everything(listener, tmp_path):
    """SIGINT lands while inputs are pouring in: clean exit, complete MCAP, and every
    input the node reports as received is in it (nothing half-written or lost)."""
    import re

    from mcap.reader import make_reader

    map_path = make_map().save(tmp_path / "map.json")
    mcap_dir = tmp_path / "mcap"
    proc = start_node(tmp_path, f"stability_map:={map_path}", "cutter_config:=''",
                      f"mcap_dir:={mcap_dir}")
    try:
        wait_for(lambda: listener.pub_speed.get_subscription_count() >= 1
                 and listener.pub_depth.get_subscription_count() >= 1, what="discovery",
                 proc=proc)
        listener.pub_depth.publish(Float64(data=0.3e-3))
        t0 = time.monotonic()
        k = 0
        while time.monotonic() - t0 < 1.0:
            if k == 500:
                proc.send_signal(signal.SIGINT)          # mid-stream
            listener.pub_speed.publish(Float64(data=500.0 + k * 1e-6))
            k += 1
            time.sleep(0.001)
        out, err = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    received = int(re.search(r"stopping: (\d+) inputs received", err).group(1))
    (path,) = mcap_dir.glob("*.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        counts = {summary.channels[cid].topic: n
                  for cid, n in summary.statistics.channel_message_counts.items()}
    # the stream was flowing when the signal came: at least 0.1 s of it taken (the node
    # takes ~500 of the 500 sent before the signal on a quiet machine; 246 in one full
    # suite run on two loaded cores, which the former bound of 300 failed)
    assert received >= 100
    assert counts.get("/spindle_speed", 0) + counts.get("/depth_of_cut", 0) == received
    assert counts["/depth_of_cut"] == 1


def test_params_file_keyed_for_every_node_applies_to_a_renamed_namespaced_node(listener, tmp_path):
    """A '/**' params file reaches a node started with -r __ns:= and -r __node:=, and its
    relative map path resolves against base_dir, not the working directory."""
    import yaml
    from chatter_monitor.monitor import settings as S
    base = tmp_path / "cellfiles"
    (base / "maps").mkdir(parents=True)
    make_map().save(base / "maps" / "bar.json")
    params = tmp_path / "cell.yaml"
    params.write_text(S.params_yaml({"base_dir": str(base), "stability_map": "maps/bar.json",
                                     "hardware_id": "from_file", "diagnostics_period_s": 0.2}))
    assert "/**" in yaml.safe_load(params.read_text())
    wrong = tmp_path / "wrong.yaml"            # a section for another node only: rcl takes
    wrong.write_text("wrong_node:\n  ros__parameters:\n    warn_margin: 0.5\n")   # nothing, silently
    cwd = tmp_path / "elsewhere"
    cwd.mkdir()
    args = [sys.executable, "-m", "chatter_monitor.cli", "node", "--ros-args",
            "--params-file", str(params), "--params-file", str(wrong),
            "-r", "__ns:=/cell_b", "-r", "__node:=monitor_7"]
    proc = subprocess.Popen(args, cwd=cwd, env=node_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        name = "cell_b/monitor_7: cutting stability"
        st = wait_for(lambda: [s for s in listener.statuses if s[0] == name], what=name, proc=proc)
        assert st[-1][1] == 3                                  # stale: no inputs on /cell_b/...
        beats = len([s for s in listener.statuses if s[0] == name])
        wait_for(lambda: len([s for s in listener.statuses if s[0] == name]) >= beats + 3,
                 timeout=3, what="0.2 s heartbeats", proc=proc)
    finally:
        out, err = stop_and_collect(proc)
    assert proc.returncode == 0, err
    assert str(base / "maps" / "bar.json") in err             # resolved against base_dir
    assert "unknown parameter" not in err
    assert (f"--params-file {wrong}: no section for this node /cell_b/monitor_7 (the file has "
            f"wrong_node), so none of its parameters were taken") in err
    assert f"--params-file {params}:" not in err               # its /** section matched


@pytest.mark.parametrize("key, fqn, matches", [
    ("/**", "/chatter_monitor", True), ("chatter_monitor", "/chatter_monitor", True),
    ("/cell/chatter_monitor", "/cell/chatter_monitor", True),
    ("/**/chatter_monitor", "/cell/chatter_monitor", True), ("/cell/*", "/cell/chatter_monitor", True),
    ("wrong_node", "/chatter_monitor", False), ("chatter_monitor", "/cell/chatter_monitor", False),
    ("/*", "/cell/chatter_monitor", False),
])
def test_params_file_sections_are_matched_as_rcl_does(key, fqn, matches, tmp_path):
    from chatter_monitor.ros.params import params_file_problems
    f = tmp_path / "p.yaml"
    f.write_text(f"{key}:\n  ros__parameters:\n    warn_margin: 0.5\n")
    problems = params_file_problems(["--params-file", str(f)], fqn)
    assert (problems == []) == matches, problems


def test_managed_node_process_waits_unconfigured_and_stops_cleanly(listener, tmp_path):
    """``node --managed`` comes up unconfigured: its lifecycle services exist, nothing is
    published (no /diagnostics publisher), and SIGINT ends it with status 0."""
    map_path = make_map().save(tmp_path / "map.json")
    args = [sys.executable, "-m", "chatter_monitor.cli", "node", "--managed", "--ros-args",
            "-p", f"stability_map:={map_path}", "-r", "__node:=managed_monitor"]
    proc = subprocess.Popen(args, cwd=tmp_path, env=node_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: any(name == "/managed_monitor/change_state" for name, _ in
                             listener.get_service_names_and_types()),
                 what="lifecycle services", proc=proc)
        publishers = {info.node_name for info in listener.get_publishers_info_by_topic("/diagnostics")}
        assert "managed_monitor" not in publishers
    finally:
        out, err = stop_and_collect(proc)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
