"""Benchmark: the map-cost estimate of stability/work_budget.py against measurement.

Run:  python test/benchmarks/bench_work_budget.py [--points 200]

For a few configurations (bar with N = 6 and 12, zero-order and
semi-discretisation; a lumped model with 50 modes per axis) computes a reduced
map of ``--points`` speeds and prints the estimate and the measured wall time
side by side, and their ratio.  The estimate should be >= the measurement
(it is a limit: the slowest configuration accepted must finish in about
work_budget.MAX_MAP_SECONDS).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from chatter_monitor.model import config  # noqa: E402
from chatter_monitor.stability import work_budget  # noqa: E402
from chatter_monitor.stability.lobes import compute_map  # noqa: E402


def lumped(n: int, points: int):
    modes = [{"frequency_hz": 300 + 37 * i, "stiffness": 2e7 * (1 + i), "damping_ratio": 0.04}
             for i in range(n)]
    return config.from_dict({"lumped": {"y": modes, "z": modes},
                             "map": {"speed_points": points, "speed_min_rad_s": 300,
                                     "speed_max_rad_s": 6000, "depth_max_m": 0.01,
                                     "method": "zoa"}})


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=200)
    args = ap.parse_args()
    bar = ROOT / "config" / "example2_sigma05.yaml"
    cases = [
        ("bar N=6 zoa", config.load(bar, ["map.method=zoa", f"map.speed_points={args.points}"]), "zoa"),
        ("bar N=12 zoa", config.load(bar, ["map.method=zoa", "modes=12",
                                           f"map.speed_points={args.points}"]), "zoa"),
        ("bar N=6 sd", config.load(bar, ["map.method=sd", f"map.speed_points={max(4, args.points // 20)}"]),
         "sd"),
        ("lumped 50+50 zoa", lumped(50, args.points), "zoa"),
    ]
    print(f"{'case':<20}{'speeds':>8}{'estimate_s':>12}{'measured_s':>12}{'ratio':>8}")
    for name, cfg, method in cases:
        est = work_budget.estimate_seconds(cfg, method)
        t0 = time.perf_counter()
        compute_map(cfg)
        dt = time.perf_counter() - t0
        print(f"{name:<20}{cfg.map.speed_points:>8}{est:>12.2f}{dt:>12.2f}{est / dt:>8.2f}")
    print(f"limit: {work_budget.MAX_MAP_SECONDS:.0f} s estimated per map")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
