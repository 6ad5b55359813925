"""Benchmark: Campbell diagram, batched vs a straightforward per-speed loop.

    python test/benchmarks/bench_campbell.py [CONFIG] [--modes N] [--speeds K] [--repeat R]

Defaults: config/example2_solid.yaml, N = 4, 500 speeds from 0 to the default
search limit (100 omega_1).  Prints

* the batched path, ``RotorModel.run_campbell`` (complex N-coordinate
  eigenproblems, one stacked ``numpy.linalg.eigvals`` call);
* a straightforward loop: per speed build the real 4N x 4N state matrix of
  eq. (28) from ``RotorModel.real_matrices`` and call ``scipy.linalg.eig``,
  separating forward from backward whirl by the eigenvectors;
* their ratio and agreement (max relative difference of the whirl
  frequencies and decay rates);
* the whole ``analyze`` computation: model assembly + ``run_thresholds``
  (Campbell grid, critical speed, every threshold) + natural frequencies.

Times are the best of ``--repeat`` runs (wall clock, this process).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from chatter_monitor.model import config  # noqa: E402
from chatter_monitor.cli.analyze import analysis_summary  # noqa: E402
from chatter_monitor.model.rotor import RotorModel  # noqa: E402


def loop_campbell(model: RotorModel, speeds: np.ndarray):
    """Per-speed real eq. (28): 4N x 4N eig, whirl direction from the eigenvectors."""
    n = model.n
    fw_f = np.empty((speeds.size, n))
    bw_f = np.empty_like(fw_f)
    fw_d = np.empty_like(fw_f)
    bw_d = np.empty_like(fw_f)
    for i, w in enumerate(speeds):
        m, c, k = model.real_matrices(float(w))
        minv = np.linalg.inv(m)
        a = np.block([[np.zeros_like(m), np.eye(2 * n)], [-minv @ k, -minv @ c]])
        lam, vec = scipy.linalg.eig(a)
        keep = lam.imag > 0                       # one of each conjugate pair
        lam, vec = lam[keep], vec[:, keep]
        order = np.argsort(lam.imag)
        lam, vec = lam[order], vec[:, order]
        y, z = vec[:n], vec[n:2 * n]              # displacement part, planes y and z
        # forward whirl y = cos, z = sin: z = -i y, so |y + i z| >> |y - i z|
        score = np.linalg.norm(y + 1j * z, axis=0) - np.linalg.norm(y - 1j * z, axis=0)
        # whirl pair j = frequencies 2j, 2j+1 (split < mode spacing); at Omega = 0 the
        # pair is degenerate and either member may be called forward
        pair = score.reshape(n, 2)
        first_fw = pair[:, 0] > pair[:, 1]
        idx = np.arange(n) * 2
        f = lam[np.where(first_fw, idx, idx + 1)]
        b = lam[np.where(first_fw, idx + 1, idx)]
        fw_f[i], fw_d[i] = f.imag, f.real
        bw_f[i], bw_d[i] = b.imag, b.real
    return fw_f, bw_f, fw_d, bw_d


def loop_eigvals_only(model: RotorModel, speeds: np.ndarray):
    """Lower bound for any per-speed loop: real eq. (28) eigenvalues only, no sorting."""
    out = []
    for w in speeds:
        m, c, k = model.real_matrices(float(w))
        minv = np.linalg.inv(m)
        a = np.block([[np.zeros_like(m), np.eye(m.shape[0])], [-minv @ k, -minv @ c]])
        out.append(np.linalg.eigvals(a))
    return out


def best_of(repeat, func, *args):
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = func(*args)
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", nargs="?", default=str(ROOT / "config" / "example2_solid.yaml"))
    ap.add_argument("--modes", type=int, default=4)
    ap.add_argument("--speeds", type=int, default=500)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)

    overrides = [f"modes={args.modes}", f"analysis.campbell_points={args.speeds}"]
    cfg = config.load(args.config, overrides)
    model = RotorModel(cfg)
    speeds = np.linspace(0.0, model.search_limit(), args.speeds)

    t_batch, cb = best_of(args.repeat, model.run_campbell, speeds)
    t_loop, (fw_f, bw_f, fw_d, bw_d) = best_of(args.repeat, loop_campbell, model, speeds)
    t_bare, _ = best_of(args.repeat, loop_eigvals_only, model, speeds)

    def rel_diff(a, b):
        return float(np.max(np.abs(a - b) / np.abs(b)))
    agree_f = max(rel_diff(cb.forward_frequency, fw_f), rel_diff(cb.backward_frequency, bw_f))
    agree_d = max(rel_diff(cb.forward_decay, fw_d), rel_diff(cb.backward_decay, bw_d))

    def whole():
        m = RotorModel(cfg)
        return analysis_summary(m)
    t_thr, thr = best_of(args.repeat, model.run_thresholds)
    t_whole, (summary, _) = best_of(args.repeat, whole)

    print(f"config: {args.config}  N = {args.modes}, {args.speeds} speeds 0..{speeds[-1]:.0f} rad/s, "
          f"best of {args.repeat}")
    print(f"batched run_campbell (complex {args.modes}-coordinate, stacked eigvals): {1e3 * t_batch:8.2f} ms")
    print(f"per-speed loop (real eq. 28, {4 * args.modes}x{4 * args.modes} scipy eig + vectors): "
          f"{1e3 * t_loop:8.2f} ms")
    print(f"  (same loop, eigenvalues only, no whirl-direction sorting:            {1e3 * t_bare:8.2f} ms)")
    print(f"speed-up loop / batched: {t_loop / t_batch:6.1f} x")
    print(f"agreement: whirl frequencies max rel diff {agree_f:.2e}, decay rates max rel diff {agree_d:.2e}")
    print(f"run_thresholds (Campbell grid + critical speed + {args.modes} thresholds, root-found): "
          f"{1e3 * t_thr:8.2f} ms")
    print(f"whole analyze computation (assembly + run_thresholds + frequencies): {1e3 * t_whole:8.2f} ms")
    print(f"  critical speed {thr.critical_speed:.1f} rad/s, thresholds "
          + ", ".join("none" if t is None else f"{t:.0f}" for t in thr.mode_thresholds)
          + f" rad/s, system {summary['instability_threshold_rad_s']:.0f} rad/s (mode {thr.governing_mode})")
    return 0 if agree_f < 1e-8 and agree_d < 1e-6 else 1


if __name__ == "__main__":
    sys.exit(main())
