"""Benchmark: the default stability map by the zero-order method and by
semi-discretisation (issue 8), side by side in one run.

Run:  python test/benchmarks/bench_map_methods.py [CONFIG] [--scaling-speeds 40] [--no-scaling]

Prints, for the configuration's full map grid (default: config/example2_sigma05.yaml,
N = 6, 2000 speeds):
* wall time of ``compute_map`` with ``map.method: zoa`` and with ``map.method: sd``
  (targets: zoa < 10 s, sd <= 30 s on the 2-core machine);
* where the sd time goes: the zero-order pre-pass (it picks the step and seeds the
  depth scan), the per-speed discretisation (one eigen-decomposition), building the
  monodromy matrices, their eigenvalues, the boundary refinement;
* how many monodromy eigenvalue problems were solved and of what size;
* agreement of the two maps (half immersion, 8 teeth: the zero-order method is an
  approximation within ~1.5 %): ratio of the lowest unstable depths, and speeds whose
  interval count differs;
* per-speed cost of sd against steps per tooth period m and modes N on a subset.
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
from chatter_monitor.stability import semidiscretization as sd  # noqa: E402
from chatter_monitor.stability.lobes import compute_map  # noqa: E402
from chatter_monitor.stability.receptance import build_structure  # noqa: E402

TIMES = {"discretise": 0.0, "monodromy": 0.0, "eigenvalues": 0.0}
COUNT = {"eig": 0, "dims": set()}


def _instrument():
    disc, mono = sd.discretise, sd.monodromy

    def discretise(*a, **k):
        t = time.perf_counter()
        try:
            return disc(*a, **k)
        finally:
            TIMES["discretise"] += time.perf_counter() - t

    def monodromy(*a, **k):
        t = time.perf_counter()
        out = mono(*a, **k)
        TIMES["monodromy"] += time.perf_counter() - t
        return out

    def spectral_radius(discs, cutting, depths):
        phi = monodromy(discs, cutting, depths)
        t = time.perf_counter()
        r = np.max(np.abs(np.linalg.eigvals(phi)), axis=-1)
        TIMES["eigenvalues"] += time.perf_counter() - t
        COUNT["eig"] += int(np.prod(phi.shape[:-2]))
        COUNT["dims"].add(phi.shape[-1])
        return r

    sd.discretise, sd.monodromy, sd.spectral_radius = discretise, monodromy, spectral_radius


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("config", nargs="?", default=str(ROOT / "config/example2_sigma05.yaml"))
    ap.add_argument("--scaling-speeds", type=int, default=40)
    ap.add_argument("--no-scaling", action="store_true")
    args = ap.parse_args()
    base = config.load(args.config)
    print(f"config: {args.config}  N = {base.modes}, {base.map.speed_points} speeds "
          f"{base.map.speed_min_rad_s:g}-{base.map.speed_max_rad_s:g} rad/s, cut "
          f"{base.cutting.entry_angle_deg:g}-{base.cutting.exit_angle_deg:g} deg, {base.cutting.teeth} teeth")

    t0 = time.perf_counter()
    zoa = compute_map(config.load(args.config, ["map.method=zoa"]))
    t_zoa = time.perf_counter() - t0

    _instrument()
    t0 = time.perf_counter()
    sdm = compute_map(config.load(args.config, ["map.method=sd"]), verify_every=0)
    t_sd = time.perf_counter() - t0
    inner = sum(TIMES.values())
    print()
    print(f"{'method':<26}{'wall s':>9}   target")
    print(f"{'zoa (zero-order)':<26}{t_zoa:>9.2f}   < 10 s")
    print(f"{'sd (semi-discretisation)':<26}{t_sd:>9.2f}   <= 30 s   ({sdm.resolution})")
    print()
    print("sd time breakdown:")
    print(f"  per-speed discretisation     {TIMES['discretise']:7.2f} s")
    print(f"  monodromy matrices (build)   {TIMES['monodromy']:7.2f} s")
    print(f"  Floquet eigenvalues          {TIMES['eigenvalues']:7.2f} s   "
          f"({COUNT['eig']} real eigenvalue problems of size {sorted(COUNT['dims'])})")
    print(f"  rest (zero-order pre-pass, thresholds, refinement bookkeeping) "
          f"{t_sd - inner:7.2f} s")

    fz, fs = zoa.first_unstable_depth, sdm.first_unstable_depth
    both = np.isfinite(fz) & np.isfinite(fs) & (fs > 0)
    r = fz[both] / fs[both]
    worst = int(np.argmax(np.abs(np.log(r))))
    print()
    print("agreement (lowest unstable depth, zoa / sd), where both are > 0:")
    print(f"  median {np.median(r):.4f}, 5-95 % {np.percentile(r, 5):.4f}-{np.percentile(r, 95):.4f}, "
          f"worst {r[worst]:.4f} at {zoa.speeds[both][worst]:.0f} rad/s")
    diff = sum(a.shape[0] != b.shape[0] for a, b in zip(zoa.intervals, sdm.intervals))
    print(f"  speeds whose number of unstable intervals differs: {diff}/{zoa.speeds.size}")
    print(f"  critical depth zoa {zoa.critical_depth * 1e3:.5f} mm, sd {sdm.critical_depth * 1e3:.5f} mm")

    if not args.no_scaling:
        print()
        print(f"per-speed sd cost ({args.scaling_speeds} speeds, default depth scan; eigenvalue "
              f"problems of size 4N + 2m):")
        print(f"  {'N':>3} {'m':>4} {'size':>5} {'ms/speed':>9}")
        speeds = np.linspace(base.map.speed_min_rad_s, base.map.speed_max_rad_s, args.scaling_speeds)
        for modes in (3, 6):
            cfg = config.load(args.config, [f"modes={modes}"])
            st = build_structure(cfg)
            for m in (8, 16, 32):
                t0 = time.perf_counter()
                sd.stability_intervals(st, cfg.cutting, speeds, cfg.map.depth_max_m, steps_in_cut=m,
                                       depth_points=cfg.map.depth_points,
                                       chatter_frequencies=np.ones(speeds.size))
                dt = (time.perf_counter() - t0) / speeds.size
                print(f"  {modes:>3} {m:>4} {4 * modes + 2 * m:>5} {dt * 1e3:>9.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
