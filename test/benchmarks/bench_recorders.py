"""Per-message cost of the recorders at a 1 kHz input rate (printed numbers, not a test).

    python test/benchmarks/bench_recorders.py [-n N] [--flush-every K]

McapRecorder.write: per message type (Float64, DiagnosticArray including
building its dict) and per compression; the node writes four messages per
input update (the input, /diagnostics, ~/stability_margin,
~/recommended_spindle_speed), so the per-update cost is also shown.  The
p99/max columns include the calls that close and compress a chunk.

RerunRecorder.log_evaluation + flush: save mode to a temporary .rrd, with a
flush every K evaluations (K=50: the node's 20 Hz timer at 1 kHz input), and
connect mode with no viewer (data dropped).  Amortised cost per evaluation.
"""

from __future__ import annotations

import argparse
import gc
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from chatter_monitor.monitor.evaluation import NEAR_LIMIT, STABLE, WARN, Evaluation  # noqa: E402
from chatter_monitor.recording import schemas  # noqa: E402
from chatter_monitor.recording.mcap_log import McapRecorder  # noqa: E402
from chatter_monitor.recording.rerun_log import RerunRecorder  # noqa: E402
from chatter_monitor.stability.stability_map import LobeCurve, StabilityMap  # noqa: E402

T0 = 1_750_000_000_000_000_000
MS = 1_000_000


def lobe_map(points: int = 2000) -> StabilityMap:
    speeds = np.linspace(500.0, 60000.0, points)
    lower = 0.002 + 0.0015 * np.abs(np.sin(speeds / 900.0))
    return StabilityMap(speeds=speeds, depth_max=0.01, intervals=[np.array([[lo, 0.01]]) for lo in lower],
                        system_threshold=52000.0, lobes=[LobeCurve("lobe", 0, speeds, lower, speeds)])


def evaluations(n: int) -> list[Evaluation]:
    out = []
    for i in range(n):
        speed = 1000.0 + 0.5 * i
        near = (i // 200) % 2 == 1
        out.append(Evaluation(verdict=NEAR_LIMIT if near else STABLE, level=WARN if near else 0,
                              message="near the limit" if near else "stable", spindle_speed_rad_s=speed,
                              depth_of_cut_m=0.002, limit_depth_m=0.0025, depth_margin=0.2,
                              instability_threshold_rad_s=52000.0, threshold_margin=1 - speed / 52000.0,
                              recommended_spindle_speed_rad_s=None if not near else speed + 100.0,
                              stamp_ns=T0 + i * MS))
    return out


def stats(ns: np.ndarray) -> str:
    us = ns / 1000.0
    return (f"mean {us.mean():7.2f}  median {np.median(us):7.2f}  p99 {np.percentile(us, 99):8.2f}"
            f"  max {us.max():9.1f} us")


def bench_mcap(n: int, compression: str, evs: list[Evaluation]) -> None:
    with tempfile.TemporaryDirectory() as d:
        rec = McapRecorder(d, stability_map=lobe_map(), compression=compression)
        f64 = np.empty(n, dtype=np.int64)
        diag = np.empty(n, dtype=np.int64)
        update = np.empty(n, dtype=np.int64)
        clock = time.perf_counter_ns
        gc.disable()
        for i, ev in enumerate(evs[:n]):
            t = T0 + i * MS
            a = clock()
            rec.write("/spindle_speed", schemas.FLOAT64, schemas.float64(ev.spindle_speed_rad_s), t)
            b = clock()
            rec.write("/diagnostics", schemas.DIAGNOSTIC_ARRAY,
                      schemas.diagnostic_array(ev, hardware_id="cell", stamp_ns=t), t)
            c = clock()
            rec.write("/chatter_monitor/stability_margin", schemas.FLOAT64, schemas.float64(ev.depth_margin), t)
            rec.write("/chatter_monitor/recommended_spindle_speed", schemas.FLOAT64,
                      schemas.float64(ev.recommended_spindle_speed_rad_s or 0.0), t)
            d_ = clock()
            f64[i], diag[i], update[i] = b - a, c - b, d_ - a
        gc.enable()
        a = clock()
        rec.close()
        close_ms = (clock() - a) / 1e6
        size = sum(p.stat().st_size for p in rec.paths)
        assert rec.healthy, rec.error
    print(f"  {compression:5s} Float64 write          {stats(f64)}")
    print(f"  {compression:5s} DiagnosticArray build+write {stats(diag)}")
    print(f"  {compression:5s} per input update (4 msgs) {stats(update)}")
    print(f"  {compression:5s} file {size / n:6.1f} B per update, close {close_ms:.1f} ms")


def bench_rerun(n: int, flush_every: int, evs: list[Evaluation], mode: str) -> None:
    with tempfile.TemporaryDirectory() as d:
        kwargs = {"path": Path(d) / "bench.rrd"} if mode == "save" else {"url": "rerun+http://127.0.0.1:9/proxy"}
        rec = RerunRecorder(mode, stability_map=lobe_map(), **kwargs)
        if mode == "connect":
            time.sleep(0.2)   # let the probe find that nothing listens
        clock = time.perf_counter_ns
        log_ns = np.empty(n, dtype=np.int64)
        flush_ns = []
        gc.disable()
        start = clock()
        for i, ev in enumerate(evs[:n]):
            a = clock()
            rec.log_evaluation(ev, T0 + i * MS)
            log_ns[i] = clock() - a
            if i % flush_every == flush_every - 1:
                a = clock()
                rec.flush()
                flush_ns.append(clock() - a)
        total = clock() - start
        gc.enable()
        a = clock()
        rec.close()
        close_ms = (clock() - a) / 1e6
        flush_ns = np.array(flush_ns or [0])
    print(f"  {mode:7s} log_evaluation          {stats(log_ns)}")
    print(f"  {mode:7s} flush of {flush_every:4d} rows       {stats(flush_ns)}")
    print(f"  {mode:7s} amortised per evaluation {total / n / 1000:7.2f} us "
          f"({rec.status}; close {close_ms:.0f} ms)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=20000, help="input updates (default 20000 = 20 s at 1 kHz)")
    parser.add_argument("--flush-every", type=int, default=50, help="evaluations per Rerun flush (default 50)")
    args = parser.parse_args(argv)
    evs = evaluations(args.n)
    print(f"McapRecorder ({args.n} updates, chunk 256 KiB):")
    for compression in ("zstd", "lz4", "none"):
        bench_mcap(args.n, compression, evs)
    print(f"RerunRecorder ({args.n} evaluations, flush every {args.flush_every}):")
    bench_rerun(args.n, args.flush_every, evs, "save")
    bench_rerun(args.n, args.flush_every, evs, "connect")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
