"""Latency publish -> per-evaluation status of the monitor node vs. a bare rclpy relay (printed numbers).

    python test/benchmarks/bench_node_latency.py [--domain-id 47] [--seconds 5] [--tool-switch]

The node answers every input on ``~/status`` (``/chatter_monitor/status``;
``/diagnostics`` carries the status once a second and on changes, as
diagnostic_updater does), so that is the topic timed here; the relay
republishes on the same topic.  ``--tool-switch`` also times a tool change
(the ``tool_number`` callback, in-process, two maps).

In one run, for each input rate (100 Hz and 1 kHz of input messages, 90 %
``spindle_speed`` and 10 % ``depth_of_cut``) and each target, run as its own
process on the same topics with the same QoS:

- ``monitor``       the chatter_monitor node (MCAP off, Rerun off);
- ``monitor+mcap``  the same with MCAP recording of every input and output;
- ``relay``         a bare rclpy node that republishes a DiagnosticArray (the
                    same key-values as the node's status, values copied) on every input.

The driver (this process) publishes the inputs with a unique value each and
timestamps them; a diagnostic is matched to the input it answers through the
(speed, depth) values it reports.  Each (target, rate) runs in a fresh target
process.  Printed: median and p99 latency, inputs sent, received by the
target (its own count, printed at exit), answered, dropped (no diagnostic
came back for the input: lost on the way in or on the way out), the
target's CPU use and the driver's (all its threads).  The driver shares the
machine's cores with the target, so it sleeps between inputs (no busy wait)
and only timestamps the statuses it receives (raw), decoding them after the
run.
Goal (issue 4): no drops at 1 kHz, latency within 1.5x the bare relay's.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))



def status_keys() -> tuple[str, ...]:
    """The key-values of the node's stability status with its default settings (evaluation
    keys, display-unit twins, the node's extras): the relay publishes as many."""
    from chatter_monitor.monitor import outputs, settings
    from chatter_monitor.ros.monitor_node import extra_keys
    units = settings.evaluator_options(dict(settings.DEFAULTS))["units"]
    return outputs.DIAGNOSTIC_KEYS + outputs.display_keys(units) + extra_keys()


KEYS = status_keys()
STATUS_TOPIC = "/chatter_monitor/status"


