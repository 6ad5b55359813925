"""Live detection latency: chatter growing in the signal -> ``chatter_detected`` on the
node's status, in wall-clock time, against the offline detector on the same samples.

    python test/benchmarks/bench_node_chatter.py [--domain-id 49] [--chunks 1024 256]
        [--speeds 1935 2598 3487] [--factors 2 3] [--snr 20] [--input-rate 100]

For each case (``bench_detection.py``'s: a depth step at 0.5 s from half the map's limit
to ``factor`` x the limit, 20 kHz, the generator's onset) a fresh node process
(``chatter-monitor node``, the bundled map, ``vibration_sample_rate_hz:=20000``) is fed
from this process as a cell would feed it: ``spindle_speed`` and ``depth_of_cut`` at
``--input-rate`` (100 Hz; the depth stepping with the signal) and ``vibration`` chunks of ``--chunks``
samples on the sample clock, each published as soon as its last sample exists (wall
time of sample i = t0 + (i + 1) / fs).  Timed: the arrival, here, of the first
``~/status`` whose verdict is ``chatter_detected``, from the wall time of the onset
sample.  Printed beside it, for the same samples offline (``detect_signal``, the same
chunks): the latency to the decision's last sample (``bench_detection.py``'s figure)
and to the end of the chunk that carries it -- the earliest a node can decide, since
it analyses a chunk once it has arrived.  live - chunk end = transport + analysis.

Target (issue 9): within max(10 revolutions, 100 ms).
"""

from __future__ import annotations

import argparse
import array
import math
import os
import signal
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

from bench_detection import FS, bench_setup, limit  # noqa: E402
from chatter_monitor.detection.detector import DetectorSettings, detect_signal  # noqa: E402
from chatter_monitor.detection.synthetic import SyntheticCut, synthesise  # noqa: E402

STATUS_TOPIC = "/chatter_monitor/status"


class Feeder:
    """Publishes speed, depth and vibration chunks on the wall clock; times the statuses."""

    def __init__(self, domain_id: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float32MultiArray, Float64

        self.Float64, self.Chunk = Float64, Float32MultiArray
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = Node("chatter_latency_feeder", context=self.ctx)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_speed = self.node.create_publisher(Float64, "spindle_speed", qos)
        self.pub_depth = self.node.create_publisher(Float64, "depth_of_cut", qos)
        self.pub_vib = self.node.create_publisher(Float32MultiArray, "vibration", qos)
        self.first_chatter_ns: int | None = None
        self.vibration: dict[str, str] = {}
        self.node.create_subscription(DiagnosticArray, STATUS_TOPIC, self._on_status, qos)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, qos)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        try:
            self.executor.spin()
        except Exception:
            pass

    def _on_status(self, msg):
        t = time.perf_counter_ns()
        if self.first_chatter_ns is not None:
            return
        for st in msg.status:
            if any(kv.key == "verdict" and kv.value == "chatter_detected" for kv in st.values):
                self.first_chatter_ns = t

    def _on_diagnostics(self, msg):
        for st in msg.status:
            if st.name.endswith(": vibration"):
                self.vibration = {kv.key: kv.value for kv in st.values}

    def matched(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if min(p.get_subscription_count() for p in (self.pub_speed, self.pub_depth,
                                                        self.pub_vib)) >= 1 \
                    and self.node.count_publishers(STATUS_TOPIC) >= 1:
                return True
            time.sleep(0.01)
        return False

    def play(self, x: np.ndarray, chunk: int, speed: float, depth_at, input_rate_hz: float) -> int:
        """Publish the whole signal in real time; returns t0 (ns, perf_counter) of sample 0."""
        period_in = 1.0 / input_rate_hz
        t0 = time.perf_counter_ns() + 200_000_000
        n_chunks = x.size // chunk
        k = 0
        next_in = 0.0
        while k < n_chunks:
            t_chunk = t0 + int((k + 1) * chunk / FS * 1e9)
            t_in = t0 + int(next_in * 1e9)
            t_next = min(t_chunk, t_in)
            now = time.perf_counter_ns()
            if t_next > now:
                time.sleep((t_next - now) / 1e9)
            if t_in <= t_chunk:
                self.pub_speed.publish(self.Float64(data=float(speed)))
                self.pub_depth.publish(self.Float64(data=float(depth_at(max(next_in, 0.0)))))
                next_in += period_in
                continue
            msg = self.Chunk()
            samples = array.array("f")
            samples.frombytes(x[k * chunk:(k + 1) * chunk].astype(np.float32).tobytes())
            msg.data = samples
            self.pub_vib.publish(msg)
            k += 1
        return t0

    def close(self):
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(2.0)
        self.node.destroy_node()
        self.ctx.try_shutdown()


def start_node(domain_id: int, map_path: str) -> subprocess.Popen:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED="1",
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    args = [sys.executable, "-m", "chatter_monitor.cli", "node", "--ros-args",
            "-p", f"stability_map:={map_path}", "-p", f"vibration_sample_rate_hz:={FS}",
            "-p", "observed_points_file:=none", "-p", "stale_timeout_s:=10.0"]
    log = os.environ.get("BENCH_NODE_LOG")
    return subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL,
                            stderr=open(log, "a") if log else subprocess.PIPE, text=True)


