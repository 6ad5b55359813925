"""Cost of the chatter detector per chunk against the chunk's own duration (printed numbers).

    python test/benchmarks/bench_detector_cost.py [--speeds 1112 2427 4681] [--seconds 10]

The live node analyses each chunk in a thread of its own; when that takes longer than
the chunk lasts, it falls behind and skips chunks (``vibration_max_backlog_s``).  This
prints, offline in this process (no executor beside it: the node's figure is higher,
42-46 ms for the bundled bag's 24-34 ms on a 2-core machine), the time per 1024-sample
chunk at 20 kHz (51.2 ms of signal) as the node runs the detector (spectra kept for
Rerun, the map's predicted chatter frequencies, speed readings at 110 Hz with the kept
list full at 4096, as in a node that has run for a minute):

- the bundled ``vibration_chatter`` bag (2427 rad/s), before, during and after its chatter;
- a stable cut (unit noise, four tooth-passing harmonics) at each ``--speeds`` (rad/s).

``load`` = time per chunk / the chunk's duration: above 1 the analysis cannot keep up.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from chatter_monitor.bags import rosbag2  # noqa: E402
from chatter_monitor.bags import vibration as V  # noqa: E402
from chatter_monitor.detection.detector import ChatterDetector, DetectorSettings  # noqa: E402
from chatter_monitor.detection.listening import ChatterFrequencies  # noqa: E402
from chatter_monitor.recording.multiarray import FLOAT32_MULTI_ARRAY, decode_multi_array  # noqa: E402
from chatter_monitor.stability.stability_map import StabilityMap  # noqa: E402

FS = V.SAMPLE_RATE_HZ
CHUNK = 1024
READINGS_HZ = 110.0


def detector(m: StabilityMap, speed: float, t0: float) -> ChatterDetector:
    """A detector with a full list of speed readings before ``t0`` (s)."""
    det = ChatterDetector(DetectorSettings(FS, 8), ChatterFrequencies(m), keep_spectrum=True)
    for k in range(4096):
        det.set_speed(speed, t0 - (4096 - k) / READINGS_HZ)
    return det


def row(label: str, ms: np.ndarray, analyses: float) -> None:
    budget = CHUNK / FS * 1e3
    print(f"{label:34s} {ms.size:6d} {np.median(ms):8.1f} {np.percentile(ms, 90):8.1f} "
          f"{ms.max():8.1f} {analyses:9.1f} {np.median(ms) / budget:6.2f} {ms.max() / budget:6.2f}")


def bag_case(m: StabilityMap) -> None:
    info = rosbag2.open_bag(ROOT / "bags" / "vibration_chatter")
    items = [(x.log_time_ns, x.topic, x.data) for x in rosbag2.BagReader(info).messages()]
    first = next(rosbag2.decode_float64(d) for _, t, d in items if t == V.SPEED_TOPIC)
    det = detector(m, first, (items[0][0] - V.EPOCH_NS) / 1e9)
    ms, phase, n_an = [], [], []
    for t_ns, topic, data in items:
        t = (t_ns - V.EPOCH_NS) / 1e9
        if topic == V.SPEED_TOPIC:
            det.set_speed(rosbag2.decode_float64(data), t)
        elif topic == V.VIBRATION_TOPIC:
            x = decode_multi_array(data, FLOAT32_MULTI_ARRAY)
            a, before = time.perf_counter(), det.analyses
            det.add_chunk(x, t_end_s=t)
            ms.append((time.perf_counter() - a) * 1e3)
            n_an.append(det.analyses - before)
            phase.append(det.chatter)
    ms, phase, n_an = np.array(ms), np.array(phase), np.array(n_an)
    row("bag vibration_chatter, all", ms, n_an.mean())
    if phase.any():
        row("  ... while chatter is decided", ms[phase], n_an[phase].mean())
        row("  ... otherwise", ms[~phase], n_an[~phase].mean())


def stable_case(m: StabilityMap, speed: float, seconds: float) -> None:
    rng = np.random.default_rng(int(speed))
    det = detector(m, speed, 0.0)
    f_tp = 8 * speed / (2 * np.pi)
    t, next_reading, ms, n_an = 0.0, 0.0, [], []
    for _ in range(int(seconds * FS / CHUNK)):
        tt = t + np.arange(CHUNK) / FS
        x = rng.standard_normal(CHUNK) + sum(3.0 / h * np.sin(2 * np.pi * h * f_tp * tt)
                                             for h in range(1, 5))
        t += CHUNK / FS
        while next_reading <= t:
            det.set_speed(speed * (1 + 1e-5 * rng.standard_normal()), next_reading)
            next_reading += 1 / READINGS_HZ
        a, before = time.perf_counter(), det.analyses
        det.add_chunk(x, t_end_s=t)
        ms.append((time.perf_counter() - a) * 1e3)
        n_an.append(det.analyses - before)
    row(f"stable cut {speed:.0f} rad/s ({speed * 60 / (2 * np.pi):.0f} rpm)", np.array(ms),
        float(np.mean(n_an)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", type=float, nargs="+", default=[1112.0, 2427.0, 4681.0])
    ap.add_argument("--seconds", type=float, default=10.0, help="signal per stable cut (s)")
    ap.add_argument("--map", default=str(ROOT / "bags" / "stability_map.json.gz"))
    args = ap.parse_args(argv)
    m = StabilityMap.load(args.map)
    print(f"{'case':34s} {'chunks':>6s} {'median':>8s} {'p90':>8s} {'max':>8s} "
          f"{'analyses':>9s} {'load':>6s} {'peak':>6s}")
    print(f"{'':34s} {'':>6s} {'ms':>8s} {'ms':>8s} {'ms':>8s} {'/chunk':>9s} {'':>6s} {'':>6s}")
    bag_case(m)
    for speed in args.speeds:
        stable_case(m, speed, args.seconds)
    print(f"chunks: {CHUNK} samples at {FS:.0f} Hz ({CHUNK / FS * 1e3:.1f} ms); load = median "
          f"time per chunk / that, peak = the slowest chunk's")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
