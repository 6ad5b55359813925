"""Period-doubling (flip) chatter of an even-toothed cutter: heard, how fast, and false alarms.

    python test/benchmarks/bench_flip.py [--speeds 600 700 800 880] [--snr 10 20 30]
        [--factors 1.3 1.6] [--stable-minutes 2] [--speed-ripple FRACTION HZ]
        [--tooth-runout FRACTION] [--skip-latency]

Example 4's lumped tool (``config/example4_lumped.yaml``, 8 teeth) in down-milling
160-180 deg, the low-immersion cut where the zero-order map is wrong and the
semi-discretisation finds flip lobes (chatter at f_T / 2, model-notes 10).  A flip
chatter's lines f_T / 2 + j f_T are spindle harmonics (k = 4, 12, ... for 8 teeth),
inside the comb the line indicator ignores, so before the half-tooth watch
(``DetectorSettings.flip_rise_db``) these cuts were never heard.

Latency: a depth step at 0.5 s from half the flip limit (semi-discretisation, 16 steps
in the cut) to ``factor`` x it; onset = the generator's (the simulated growth rate turns
positive); each case run with the default detector and with ``flip_rise_db=0`` (the line
indicator alone), target max(10 revolutions, 100 ms) as in issue 9.

False alarms: stable cuts, runout 10 %, SNR 40 dB, 30 s pieces at each speed: half the
limit, and hard depth steps between 10 % and 90 % of the limit every 0.5 s (the
half-tooth ratio must not move with the depth), ``--stable-minutes`` in all.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from chatter_monitor.detection.detector import (ChatterDetector, DetectorSettings,  # noqa: E402
                                                detect_signal, feed_signal)
from chatter_monitor.detection.synthetic import SyntheticCut, synthesise  # noqa: E402
from chatter_monitor.model import config  # noqa: E402
from chatter_monitor.stability import semidiscretization as sd  # noqa: E402
from chatter_monitor.stability.receptance import build_structure  # noqa: E402

FS = 20000.0
CHUNK = 1024
#: the stable pieces: steady, depth steps 10 % <-> 90 % of the limit every 0.5 s, the
#: engagement arc (exit 180 deg) stepping every 0.5 s / ramping over 1 s and held 1 s,
#: between the two entry angles (deg) given
KINDS = ("steady", "steps", ("engage", 160.0, 135.0), ("ramp", 160.0, 135.0),
         ("engage", 170.0, 120.0), ("ramp", 170.0, 90.0))
DOWN = ["cutting.entry_angle_deg=160", "cutting.exit_angle_deg=180"]


def flip_limit(st, cutting, speed: float) -> float:
    """First unstable depth (m) at ``speed`` by semi-discretisation (16 steps in the cut)."""
    r = sd.stability_intervals(st, cutting, np.array([float(speed)]), 0.05, steps_in_cut=16,
                               depth_points=60, chatter_frequencies=np.ones(1))
    return float(r.intervals[0][0, 0])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", type=float, nargs="+", default=[590.0, 595.0, 600.0, 605.0, 610.0])
    ap.add_argument("--snr", type=float, nargs="+", default=[10.0, 20.0, 30.0])
    ap.add_argument("--factors", type=float, nargs="+", default=[1.3, 1.6])
    ap.add_argument("--stable-minutes", type=float, default=2.0)
    ap.add_argument("--speed-ripple", type=float, nargs=2, default=[0.0, 0.0],
                    metavar=("FRACTION", "HZ"))
    ap.add_argument("--tooth-runout", type=float, default=0.0, metavar="FRACTION",
                    help="uneven teeth: each tooth's feed per tooth off by a normal fraction of "
                         "this standard deviation (SyntheticCut.tooth_offsets; 0: the cosine "
                         "runout alone, which forces no half-tooth harmonic)")
    ap.add_argument("--skip-latency", action="store_true")
    args = ap.parse_args()
    cfg = config.load(ROOT / "config" / "example4_lumped.yaml", DOWN)
    st = build_structure(cfg)
    teeth = cfg.cutting.teeth
    settings = DetectorSettings(FS, teeth)
    line_only = replace(settings, flip_rise_db=0.0)
    ripple = tuple(args.speed_ripple)
    cache: dict = {}
    limits = {s: flip_limit(st, cfg.cutting, s) for s in args.speeds}
    print(f"Example 4, {teeth} teeth, down-milling 160-180 deg; {FS:g} Hz, {CHUNK}-sample chunks; "
          f"half-tooth rise {settings.flip_rise_db:g} dB, release {settings.flip_release_db:g} dB"
          + (f"; speed ripple {100 * ripple[0]:g} % at {ripple[1]:g} Hz" if ripple[0] else "")
          + (f"; uneven teeth {100 * args.tooth_runout:g} % (std)" if args.tooth_runout else ""))

    def offsets(seed: int) -> tuple[float, ...]:
        if not args.tooth_runout:
            return ()
        return tuple(args.tooth_runout * np.random.default_rng(seed).standard_normal(teeth))
    print("flip limits (sd): " + ", ".join(f"{s:.0f} rad/s {1e3 * b:.2f} mm" for s, b in limits.items()))
    print()
    print(f"{'speed':>7} {'factor':>6} {'SNR':>4} {'sigma':>7} {'f_c':>6} {'f_T/2':>6} "
          f"{'latency':>8} {'revs':>6} {'target':>7} {'met':>4}  {'line only':>9}  heard")
    t0 = time.perf_counter()
    rows = []
    for speed in ([] if args.skip_latency else args.speeds):
        lim = limits[speed]
        f_spin = speed / (2 * math.pi)
        target = max(10.0 / f_spin, 0.1)
        for factor in args.factors:
            for snr in args.snr:
                cut = SyntheticCut(FS, 2.0, [(0.0, speed)],
                                   [(0.0, 0.5 * lim), (0.5, 0.5 * lim), (0.5005, factor * lim)],
                                   snr_db=snr, runout=0.1, simulation_s=0.5,
                                   seed=int(speed) * 3 + int(snr) + int(10 * factor),
                                   speed_ripple=ripple, tooth_offsets=offsets(int(speed)))
                sig = synthesise(cut, st, cfg.cutting, cache)
                p = max(sig.points, key=lambda q: q.growth_rate_per_s)
                if not sig.chatters:
                    print(f"{speed:7.0f} {factor:6.1f} {snr:4.0f}  (time-domain model: stable)")
                    continue
                lat = {}
                for name, s in (("flip", settings), ("line", line_only)):
                    det = detect_signal(sig.x, s, sig.speed_readings, speed_times_s=sig.speed_times_s,
                                        chunk=CHUNK)
                    on = next((e for e in det.events if e.kind == "onset"), None)
                    early = on is not None and on.t_s <= sig.onset_s
                    lat[name] = (None if on is None else on.t_s - sig.onset_s, early,
                                 None if on is None else (on.heard, on.chatter_frequency_hz))
                l, early, heard = lat["flip"]
                rows.append((speed, factor, snr, l, target, early, lat["line"][0]))
                print(f"{speed:7.0f} {factor:6.1f} {snr:4.0f} {p.growth_rate_per_s:7.1f} "
                      f"{p.frequency_hz:6.0f} {teeth * f_spin / 2:6.0f} "
                      + (f"{l * 1e3:8.0f} {l * f_spin:6.1f}" if l is not None else f"{'missed':>8} {'':>6}")
                      + f" {target * 1e3:7.0f} {('yes' if l is not None and l <= target else 'no'):>4}  "
                      + (f"{lat['line'][0] * 1e3:7.0f}ms" if lat["line"][0] is not None else f"{'missed':>9}")
                      + (f"  {heard[0]} {heard[1]:.0f} Hz" if heard else "")
                      + ("  (EARLY: before the onset!)" if early else ""))
    found = [r for r in rows if r[3] is not None and not r[5]]
    print()
    print(f"flip cases: {len(rows)}; detected: {len(found)}; within max(10 rev, 100 ms): "
          f"{sum(r[3] <= r[4] for r in found)}; decisions before the onset: {sum(r[5] for r in rows)}; "
          f"line indicator alone detected {sum(r[6] is not None for r in rows)}")
    if found:
        lats = np.array([r[3] for r in found])
        print(f"latency median {np.median(lats) * 1e3:.0f} ms, max {lats.max() * 1e3:.0f} ms "
              f"({time.perf_counter() - t0:.0f} s)")

    # ---------------------------------------------------------------- false alarms
    print()
    piece = 30.0
    pieces = max(1, int(round(args.stable_minutes * 60 / piece)))
    print(f"false alarms: stable cuts, runout 10 %, SNR 40 dB, {pieces} x {piece:g} s "
          f"(in turn: half the limit / 10 % <-> 90 % depth steps every 0.5 s / the arc "
          f"stepping every 0.5 s, or ramping over 1 s and held 1 s, at half the limit)")
    alarms, analyses, top, anchors = 0, 0, -math.inf, 0
    t0 = time.perf_counter()
    for i in range(pieces):
        speed = args.speeds[i % len(args.speeds)]
        lim = limits[speed]
        kind = KINDS[i % len(KINDS)]
        depth, engagement, what = [(0.0, 0.5 * lim)], [], kind
        if kind == "steps":
            depth = []
            for j in range(int(piece / 0.5)):
                d = (0.1 if j % 2 == 0 else 0.9) * lim
                depth += [(0.5 * j, d), (0.5 * j + 0.4995, d)]
        elif kind[0] == "engage":
            _, a, b = kind
            for j in range(int(piece / 0.5)):
                e = a if j % 2 == 0 else b
                engagement += [(0.5 * j, e, 180.0), (0.5 * j + 0.4995, e, 180.0)]
            what = f"arc {180 - a:.0f}<->{180 - b:.0f} deg steps"
        elif kind[0] == "ramp":
            _, a, b = kind
            engagement = [(float(t), a if ((t + 1) // 2) % 2 == 0 else b, 180.0)
                          for t in range(int(piece) + 1)]
            what = f"arc {180 - a:.0f}<->{180 - b:.0f} deg ramps"
        cut = SyntheticCut(FS, piece, [(0.0, speed)], depth, snr_db=40.0, runout=0.1,
                           simulation_s=0.5, seed=1000 + i, speed_ripple=ripple,
                           tooth_offsets=offsets(2000 + i), engagement_knots=tuple(engagement))
        sig = synthesise(cut, st, cfg.cutting, cache)
        if sig.chatters:
            print(f"  piece {i}: the time-domain model grows: not a stable cut, skipped")
            continue
        det = detect_signal(sig.x, settings, sig.speed_readings, speed_times_s=sig.speed_times_s,
                            chunk=CHUNK)
        # the largest rise measured (a second pass sees every one, also those of analyses
        # that wait after a step and publish none: the margin)
        rises = []
        d2 = ChatterDetector(settings, keep_spectrum=False)
        orig = d2._flip_rise

        def watch(*a, _orig=orig, _rises=rises):
            out = _orig(*a)
            if out is not None:
                _rises.append(out[0])
            return out
        d2._flip_rise = watch
        feed_signal(d2, sig.x, sig.speed_readings, CHUNK, sig.speed_times_s)
        n_on = sum(e.kind == "onset" for e in det.events)
        anchors += det.flip_reanchors
        alarms += n_on
        analyses += det.analyses
        m = float(np.nanmax(rises)) if rises and not np.all(np.isnan(rises)) else math.nan
        unmeasured = sum(1 for r in rises if not math.isfinite(r))
        top = max(top, m) if math.isfinite(m) else top
        print(f"  {speed:5.0f} rad/s {what:>24}: {n_on} onsets, {det.analyses} analyses, largest "
              f"half-tooth rise {m:.1f} dB" + (f" ({unmeasured} looks unmeasurable)" if unmeasured else ""))
    print(f"  {pieces * piece / 60:.1f} min, {analyses} analyses: {alarms} false alarms (target 0); "
          f"largest rise {top:.1f} dB against {settings.flip_rise_db:g} dB; baselines restarted "
          f"on a new engagement {anchors} times "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