def stop_node(proc: subprocess.Popen, feeder: Feeder) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
    deadline = time.monotonic() + 10
    while feeder.node.count_publishers(STATUS_TOPIC) > 0 and time.monotonic() < deadline:
        time.sleep(0.05)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--domain-id", type=int, default=49)
    ap.add_argument("--chunks", type=int, nargs="+", default=[1024, 256])
    ap.add_argument("--speeds", type=float, nargs="+", default=[1935.0, 2598.0, 3487.0])
    ap.add_argument("--factors", type=float, nargs="+", default=[2.0, 3.0])
    ap.add_argument("--snr", type=float, nargs="+", default=[20.0])
    ap.add_argument("--input-rate", type=float, default=100.0,
                    help="spindle_speed and depth_of_cut messages per second (each)")
    ap.add_argument("--map", default=str(ROOT / "bags" / "stability_map.json.gz"))
    args = ap.parse_args(argv)

    m, cfg, st, teeth, freqs, _ = bench_setup(args.map, 8)
    settings = DetectorSettings(FS, teeth)
    cache: dict = {}
    feeder = Feeder(args.domain_id)
    rows = []
    print(f"{'speed':>6} {'factor':>6} {'SNR':>4} {'chunk':>6} {'target':>7} {'sample':>7} "
          f"{'chunk end':>9} {'live':>6} {'live-end':>8}  met (live)")
    print(f"{'rad/s':>6} {'':>6} {'dB':>4} {'':>6} {'ms':>7} {'ms':>7} {'ms':>9} {'ms':>6} {'ms':>8}")
    try:
        for speed in args.speeds:
            lim = limit(m, speed)
            for factor in args.factors:
                for snr in args.snr:
                    cut = SyntheticCut(FS, 1.5, [(0.0, speed)],
                                       [(0.0, 0.5 * lim), (0.5, 0.5 * lim), (0.5005, factor * lim)],
                                       snr_db=snr, seed=int(speed) * 7 + int(snr) + int(10 * factor))
                    sig = synthesise(cut, st, cfg.cutting, cache)
                    if not sig.chatters:
                        continue
                    target = max(10.0 / (speed / (2 * math.pi)), 0.1)
                    for chunk in args.chunks:
                        det = detect_signal(sig.x, settings, speed, freqs, chunk=chunk)
                        on = next((e for e in det.events if e.kind == "onset"
                                   and e.t_s > sig.onset_s), None)
                        lat = None if on is None else on.t_s - sig.onset_s
                        end = None if on is None else \
                            math.ceil(on.t_s * FS / chunk - 1e-9) * chunk / FS - sig.onset_s
                        proc = start_node(args.domain_id, args.map)
                        live = None
                        try:
                            if not feeder.matched(60.0):
                                print(f"{speed:6.0f}: node not discovered")
                                continue
                            time.sleep(0.5)
                            feeder.first_chatter_ns = None
                            feeder.vibration = {}
                            print(f"t0 wall {time.time() + 0.2:.3f} onset at +{sig.onset_s:.3f} s",
                                  file=sys.stderr)
                            t0 = feeder.play(sig.x, chunk, speed,
                                             lambda t: 0.5 * lim if t < 0.5 else factor * lim,
                                             args.input_rate)
                            time.sleep(1.2)         # the last vibration status (1 s period)
                            if feeder.first_chatter_ns is not None:
                                live = (feeder.first_chatter_ns - t0) / 1e9 - sig.onset_s
                        finally:
                            stop_node(proc, feeder)
                        rows.append((speed, factor, snr, chunk, target, lat, end, live))

                        def ms(v):
                            return f"{v * 1e3:.0f}" if v is not None else "-"
                        print(f"{speed:6.0f} {factor:6.1f} {snr:4.0f} {chunk:6d} {target * 1e3:7.0f} "
                              f"{ms(lat):>7} {ms(end):>9} {ms(live):>6} "
                              f"{ms(None if live is None or end is None else live - end):>8}  "
                              f"{'yes' if live is not None and live <= target else 'no':4s}  chunks "
                              f"{feeder.vibration.get('chunks', '?')}/{sig.x.size // chunk}, gaps "
                              f"{feeder.vibration.get('gaps', '?')}, late {feeder.vibration.get('late_chunks', '?')}",
                              flush=True)
    finally:
        feeder.close()
    print()
    for chunk in args.chunks:
        sel = [r for r in rows if r[3] == chunk]
        lv = [r for r in sel if r[7] is not None]
        if not sel:
            continue
        extra = [r[7] - r[6] for r in lv if r[6] is not None]
        print(f"{chunk}-sample chunks ({chunk / FS * 1e3:.1f} ms): in target by the decision's last "
              f"sample {sum(r[5] is not None and r[5] <= r[4] for r in sel)}/{len(sel)}, by the "
              f"chunk end {sum(r[6] is not None and r[6] <= r[4] for r in sel)}/{len(sel)}, live "
              f"{sum(r[7] <= r[4] for r in lv)}/{len(sel)}; live - chunk end median "
              + (f"{np.median(extra) * 1e3:.1f} ms, max {max(extra) * 1e3:.1f} ms" if extra else "-"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
