"""The in-process monitor harness shared by the node tests (real rclpy, real Fast DDS).

A test node publishes the inputs and listens to ``~/status`` (every
evaluation), ``/diagnostics`` (the rate-limited statuses), ``~/warning`` and
the margins; one executor thread spins both nodes.  Every wait polls a
condition with a timeout (an event), never a fixed sleep.
"""

from __future__ import annotations

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, String

MM = 1e-3
STABILITY = "chatter_monitor: cutting stability"
RECORDING = "chatter_monitor: recording"


def wait_for(predicate, timeout=5.0, what="condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.002)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


class Status:
    """One received DiagnosticStatus, decoded."""

    def __init__(self, stamp_ns, status):
        self.stamp_ns = stamp_ns
        self.level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
        self.name = status.name
        self.message = status.message
        self.hardware_id = status.hardware_id
        self.values = {kv.key: kv.value for kv in status.values}
        self.received = time.monotonic()

    @property
    def verdict(self):
        return self.values.get("verdict")

    def number(self, key):
        text = self.values[key]
        return None if text == "none" else float(text)

    def __repr__(self):
        return f"Status({self.level}, {self.verdict}, {self.message!r})"


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class Harness:
    """The monitor node plus a test node (publishers and listeners) on one executor thread.

    ``node_class`` defaults to MonitorNode; ``namespace`` puts the monitor there."""

    def __init__(self, context, map_file, *, namespace: str | None = None, node_class=None,
                 tester_name: str = "monitor_tester", speed_msg_class=Float64, **params):
        from chatter_monitor.ros.monitor_node import MonitorNode
        node_class = node_class or MonitorNode
        # messages in rad/s and mm: the tests' hand-made map is written in rad/s
        values = {"stability_map": str(map_file), "stale_timeout_s": 5.0, "display_speed_unit": "rad_s",
                  **params}
        overrides = [Parameter(k, value=v) for k, v in values.items()]
        kwargs = {"namespace": namespace} if namespace else {}
        self.monitor = node_class(context=context, parameter_overrides=overrides, **kwargs)
        ns = namespace or "/"
        self.fqn = (ns.rstrip("/") + "/chatter_monitor")
        self.tester = Node(tester_name, context=context, namespace=ns)
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.reliable = reliable
        # (one DDS participant per context: a topic has one type in it)
        self.pub_speed = self.tester.create_publisher(speed_msg_class, "spindle_speed", reliable)
        self.pub_depth = self.tester.create_publisher(Float64, "depth_of_cut", reliable)
        self.stability: list[Status] = []       # ~/status: every evaluation
        self.diagnostics: list[Status] = []     # /diagnostics stability statuses
        self.recording: list[Status] = []       # /diagnostics recording statuses
        self.warnings: list[str] = []
        self.margins: list[float] = []
        self.recommended: list[float] = []
        self._lock = threading.Lock()
        self.tester.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, reliable)
        self.tester.create_subscription(DiagnosticArray, f"{self.fqn}/status", self._on_status,
                                        reliable)
        self.tester.create_subscription(
            String, f"{self.fqn}/warning", lambda m: self.warnings.append(m.data),
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.tester.create_subscription(Float64, f"{self.fqn}/stability_margin",
                                        lambda m: self.margins.append(m.data), reliable)
        self.tester.create_subscription(Float64, f"{self.fqn}/recommended_spindle_speed",
                                        lambda m: self.recommended.append(m.data), reliable)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.monitor)
        self.executor.add_node(self.tester)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()
        if getattr(self.monitor, "configured", False) and getattr(self.monitor, "active", False):
            self.wait_discovery()

    def wait_discovery(self):
        wait_for(lambda: self.pub_speed.get_subscription_count() >= 1
                 and self.pub_depth.get_subscription_count() >= 1
                 and self.tester.count_publishers(f"{self.fqn}/status") >= 1
                 and self.tester.count_publishers("/diagnostics") >= 1, what="discovery")
        wait_for(lambda: self.stability or self.diagnostics, what="first status")

    def _spin(self):
        try:
            self.executor.spin()
        except Exception:  # context shut down at teardown
            pass

    def _on_diag(self, msg):
        for st in msg.status:
            s = Status(_stamp(msg), st)
            with self._lock:
                if s.name.endswith(": cutting stability"):
                    self.diagnostics.append(s)
                else:
                    self.recording.append(s)

    def _on_status(self, msg):
        with self._lock:
            self.stability.extend(Status(_stamp(msg), st) for st in msg.status)

    def publisher(self, msg_class, topic, qos=None):
        pub = self.tester.create_publisher(msg_class, topic, qos or self.reliable)
        wait_for(lambda: pub.get_subscription_count() >= 1, what=f"{topic} matched")
        return pub

    def _last_status(self, n_before: int, count: int) -> Status:
        """The status of the last of ``count`` evaluations: each input is answered by exactly
        one ~/status message, in order (one reliable writer), so it is the ``count``-th one to
        arrive (matching by stamp fails: two evaluations may share a sim-time stamp, and the
        node counts an input before it has evaluated it)."""
        wait_for(lambda: len(self.stability) >= n_before + count, what="status of the evaluation")
        return self.stability[n_before + count - 1]

    def publish_and_wait(self, pub, msg, count: int = 1) -> Status:
        """Publish ``msg`` (``count`` inputs for the node); the status of that evaluation."""
        n_before = len(self.stability)
        target = self.monitor.input_count + count
        pub.publish(msg)
        wait_for(lambda: self.monitor.input_count >= target, what="input received")
        return self._last_status(n_before, count)

    def send(self, speed=None, depth=None) -> Status:
        """Publish speed and/or depth; the status of the last resulting evaluation."""
        n_before = len(self.stability)
        base = self.monitor.input_count
        count = 0
        if speed is not None:
            self.pub_speed.publish(Float64(data=float(speed)))
            count += 1
        if depth is not None:
            self.pub_depth.publish(Float64(data=float(depth)))
            count += 1
        wait_for(lambda: self.monitor.input_count >= base + count, what="inputs received")
        return self._last_status(n_before, count)

    def call(self, srv_type, name, request, timeout=5.0):
        client = self.tester.create_client(srv_type, name)
        try:
            wait_for(lambda: client.service_is_ready(), timeout=timeout, what=f"service {name}")
            future = client.call_async(request)
            wait_for(lambda: future.done(), timeout=timeout, what=f"{name} response")
            return future.result()
        finally:
            self.tester.destroy_client(client)

    def close(self):
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(2.0)
        self.monitor.close()
        self.monitor.destroy_node()
        self.tester.destroy_node()
