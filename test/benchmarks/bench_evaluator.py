"""Per-evaluation cost of :class:`chatter_monitor.monitor.evaluator.Evaluator` (printed numbers).

    python test/benchmarks/bench_evaluator.py [--map MAP] [-n N]

Maps: a hand-made 20-speed map, a synthetic 2000-speed lobe map (the size
of the shipped presets' grids) and, if given, a real map file.  Operating
points are uniform random over the map (speed and depth), so every verdict
and every code path is exercised; a second run walks a slow ramp, the
typical live pattern.  Goal: median below 20 us.
"""

from __future__ import annotations

import argparse
import gc
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from chatter_monitor.monitor.evaluator import Evaluator  # noqa: E402
from chatter_monitor.stability.stability_map import StabilityMap  # noqa: E402


def small_map() -> StabilityMap:
    mm = 1e-3
    speeds = np.arange(100.0, 2001.0, 100.0)
    iv = []
    for s in speeds:
        if s >= 1800:
            iv.append([[0, 0.5 * mm], [1 * mm, 5 * mm]])
        elif 1000 <= s <= 1200:
            iv.append([[3 * mm, 5 * mm]])
        else:
            iv.append([[1 * mm, 5 * mm]])
    return StabilityMap(speeds=speeds, depth_max=5 * mm, intervals=iv, system_threshold=1800.0)


def lobe_map(n: int = 2000) -> StabilityMap:
    """Synthetic lobes: limit depth dips and pockets over speed, threshold at 90 % of the range."""
    speeds = np.linspace(500.0, 60000.0, n)
    depth_max = 0.01
    phase = (speeds / 4000.0) % 1.0
    limit = 0.4e-3 + 3e-3 * phase ** 4 + speeds * 2e-8
    threshold = 0.9 * speeds[-1]
    iv = []
    for s, lim in zip(speeds, limit):
        rows = [[min(lim, depth_max), depth_max]]
        if s >= threshold:
            rows.insert(0, [0.0, 0.2e-3])
        iv.append(rows)
    return StabilityMap(speeds=speeds, depth_max=depth_max, intervals=iv, system_threshold=threshold)


def bench(ev: Evaluator, speeds: np.ndarray, depths: np.ndarray) -> tuple[np.ndarray, Counter]:
    sp, dp = speeds.tolist(), depths.tolist()
    for a, b in zip(sp[:500], dp[:500]):       # warm up
        ev.evaluate(a, b)
    times = np.empty(len(sp), dtype=np.int64)
    verdicts = Counter()
    clock = time.perf_counter_ns
    gc.disable()
    try:
        for k, (a, b) in enumerate(zip(sp, dp)):
            t0 = clock()
            e = ev.evaluate(a, b, k)
            times[k] = clock() - t0
            verdicts[e.verdict] += 1
    finally:
        gc.enable()
    return times / 1e3, verdicts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", help="a stability map file to benchmark as well")
    ap.add_argument("-n", type=int, default=20000, help="evaluations per case (default 20000)")
    args = ap.parse_args(argv)
    maps = [("hand-made, 20 speeds", small_map()), ("synthetic lobes, 2000 speeds", lobe_map())]
    if args.map:
        maps.append((f"{args.map}", StabilityMap.load(args.map)))
    rng = np.random.default_rng(0)
    print(f"{'map':40s} {'pattern':8s} {'median us':>10s} {'p99 us':>8s} {'max us':>8s}  verdicts")
    worst = 0.0
    for name, m in maps:
        t0 = time.perf_counter()
        ev = Evaluator(m)
        build_ms = (time.perf_counter() - t0) * 1e3
        lo, hi = m.speed_range
        cases = {
            "random": (rng.uniform(lo, hi * 1.02, args.n), rng.uniform(0, m.depth_max * 1.02, args.n)),
            "ramp": (np.linspace(lo, hi, args.n) + rng.normal(0, (hi - lo) * 1e-4, args.n),
                     np.full(args.n, 0.3 * float(np.median(np.minimum(m.first_unstable_depth,
                                                                        m.depth_max))))),
        }
        for pattern, (s, d) in cases.items():
            us, verdicts = bench(ev, s, d)
            med = float(np.median(us))
            worst = max(worst, med)
            summary = ", ".join(f"{k} {v}" for k, v in verdicts.most_common())
            print(f"{name[:40]:40s} {pattern:8s} {med:10.2f} {np.percentile(us, 99):8.2f} "
                  f"{us.max():8.1f}  {summary}")
        print(f"{'':40s} (construction {build_ms:.1f} ms)")
    print(f"worst median {worst:.2f} us per evaluation: {'OK' if worst < 20 else 'ABOVE'} the 20 us goal")
    return 0


if __name__ == "__main__":
    sys.exit(main())
