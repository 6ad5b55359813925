"""Cost of the vibration input in the node: speed/depth -> status latency with a 20 kHz
signal in 1024-sample chunks, vs. the node without it and a bare rclpy relay (printed).

    python test/benchmarks/bench_node_vibration.py [--domain-id 48] [--seconds 10]
        [--rates 100 1000] [--repeat 1] [--chunk 1024]

Extends ``bench_node_latency.py`` (its driver, relay and matching rule are reused): the
driver publishes ``spindle_speed``/``depth_of_cut`` at each rate (90 % / 10 %) and, for
every target, ``vibration`` chunks (``std_msgs/Float32MultiArray``, 1024 samples of a
synthetic forced-vibration-plus-noise signal, on the 20 kHz sample clock: one chunk per
51.2 ms, reliable, depth 100), and times each input to its ``~/status``.

Targets (each its own process, the bundled map): ``relay`` (bare rclpy relay, no
vibration subscription), ``monitor`` (vibration off), ``monitor+vibration``
(``vibration_sample_rate_hz:=20000``).  Printed: median and p99 latency and their ratio
to the relay's, inputs dropped, chunks sent / received by the node (its
``<node>: vibration`` status) / gaps it reported, the target's CPU.
Goal (issue 9): latency within 1.5x of the bare relay, no dropped chunks.
"""

from __future__ import annotations

import argparse
import array
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

import bench_node_latency as BL  # noqa: E402

FS = 20000.0
CHUNK = 1024


class VibrationPublisher:
    """Chunks on the sample clock from the driver's context, and the node's vibration status."""

    def __init__(self, driver: BL.Driver, chunk: int = 1024):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float32MultiArray

        self.Msg = Float32MultiArray
        self.pub = driver.node.create_publisher(
            Float32MultiArray, "vibration", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.status: dict[str, str] = {}
        driver.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag,
                                        QoSProfile(depth=100))
        rng = np.random.default_rng(0)
        t = np.arange(int(FS * 4)) / FS
        f_spin = 500.0 / (2 * np.pi)
        x = sum(5.0 / k * np.sin(2 * np.pi * k * f_spin * t + k) for k in range(1, 40)
                if k * f_spin < 9000) + rng.standard_normal(t.size)
        self.signal = x.astype(np.float32)
        self.chunk = chunk
        self.sent = 0
        self._stop = threading.Event()
        self._thread = None

    def _on_diag(self, msg):
        for st in msg.status:
            if st.name.endswith(": vibration"):
                self.status = {kv.key: kv.value for kv in st.values}

    def start(self):
        self._stop.clear()
        self.sent = 0
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        chunk = self.chunk
        period = chunk / FS
        start = time.perf_counter()
        k = 0
        n = self.signal.size // chunk
        while not self._stop.is_set():
            target = start + (k + 1) * period
            now = time.perf_counter()
            if target > now:
                time.sleep(target - now)
            i = (k % n) * chunk
            msg = self.Msg()
            samples = array.array("f")                  # rclpy's fast path for float32[]
            samples.frombytes(self.signal[i:i + chunk].tobytes())
            msg.data = samples
            self.pub.publish(msg)
            self.sent += 1
            k += 1

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)


def start_target(kind: str, domain_id: int, map_path: Path) -> subprocess.Popen:
    """``bench_node_latency``'s target, the node with the vibration input for
    ``monitor+vibration`` (no observed-points file next to the map)."""
    params = ["observed_points_file:=none"]
    if kind == "monitor+vibration":
        params.append(f"vibration_sample_rate_hz:={FS}")
    return BL.start_target(kind, domain_id, map_path, params)


def run_case(driver, vib, kind, rate, seconds, map_path, domain_id, run_id):
    proc = start_target(kind, domain_id, map_path)
    r = None
    try:
        if not driver.wait_matched(timeout=60.0):
            print(f"{kind}: not discovered")
            return None
        if kind == "monitor+vibration":
            deadline = time.monotonic() + 20
            while vib.pub.get_subscription_count() < 1 and time.monotonic() < deadline:
                time.sleep(0.01)
        time.sleep(0.5)
        vib.status = {}
        vib.start()
        time.sleep(0.3)
        cpu0, w0 = BL.cpu_seconds(proc.pid), time.monotonic()
        r = driver.run(rate, seconds, run_id)
        r["cpu"] = (BL.cpu_seconds(proc.pid) - cpu0) / (time.monotonic() - w0)
        vib.stop()
        time.sleep(1.5)                        # the last vibration status (1 s period)
        r.update(kind=kind, rate=rate, chunks_sent=vib.sent,
                 chunks_received=int(vib.status.get("chunks", "0")) if kind == "monitor+vibration" else None,
                 gaps=vib.status.get("gaps"), late=vib.status.get("late_chunks"))
    finally:
        vib.stop()
        stop_target(proc, driver)
    return r


stop_target = BL.stop_target     # SIGINT the target, wait until it has left the graph


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--domain-id", type=int, default=48)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rates", type=float, nargs="+", default=[100.0, 1000.0])
    ap.add_argument("--targets", nargs="+", default=["relay", "monitor", "monitor+vibration"])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--chunk", type=int, default=CHUNK, help="samples per vibration chunk")
    ap.add_argument("--map", default=str(ROOT / "bags" / "stability_map.json.gz"))
    args = ap.parse_args(argv)

    driver = BL.Driver(args.domain_id)
    vib = VibrationPublisher(driver, args.chunk)
    results = []
    run_id = 0
    try:
        for _ in range(args.repeat):
            for rate in args.rates:
                for kind in args.targets:
                    run_id += 1
                    r = run_case(driver, vib, kind, rate, args.seconds, Path(args.map),
                                 args.domain_id, run_id)
                    if r is not None:
                        results.append(r)
    finally:
        driver.close()

    def med(kind, rate):
        v = [float(np.median(r["lat_us"])) for r in results
             if r["kind"] == kind and r["rate"] == rate and r["lat_us"].size]
        return float(np.median(v)) if v else float("nan")

    print(f"\n{'target':18s} {'rate Hz':>7s} {'sent':>6s} {'dropped':>7s} {'median us':>9s} "
          f"{'p99 us':>8s} {'ratio':>6s} {'chunks sent/recv':>16s} {'gaps':>5s} {'late':>5s} {'CPU':>5s}")
    for rate in args.rates:
        for kind in args.targets:
            runs = [r for r in results if r["kind"] == kind and r["rate"] == rate]
            if not runs:
                continue
            p99 = float(np.median([np.percentile(r["lat_us"], 99) for r in runs if r["lat_us"].size]))
            ratio = med(kind, rate) / med("relay", rate)
            chunks = (f"{sum(r['chunks_sent'] for r in runs)}/"
                      f"{sum(r['chunks_received'] for r in runs)}" if runs[0]["chunks_received"] is not None
                      else f"{sum(r['chunks_sent'] for r in runs)}/-")
            print(f"{kind:18s} {rate:7.0f} {sum(r['sent'] for r in runs):6d} "
                  f"{sum(r['dropped'] for r in runs):7d} {med(kind, rate):9.0f} {p99:8.0f} "
                  f"{ratio:6.2f} {chunks:>16s} {str(runs[-1]['gaps'] or '-'):>5s} "
                  f"{str(runs[-1]['late'] or '-'):>5s} {100 * float(np.median([r['cpu'] for r in runs])):4.0f}%")
    print(f"machine: {os.cpu_count()} CPUs; ratio = median / bare relay median at the same rate; "
          f"chunks: {args.chunk} samples at {FS:g} Hz, one per {args.chunk / FS * 1e3:.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
