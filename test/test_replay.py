"""``chatter-monitor replay`` over real rclpy / Fast DDS, and the live node fed by it.

ROS tests run on an isolated ROS_DOMAIN_ID with discovery kept on this host.
The central test: for every bundled bag, the monitor node (a subprocess
started through the CLI) fed by ``replay`` reports the same sequence of
verdict transitions as ``evaluate-bag`` -- read back from the node's MCAP.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from chatter_monitor import cli
from chatter_monitor.bags import offline
from chatter_monitor.bags import rosbag2
from chatter_monitor.monitor.evaluator import Evaluator
from chatter_monitor.stability.stability_map import StabilityMap

from conftest import isolated_domain_id, stop_and_collect

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"
MAP = BAGS / "stability_map.json.gz"
NAMES = ("speed_sweep", "depth_step", "high_speed")
CLI = [sys.executable, "-m", "chatter_monitor.cli"]
#: replays wait for their subscribers (discovery on a loaded 2-core machine was seen to take
#: more than the 2 s default) and then let the subscribers' side settle for 1 s
SETTLE = ["--wait-for-subscribers", "30", "--delay", "1"]


# --------------------------------------------------------------------------- bad input (no DDS)
def _bag(path: Path, topics: dict[str, str], n: int = 20) -> Path:
    with rosbag2.BagWriter(path, overwrite=True) as bag:
        for topic, type_name in topics.items():
            bag.add_topic(topic, type_name)
        for i in range(n):
            for topic, type_name in topics.items():
                data = rosbag2.float64_cdr(1000.0 + i) if type_name.endswith("Float64") \
                    else rosbag2.string_cdr("x")
                bag.write(topic, data, 10**18 + i * 10**8)
    return path


@pytest.mark.parametrize("case, args, match", [
    ("missing", [], "no such bag directory"),
    ("no_metadata", [], "not a rosbag2 bag (no metadata.yaml)"),
    ("no_topics", [], "bag has neither /spindle_speed nor /depth_of_cut (topics: /feed)"),
    ("wrong_type", [], "topic /spindle_speed has type std_msgs/msg/String, the monitor expects "
                       "std_msgs/msg/Float64"),
    ("ok", ["--topics", "/feed"], "bag has no topic /feed"),
    ("ok", ["--rate", "0"], "rate must be a positive number, got 0"),
    ("ok", ["--rate=-2"], "--rate: rate must be a positive number, got -2"),
    ("ok", ["--rate", "fast"], "rate must be a number"),
    ("ok", ["--start-offset", "60"], "--start-offset 60 s is past the end of the bag"),
    ("ok", ["--start-offset=-1"], "--start-offset: must be 0 to 86400 seconds, got -1"),
    ("ok", ["--delay", "1e300"], "--delay: must be 0 to 86400 seconds, got 1e+300"),
    ("ok", ["--remap", "/spindle_speed"], "expected FROM:=TO"),
    ("ok", ["--remap", "/feed:=/x"], "--remap /feed: not a replayed topic"),
    ("unknown_type", ["--topics", "/custom"], "message type my_msgs/msg/Thing is not installed"),
])
def test_bad_input_is_one_line_exit_2(capsys, tmp_path, case, args, match):
    bag = tmp_path / "bag"
    if case == "missing":
        bag = tmp_path / "nowhere"
    elif case == "no_metadata":
        bag.mkdir()
    elif case == "no_topics":
        _bag(bag, {"/feed": "std_msgs/msg/Float64"})
    elif case == "wrong_type":
        _bag(bag, {"/spindle_speed": "std_msgs/msg/String"})
    elif case == "unknown_type":
        with rosbag2.BagWriter(bag) as w:
            w.add_topic("/spindle_speed", "std_msgs/msg/Float64")
            w.add_topic("/custom", "my_msgs/msg/Thing", msgdef="int32 x\n")
            w.write("/custom", b"\x00\x01\x00\x00\x01\x00\x00\x00", 10**18)
            w.write("/spindle_speed", rosbag2.float64_cdr(1.0), 10**18)
    else:
        _bag(bag, {"/spindle_speed": "std_msgs/msg/Float64", "/depth_of_cut": "std_msgs/msg/Float64"})
    status = cli.main(["replay", str(bag), *args])
    out, err = capsys.readouterr()
    assert status == 2
    err_lines = [line for line in err.strip().splitlines() if not line.startswith("usage:")]
    assert len(err_lines) == 1 and match in err_lines[0], err


# --------------------------------------------------------------------------- DDS helpers
@pytest.fixture
def ros_env(monkeypatch):
    env = dict(os.environ, ROS_DOMAIN_ID=str(isolated_domain_id(60)),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, env[key])
    return env


class Listener:
    """Subscribes (reliable, deep queue) in its own rclpy context, spinning in a thread."""

    def __init__(self, topics: list[str]):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile
        from std_msgs.msg import Float64

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("replay_test_listener", context=self.context)
        self.received: dict[str, list[tuple[float, float]]] = {t: [] for t in topics}
        self.lock = threading.Lock()
        # keep-all: a reliable reader then never drops a sample it has not handed over,
        # however loaded the machine (the writer waits for it)
        from rclpy.qos import HistoryPolicy
        for topic in topics:
            self.node.create_subscription(Float64, topic, self._callback(topic),
                                          QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000))
        self.inputs_received = None       # the node's own count, from its recording status
        from diagnostic_msgs.msg import DiagnosticArray
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics,
                                      QoSProfile(depth=100))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _callback(self, topic):
        def cb(msg):
            with self.lock:
                self.received[topic].append((time.monotonic(), msg.data))
        return cb

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name.endswith(": recording"):
                values = {kv.key: kv.value for kv in status.values}
                if "inputs_received" in values:
                    self.inputs_received = int(values["inputs_received"])

    def _spin(self):
        while self.running:
            self.executor.spin_once(timeout_sec=0.05)

    def count(self) -> int:
        with self.lock:
            return sum(len(v) for v in self.received.values())

    def publisher_qos(self, topic: str):
        return [i.qos_profile for i in self.node.get_publishers_info_by_topic(topic)]

    def close(self):
        self.running = False
        self.thread.join(2.0)
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


def _bag_values(name_or_path, topic):
    reader = rosbag2.BagReader(name_or_path)
    return [(m.log_time_ns, rosbag2.decode_float64(m.data)) for m in reader.messages(topics={topic})]


def _wait_for_count(listener, n: int, timeout: float = 10.0) -> None:
    """Wait until the listener holds n messages (reliable QoS: all of them arrive)."""
    deadline = time.monotonic() + timeout
    while listener.count() < n and time.monotonic() < deadline:
        time.sleep(0.02)


# --------------------------------------------------------------------------- replay over DDS
@pytest.mark.ros
@pytest.mark.slow
def test_replay_publishes_every_message_in_time_with_recorded_qos(ros_env):
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    topics = ["/spindle_speed", "/depth_of_cut"]
    listener = Listener(topics)
    qos_seen = []
    try:
        proc = subprocess.Popen([*CLI, "replay", str(BAGS / "depth_step"), "--rate", "4",
                                 *SETTLE],
                                env=ros_env, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 30
        while listener.count() == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        qos_seen = listener.publisher_qos("/spindle_speed")
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        info = rosbag2.open_bag(BAGS / "depth_step")
        _wait_for_count(listener, info.message_count)
    finally:
        listener.close()
    for topic in topics:
        got = [v for _, v in listener.received[topic]]
        assert got == [v for _, v in _bag_values(BAGS / "depth_step", topic)], topic
    t = [ts for ts, _ in listener.received["/spindle_speed"]]
    assert t[-1] - t[0] == pytest.approx(info.duration_ns / 1e9 / 4, abs=0.4)
    assert qos_seen and qos_seen[0].reliability == ReliabilityPolicy.RELIABLE
    assert qos_seen[0].durability == DurabilityPolicy.VOLATILE
    assert "100.0 %" in err and f"{info.message_count} messages" in err


@pytest.mark.ros
@pytest.mark.slow
def test_replay_topics_remap_and_start_offset(ros_env):
    listener = Listener(["/cell/depth", "/spindle_speed", "/depth_of_cut"])
    try:
        subprocess.run([*CLI, "replay", str(BAGS / "depth_step"), "--rate", "4", "--quiet",
                        *SETTLE, "--topics", "depth_of_cut", "--remap", "depth_of_cut:=/cell/depth",
                        "--start-offset", "6"], env=ros_env, check=True, timeout=30)
        start = rosbag2.open_bag(BAGS / "depth_step").starting_time_ns
        expected = [v for t, v in _bag_values(BAGS / "depth_step", "/depth_of_cut")
                    if t >= start + 6e9]
        _wait_for_count(listener, len(expected))
    finally:
        listener.close()
    assert [v for _, v in listener.received["/cell/depth"]] == expected
    assert listener.received["/spindle_speed"] == listener.received["/depth_of_cut"] == []


@pytest.mark.ros
@pytest.mark.slow
def test_truncated_bag_replays_what_is_readable(ros_env, tmp_path):
    from bag_helpers import recorded_copy
    bag = tmp_path / "cut"
    mcap = recorded_copy(BAGS / "depth_step", bag)
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    listener = Listener(["/spindle_speed", "/depth_of_cut"])
    try:
        proc = subprocess.run([*CLI, "replay", str(bag), "--rate", "8", "--quiet", *SETTLE],
                              env=ros_env,
                              capture_output=True, text=True, timeout=30)
        readable = sum(1 for _ in rosbag2.BagReader(bag).messages())
        _wait_for_count(listener, readable)
    finally:
        listener.close()
    assert proc.returncode == 0, proc.stderr
    warning = [line for line in proc.stderr.splitlines() if "warning" in line]
    assert len(warning) == 1 and "truncated" in warning[0] and f"of {len(data) // 2}" in warning[0]
    assert f"replayed {readable} messages, stopped there" in warning[0]
    assert 0 < listener.count() == readable


@pytest.mark.ros
@pytest.mark.slow
def test_loop_until_interrupted(ros_env, tmp_path):
    bag = _bag(tmp_path / "short", {"/spindle_speed": "std_msgs/msg/Float64"}, n=10)  # 0.9 s
    listener = Listener(["/spindle_speed"])
    try:
        proc = subprocess.Popen([*CLI, "replay", str(bag), "--loop", "--rate", "3", "--quiet"],
                                env=ros_env, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 30
        while listener.count() < 25 and time.monotonic() < deadline:
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
    finally:
        listener.close()
    assert listener.count() >= 25          # more than two passes over 10 messages
    assert proc.returncode == 130 and "interrupted after" in err


# --------------------------------------------------------------------------- live node == offline
def _node_verdicts(mcap_dir: Path):
    """Stability verdict transitions and input counts from the node's MCAP."""
    from chatter_monitor.recording import schemas
    from chatter_monitor.recording.mcap_read import read_messages

    (path,) = sorted(mcap_dir.glob("*.mcap"))
    stream = read_messages(path)
    transitions, inputs = [], {"/spindle_speed": 0, "/depth_of_cut": 0}
    for m in stream:
        if m.topic in inputs:
            inputs[m.topic] += 1
        elif m.topic == "/diagnostics":
            status = m.message.status[0]
            if status.name != schemas.STATUS_NAME:
                continue
            values = {kv.key: kv.value for kv in status.values}
            if not transitions or transitions[-1]["verdict"] != values["verdict"]:
                transitions.append(values)
    assert stream.complete, stream.describe()
    while transitions and transitions[0]["verdict"] == "stale":    # before the first input
        transitions.pop(0)
    while transitions and transitions[-1]["verdict"] == "stale":   # after the last one
        transitions.pop()
    return transitions, inputs


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_live_node_fed_by_replay_matches_evaluate_bag(ros_env, tmp_path, name):
    info = rosbag2.open_bag(BAGS / name)
    mcap_dir = tmp_path / "mcap"
    watcher = Listener([])
    node = subprocess.Popen([*CLI, "node", "--ros-args", "-p", f"stability_map:={MAP}",
                             "-p", f"mcap_dir:={mcap_dir}"], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        replay = subprocess.run([*CLI, "replay", str(BAGS / name), "--rate", "2", "--quiet",
                                 "--wait-for-subscribers", "30"], env=ros_env,
                                capture_output=True, text=True, timeout=90)
        assert replay.returncode == 0, replay.stderr
        assert "no subscriber" not in replay.stderr
        # wait until the node says it has taken every input (its recording status), not a sleep
        deadline = time.monotonic() + 20
        while watcher.inputs_received != info.message_count and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        watcher.close()
        log, _ = stop_and_collect(node, timeout=20)
    assert node.returncode == 0, log
    live, inputs = _node_verdicts(mcap_dir)

    evaluator = Evaluator(StabilityMap.load(MAP))
    _, _, messages = offline.bag_inputs(BAGS / name)
    offline_trans = offline.transitions(offline.evaluate_messages(messages, evaluator))

    # every input reached the node (else the comparison would not be of the same stream)
    assert inputs == {t: info.topics[t].message_count for t in inputs}, log
    assert [t["verdict"] for t in live] == [e.verdict for e in offline_trans], log
    # The same operating points at each transition, up to the interleaving of the two
    # unstamped topics: DDS and the executor may deliver the depth a few speed samples later
    # than the bag's order (a CI run moved one by three samples, 15 ms).  Each live transition
    # must be made of a speed and a depth the bag sent within the node's pairing window
    # (50 ms of wall time = 100 ms of bag time at --rate 2) of the offline transition.
    window_ns = int(2 * 0.05 * 1e9)
    sent = list(offline.bag_inputs(BAGS / name)[2])
    for lv, ev in zip(live, offline_trans):
        near = [m for m in sent if abs(m.stamp_ns - ev.stamp_ns) <= window_ns]
        speeds = [m.value for m in near if m.topic == "/spindle_speed"]
        depths = [m.value for m in near if m.topic == "/depth_of_cut"] or [ev.depth_of_cut_m]
        speed, depth = float(lv["spindle_speed_rad_s"]), float(lv["depth_of_cut_m"])
        assert any(speed == pytest.approx(v, rel=1e-9) for v in speeds), (lv, ev)
        assert any(depth == pytest.approx(v, rel=1e-9) for v in depths), (lv, ev)


@pytest.mark.ros
@pytest.mark.slow
def test_replay_clock_drives_a_sim_time_node(ros_env, tmp_path):
    """replay --clock publishes /clock from the bag; a node with use_sim_time:=true stamps
    everything with the bag's time and, once the clock stops, reports STALE."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from chatter_monitor.recording.mcap_read import read_messages
    info = rosbag2.open_bag(BAGS / "depth_step")
    mcap_dir = tmp_path / "mcap"
    node = subprocess.Popen([*CLI, "node", "--ros-args", "-p", f"stability_map:={MAP}",
                             "-p", f"mcap_dir:={mcap_dir}", "-p", "use_sim_time:=true",
                             "-p", "stale_timeout_s:=0.5"], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    probe = Listener([])
    ticks, statuses = [], []
    probe.node.create_subscription(
        Clock, "/clock", lambda m: ticks.append(m.clock.sec * 10**9 + m.clock.nanosec),
        QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    probe.node.create_subscription(
        DiagnosticArray, "/diagnostics",
        lambda m: statuses.extend((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, s.message)
                                  for s in m.status if s.name.endswith("cutting stability")), 100)
    try:
        replay = subprocess.run([*CLI, "replay", str(BAGS / "depth_step"), "--rate", "4",
                                 "--quiet", "--clock", "100", "--wait-for-subscribers", "30"],
                                env=ros_env, capture_output=True, text=True, timeout=90)
        assert replay.returncode == 0, replay.stderr
        deadline = time.monotonic() + 10          # the event: the node sees the clock stopped
        while time.monotonic() < deadline and not any("/clock has not advanced" in m
                                                      for _, m in statuses):
            time.sleep(0.02)
    finally:
        probe.close()
        log, _ = stop_and_collect(node, timeout=20)
    assert node.returncode == 0, log
    start, end = info.starting_time_ns, info.end_time_ns
    stopped = [t for t, m in statuses if "/clock has not advanced" in m]
    assert stopped and start <= stopped[0] <= end + 10**9, statuses[-3:]
    assert ticks and all(start <= t <= end for t in ticks)
    assert ticks == sorted(ticks) and len(ticks) > info.duration_ns / 1e9 / 4 * 50   # ~100 Hz
    (path,) = sorted(mcap_dir.glob("*.mcap"))
    inputs = [m.log_time_ns for m in read_messages(path, decode=False)
              if m.topic in ("/spindle_speed", "/depth_of_cut")]
    assert len(inputs) >= 0.9 * info.message_count, log[-2000:]
    assert all(start <= t <= end + 10**9 for t in inputs)      # bag time, not wall time
