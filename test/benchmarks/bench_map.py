"""Benchmark: the default composite-bar stability map, vectorised vs a plain loop.

Run:  python test/benchmarks/bench_map.py [CONFIG] [--subset 20] [--modes 3]

Prints the wall time of the full vectorised map (chatter_monitor.stability.lobes.compute_map),
the time per (speed, chatter-frequency) point of the vectorised boundary search,
the same for a straightforward per-point loop (one 2N x 2N complex solve, one 2 x 2
eigenvalue problem and a branch match per point) over a subset of speeds, the
speed-up, and the agreement of the boundary depths found by both.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from chatter_monitor.model import config  # noqa: E402
from chatter_monitor.stability.cutting import alpha_for  # noqa: E402
from chatter_monitor.stability.lobes import _frequency_grid, compute_map, find_boundaries  # noqa: E402
from chatter_monitor.stability.receptance import build_structure  # noqa: E402


def loop_boundaries(structure, cutting, speed, omegas, depth_max):
    """Per-point reference: direct solve of eq. (37) and eq. (40) at each omega."""
    alpha = alpha_for(cutting)
    m, c, k, psi = structure.real_system(speed)
    period = 2 * np.pi / (cutting.teeth * speed)
    prev = None
    values = []
    for w in omegas:
        phi = psi.T @ np.linalg.solve(-w * w * m + 1j * w * c + k, psi.astype(complex))
        mu = np.linalg.eigvals(alpha @ phi)
        if prev is not None and abs(mu[0] - prev[0]) + abs(mu[1] - prev[1]) > \
                abs(mu[1] - prev[0]) + abs(mu[0] - prev[1]):
            mu = mu[::-1]
        prev = mu
        q = 1 - np.exp(-1j * w * period)
        values.append(4 * np.pi / (cutting.teeth * cutting.Kt * mu * q))
    b = np.array(values)                       # (n_omega, 2)
    found = []
    for j in range(2):
        im, re = b[:, j].imag, b[:, j].real
        for i in range(len(omegas) - 1):
            if np.sign(im[i]) != np.sign(im[i + 1]) and re[i] > 0 and re[i + 1] > 0:
                t = im[i] / (im[i] - im[i + 1])
                bb = re[i] + t * (re[i + 1] - re[i])
                smooth = abs(b[i + 1, j] - b[i, j]) < 0.5 * abs(bb)
                if smooth and 0 < bb <= depth_max:
                    found.append(bb)
    return np.sort(np.array(found))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("config", nargs="?", default=str(ROOT / "config/example2_sigma05.yaml"))
    ap.add_argument("--subset", type=int, default=20, help="speeds for the loop")
    ap.add_argument("--modes", type=int, default=3, help="Galerkin functions N (default 3, "
                    "the issue's benchmark case; the shipped preset uses 6)")
    args = ap.parse_args()
    cfg = config.load(args.config, [f"modes={args.modes}"])
    print(f"config: {args.config}  N = {cfg.modes}, {cfg.map.speed_points} speeds "
          f"{cfg.map.speed_min_rad_s:g}-{cfg.map.speed_max_rad_s:g} rad/s")

    t0 = time.perf_counter()
    smap = compute_map(cfg)
    t_map = time.perf_counter() - t0
    print(f"full map (vectorised, incl. eigen-analysis and thresholds): {t_map:.2f} s")

    structure = build_structure(cfg)
    speeds = smap.speeds
    n_points = _frequency_grid(structure, speeds[:1]).shape[1] * speeds.size
    t0 = time.perf_counter()
    find_boundaries(structure, cfg.cutting, speeds, cfg.map.depth_max_m)
    t_vec = time.perf_counter() - t0
    per_vec = t_vec / n_points
    print(f"vectorised boundary search: {t_vec:.2f} s for {n_points} points "
          f"= {per_vec * 1e6:.3f} us/point")

    subset = speeds[np.linspace(0, speeds.size - 1, args.subset).astype(int)]
    worst, pts, t_loop = 0.0, 0, 0.0
    for sp in subset:
        grid = _frequency_grid(structure, np.array([sp]))[0]
        t0 = time.perf_counter()
        ref = loop_boundaries(structure, cfg.cutting, sp, grid, cfg.map.depth_max_m)
        t_loop += time.perf_counter() - t0
        pts += grid.size
        vec = np.sort(find_boundaries(structure, cfg.cutting, np.array([sp]), cfg.map.depth_max_m).depth)
        for b in ref:
            rel = np.min(np.abs(vec - b)) / b if vec.size else np.inf
            worst = max(worst, rel)
    per_loop = t_loop / pts
    print(f"per-point loop: {t_loop:.2f} s for {pts} points ({args.subset} speeds) "
          f"= {per_loop * 1e6:.1f} us/point")
    print(f"speed-up per point: {per_loop / per_vec:.0f}x")
    print(f"agreement: largest relative difference of loop boundaries (linear interpolation) "
          f"to the vectorised ones (refined roots): {worst:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