# ============================================================================ relay (subprocess)
def run_relay() -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from chatter_monitor.ros.monitor_node import DIAGNOSTICS_QOS, INPUT_QOS

    class Relay(Node):
        def __init__(self):
            super().__init__("bare_relay")
            self.speed = 0.0
            self.depth = 0.0
            self.pub = self.create_publisher(DiagnosticArray, STATUS_TOPIC, DIAGNOSTICS_QOS)
            self.create_subscription(Float64, "spindle_speed", self.on_speed, INPUT_QOS)
            self.create_subscription(Float64, "depth_of_cut", self.on_depth, INPUT_QOS)

        inputs = 0

        def on_speed(self, msg):
            self.speed = msg.data
            self.inputs += 1
            self.republish()

        def on_depth(self, msg):
            self.depth = msg.data
            self.inputs += 1
            self.republish()

        def republish(self):
            out = DiagnosticArray()
            out.header.stamp = self.get_clock().now().to_msg()
            values = {k: "0" for k in KEYS}
            values.update(verdict="stable", spindle_speed_rad_s=repr(self.speed),
                          depth_of_cut_m=repr(self.depth))
            out.status = [DiagnosticStatus(level=b"\x00", name="chatter_monitor: cutting stability",
                                           message="relay", hardware_id="relay",
                                           values=[KeyValue(key=k, value=v) for k, v in values.items()])]
            self.pub.publish(out)

    rclpy.init()
    node = Relay()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        print(f"relay inputs received: {node.inputs}", file=sys.stderr, flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# ============================================================================ driver
def cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Driver:
    def __init__(self, domain_id: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        self.Float64 = Float64
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = Node("latency_driver", context=self.ctx)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_speed = self.node.create_publisher(Float64, "spindle_speed", qos)
        self.pub_depth = self.node.create_publisher(Float64, "depth_of_cut", qos)
        self.received: list[tuple[int, str, str]] = []
        self.node.create_subscription(DiagnosticArray, STATUS_TOPIC, self._on_diag, qos, raw=True)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        try:
            self.executor.spin()
        except Exception:
            pass

    def _on_diag(self, data: bytes):
        # raw: only the arrival time and the bytes here; decoded after the run, so that
        # the driver's own CPU (it shares the two cores with the target) stays small
        self.received.append((time.perf_counter_ns(), data))

    def decoded(self) -> list[tuple[int, str | None, str | None]]:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.serialization import deserialize_message
        out = []
        for t, data in list(self.received):
            msg = deserialize_message(data, DiagnosticArray)
            for st in msg.status:
                if st.name != "chatter_monitor: cutting stability":
                    continue
                values = {kv.key: kv.value for kv in st.values}
                out.append((t, values.get("spindle_speed_rad_s"), values.get("depth_of_cut_m")))
        return out

    def wait_matched(self, timeout=20.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.pub_speed.get_subscription_count() >= 1 and \
                    self.pub_depth.get_subscription_count() >= 1 and \
                    self.node.count_publishers(STATUS_TOPIC) >= 1:
                return True
            time.sleep(0.01)
        return False

    def run(self, rate_hz: float, seconds: float, run_id: int) -> dict:
        """Publish for ``seconds`` at ``rate_hz``; latencies per answered input."""
        n = int(rate_hz * seconds)
        period = 1.0 / rate_hz
        sent: dict[tuple[str, str], int] = {}       # (topic, repr(value)) -> send time
        order: list[tuple[str, str]] = []
        speed_base = 500.0 + run_id * 10.0
        depth_base = 0.3e-3 + run_id * 1e-6
        # one depth first so that every later speed is evaluated
        d0 = depth_base
        self.pub_depth.publish(self.Float64(data=d0))
        time.sleep(0.2)
        self.received.clear()
        cpu0 = time.process_time()
        start = time.perf_counter()
        for k in range(n):
            target = start + k * period
            now = time.perf_counter()
            if target > now:         # sleep only (no busy wait: the driver shares the cores)
                time.sleep(target - now)
            if k % 10 == 9:
                value = depth_base + (k + 1) * 1e-12
                key = ("depth", repr(float(value)))
                msg, pub = self.Float64(data=value), self.pub_depth
            else:
                value = speed_base + (k + 1) * 1e-6
                key = ("speed", repr(float(value)))
                msg, pub = self.Float64(data=value), self.pub_speed
            sent[key] = time.perf_counter_ns()
            pub.publish(msg)
            order.append(key)
        achieved = n / (time.perf_counter() - start)
        driver_cpu = (time.process_time() - cpu0) / (time.perf_counter() - start)
        # let the tail arrive
        deadline = time.monotonic() + 3.0
        last = -1
        while time.monotonic() < deadline:
            if len(self.received) == last:
                break
            last = len(self.received)
            time.sleep(0.3)
        # Each diagnostic answers one input: the value that changed since the
        # previous diagnostic (the two subscriptions may be served out of
        # publication order, so "the later-sent value" would be wrong).
        latencies = []
        answered = set()
        prev = (None, None)
        for t, speed, depth in self.decoded():
            if speed != prev[0]:
                trigger = ("speed", speed)
            elif depth != prev[1]:
                trigger = ("depth", depth)
            else:
                continue                            # an idle heartbeat repeating it
            prev = (speed, depth)
            if trigger not in sent or trigger in answered:
                continue                            # the initial depth
            answered.add(trigger)
            latencies.append((t - sent[trigger]) / 1e3)
        return {"sent": n, "answered": len(answered), "dropped": n - len(answered),
                "lat_us": np.array(latencies), "achieved_hz": achieved,
                "driver_cpu": driver_cpu}

    def close(self):
        import rclpy
        self.executor.shutdown(timeout_sec=2.0)
        # the spin thread must be gone before the context is: a daemon thread still inside
        # rclpy's C++ at interpreter exit aborted the process once ("terminate called
        # without an active exception", after bench_node_chatter's results)
        self.thread.join(5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def start_target(kind: str, domain_id: int, map_path: Path, params=()) -> subprocess.Popen:
    """The target process: the bare relay (``kind`` "relay") or the node on ``map_path``
    with ``params`` (``name:=value`` each) after the benchmarks' own."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED="1",
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    if kind == "relay":
        args = [sys.executable, str(Path(__file__).resolve()), "--relay"]
    else:
        args = [sys.executable, "-m", "chatter_monitor.cli", "node", "--ros-args",
                "-p", f"stability_map:={map_path}", "-p", "stale_timeout_s:=10.0"]
        for p in params:
            args += ["-p", p]
    # (cwd: ``python -m`` puts the working directory first on sys.path, before
    # PYTHONPATH -- run from another checkout, the target imported that one's package)
    return subprocess.Popen(args, env=env, cwd=str(ROOT), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def stop_target(proc: subprocess.Popen, driver) -> str:
    """SIGINT the target (killed after 15 s), wait until its status publisher is gone (so
    the next case's target is the only one); its stderr."""
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    while driver.node.count_publishers(STATUS_TOPIC) > 0:
        time.sleep(0.05)
    return err or ""


def run_case(driver, kind, rate, args, map_path, mcap_dir, run_id):
    """One (target, rate) case in a fresh target process."""
    proc = start_target(kind, args.domain_id, map_path,
                        [f"mcap_dir:={mcap_dir}"] if kind == "monitor+mcap" else [])
    r = None
    err = ""
    try:
        if not driver.wait_matched():
            print(f"{kind}: not discovered")
            return None
        time.sleep(0.5)
        cpu0, w0 = cpu_seconds(proc.pid), time.monotonic()
        r = driver.run(rate, args.seconds, run_id)
        r["cpu"] = (cpu_seconds(proc.pid) - cpu0) / (time.monotonic() - w0)
        r.update(kind=kind, rate=rate)
    finally:
        err = stop_target(proc, driver)
    match = re.search(r"(\d+) inputs received|inputs received: (\d+)", err)
    if r is not None and match:
        r["received"] = int(match.group(1) or match.group(2)) - 1   # minus the initial depth
    return r


def bench_tool_switch(domain_id: int, n: int = 2000) -> None:
    """Time ``switch_tool`` (the lookup) and the whole ``tool_number`` callback (lookup,
    evaluation, publication of every output) on a node with a two-tool library."""
    import tempfile

    import rclpy
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64, Int32

    from chatter_monitor.ros.monitor_node import MonitorNode
    from chatter_monitor.stability.stability_map import StabilityMap
    tmp = Path(tempfile.mkdtemp(prefix="bench_tools_"))
    speeds = np.linspace(100.0, 2000.0, 2000)
    for name, lo in (("a", 1e-3), ("b", 2e-3)):
        StabilityMap(speeds=speeds, depth_max=5e-3, intervals=[[[lo, 5e-3]] for _ in speeds],
                     system_threshold=1800.0).save(tmp / f"{name}.json")
    (tmp / "tools.yaml").write_text("default_tool: 1\ntools:\n  1: {stability_map: a.json}\n"
                                    "  2: {stability_map: b.json}\n")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = MonitorNode(context=ctx, parameter_overrides=[
        Parameter("tools_file", value=str(tmp / "tools.yaml")),
        Parameter("stale_timeout_s", value=60.0)])
    try:
        node._on_speed(Float64(data=500.0))
        node._on_depth(Float64(data=1.5e-3))
        lookup, callback = [], []
        for k in range(n):
            t0 = time.perf_counter_ns()
            node.switch_tool(1 + k % 2)
            lookup.append(time.perf_counter_ns() - t0)
        for k in range(n):
            msg = Int32(data=1 + k % 2)
            t0 = time.perf_counter_ns()
            node._on_tool(msg)
            callback.append(time.perf_counter_ns() - t0)
        verdicts = {node._evaluators[t].evaluate(500.0, 1.5e-3).verdict for t in (1, 2)}
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    print(f"tool switch ({n} alternating changes, 2000-speed maps; verdicts {sorted(verdicts)}):")
    print(f"  switch_tool lookup      median {np.median(lookup) / 1e3:7.2f} us  "
          f"p99 {np.percentile(lookup, 99) / 1e3:7.2f} us  max {max(lookup) / 1e3:7.2f} us")
    print(f"  tool_number callback    median {np.median(callback) / 1e3:7.2f} us  "
          f"p99 {np.percentile(callback, 99) / 1e3:7.2f} us  max {max(callback) / 1e3:7.2f} us"
          f"  (switch + evaluation + every output published)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--relay", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--domain-id", type=int,
                    default=int(os.environ.get("ROS_DOMAIN_ID", "").strip() or 47),
                    help="ROS_DOMAIN_ID (default: the exported one, else 47)")
    ap.add_argument("--seconds", type=float, default=5.0, help="publishing time per case")
    ap.add_argument("--rates", type=float, nargs="+", default=[100.0, 1000.0])
    ap.add_argument("--targets", nargs="+", default=["relay", "monitor", "monitor+mcap"])
    ap.add_argument("--repeat", type=int, default=1,
                    help="repeat every case (interleaved); medians of the runs are reported")
    ap.add_argument("--tool-switch", action="store_true",
                    help="also time tool changes (the tool_number callback, in-process)")
    args = ap.parse_args(argv)
    if args.relay:
        return run_relay()
    if args.tool_switch:
        bench_tool_switch(args.domain_id)

    import tempfile

    from chatter_monitor.stability.stability_map import StabilityMap
    tmp = Path(tempfile.mkdtemp(prefix="bench_latency_"))
    speeds = np.linspace(100.0, 2000.0, 400)
    stability_map = StabilityMap(speeds=speeds, depth_max=5e-3,
                                 intervals=[[[1e-3, 5e-3]] for _ in speeds], system_threshold=1800.0)
    map_path = stability_map.save(tmp / "map.json")
    driver = Driver(args.domain_id)
    results = []
    run_id = 0
    try:
        for _repeat in range(args.repeat):
            for rate in args.rates:
                for kind in args.targets:          # interleaved: load drifts hit all alike
                    run_id += 1
                    r = run_case(driver, kind, rate, args, map_path, tmp / f"mcap_{kind}_{run_id}",
                                 run_id)
                    if r is not None:
                        results.append(r)
    finally:
        driver.close()

    print(f"\n{'target':14s} {'rate Hz':>8s} {'runs':>4s} {'sent':>6s} {'received':>8s} "
          f"{'answered':>8s} {'dropped':>7s} {'median us':>9s} {'p99 us':>8s} {'ratio':>6s} {'CPU':>5s} "
          f"{'driver':>6s}")
    groups: dict = {}
    for r in results:
        groups.setdefault((r["kind"], r["rate"]), []).append(r)

    def med_of(kind, rate):
        runs = groups.get((kind, rate), [])
        meds = [float(np.median(r["lat_us"])) for r in runs if r["lat_us"].size]
        return float(np.median(meds)) if meds else float("nan")
    for rate in args.rates:
        for kind in args.targets:
            runs = groups.get((kind, rate))
            if not runs:
                continue
            med = med_of(kind, rate)
            p99 = float(np.median([np.percentile(r["lat_us"], 99) for r in runs if r["lat_us"].size]))
            ratio = med / med_of("relay", rate) if "relay" in args.targets else float("nan")
            recv = sum(r.get("received", -1) for r in runs)
            print(f"{kind:14s} {rate:8.0f} {len(runs):4d} {sum(r['sent'] for r in runs):6d} "
                  f"{recv:8d} {sum(r['answered'] for r in runs):8d} "
                  f"{sum(r['dropped'] for r in runs):7d} {med:9.0f} {p99:8.0f} {ratio:6.2f} "
                  f"{100 * float(np.median([r['cpu'] for r in runs])):4.0f}% "
                  f"{100 * float(np.median([r['driver_cpu'] for r in runs])):5.0f}%")
    low = min((r["achieved_hz"] / r["rate"] for r in results), default=1.0)
    print(f"(driver kept at least {100 * low:.0f}% of the nominal publish rate; median and p99 are "
          f"medians over the runs)")
    print(f"machine: {os.cpu_count()} CPUs; ratio = median / bare relay median at the same rate")
    return 0


if __name__ == "__main__":
    sys.exit(main())
