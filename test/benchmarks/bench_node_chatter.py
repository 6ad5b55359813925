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
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

import bench_node_latency as BL  # noqa: E402
from bench_detection import FS, bench_setup, limit  # noqa: E402
from bench_node_vibration import start_target, stop_target  # noqa: E402
from chatter_monitor.detection.detector import DetectorSettings, detect_signal  # noqa: E402
from chatter_monitor.detection.synthetic import SyntheticCut, synthesise  # noqa: E402


class Feeder:
    """Speed, depth (``bench_node_latency.Driver``'s publishers) and vibration chunks on the
    wall clock from the driver's node.  The driver timestamps every status raw as it
    arrives; they are decoded after the run (``first_chatter_ns``), so that timing them
    adds no work to this process while the node runs."""

    def __init__(self, driver: BL.Driver):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float32MultiArray

        self.driver, self.Float64, self.Chunk = driver, driver.Float64, Float32MultiArray
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_speed, self.pub_depth = driver.pub_speed, driver.pub_depth
        self.pub_vib = driver.node.create_publisher(Float32MultiArray, "vibration", qos)
        self.vibration: dict[str, str] = {}
        driver.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, qos)

    def first_chatter_ns(self) -> int | None:
        """Arrival (perf_counter ns) of the first status with the verdict chatter_detected."""
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.serialization import deserialize_message
        for t, data in list(self.driver.received):
            for st in deserialize_message(data, DiagnosticArray).status:
                if any(kv.key == "verdict" and kv.value == "chatter_detected" for kv in st.values):
                    return t
        return None

    def _on_diagnostics(self, msg):
        for st in msg.status:
            if st.name.endswith(": vibration"):
                self.vibration = {kv.key: kv.value for kv in st.values}

    def matched(self, timeout: float) -> bool:
        if not self.driver.wait_matched(timeout):
            return False
        deadline = time.monotonic() + timeout
        while self.pub_vib.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        return self.pub_vib.get_subscription_count() >= 1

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
    driver = BL.Driver(args.domain_id)
    feeder = Feeder(driver)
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
                        proc = start_target("monitor+vibration", args.domain_id, Path(args.map))
                        live = None
                        try:
                            if not feeder.matched(60.0):
                                print(f"{speed:6.0f}: node not discovered")
                                continue
                            time.sleep(0.5)
                            driver.received.clear()
                            feeder.vibration = {}
                            t0 = feeder.play(sig.x, chunk, speed,
                                             lambda t: 0.5 * lim if t < 0.5 else factor * lim,
                                             args.input_rate)
                            time.sleep(1.2)         # the last vibration status (1 s period)
                            first = feeder.first_chatter_ns()
                            if first is not None:
                                live = (first - t0) / 1e9 - sig.onset_s
                        finally:
                            stop_target(proc, driver)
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
        driver.close()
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
