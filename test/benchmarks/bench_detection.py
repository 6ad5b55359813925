"""Chatter detection on synthetic sensor signals: latency, detection rate, false alarms.

    python test/benchmarks/bench_detection.py [--map bags/stability_map.json.gz]
        [--speeds 8] [--snr 10 20 30] [--factors 2 3] [--false-alarm-minutes 10]
        [--step-minutes 2] [--engagement-minutes 2] [--speed-ripple FRACTION HZ]

Signals from ``chatter_monitor/detection/synthetic.py`` (time-domain simulation of the
map's cutter for the regenerative part, receptance forced response with runout, white
sensor noise at the stated SNR), 20 kHz, 1024-sample chunks, the node's default
detector settings and the map's listening bands.

Latency: a depth step at 0.5 s from half the map's limit to ``factor`` x the limit at
each speed; the ground truth onset is the generator's (the time the simulated growth
rate turns positive, i.e. the step).  Latency = first chatter decision - onset, in ms
and in spindle revolutions; target (issue 9): within max(10 revolutions, 100 ms) at
SNR >= 10 dB.  A case is detected if a decision comes within 1 s.  Printed per case
with the simulated growth rate sigma and the **amplitude bound**: the time the coherent
line needs to rise above the largest envelope the stable seed (the least-damped mode
that process noise keeps ringing, 20 dB under the sensor noise) reaches by itself in
10 minutes -- ln(1 + k) / sigma, k ~ 3 (``SyntheticSignal.amplitude_bound_s``).  A
detector with zero false alarms in 10 minutes that judges the amplitude cannot decide
much earlier, so where the bound exceeds the target the target is out of reach, by
physics rather than by the detector.  ``--latency-ringing``: the latency cases' hard depth
step also kicks the least-damped mode (``SyntheticCut.step_ringing``: the free vibration
a step of the mean force gives, dF / k for one mode), and the unstable cut grows from
that kick instead of from the noise-level seed -- what a hard step into a lobe does;
without it the chatter grows from the seed, as it does when a lobe is entered slowly (a
ramp, a speed change), and the bound above applies.

False alarms: stable cuts (half the map's limit) with strong forced vibration (10 %
runout, 40 dB SNR) at the speeds where a tooth-passing harmonic sits on a structural
mode and at the benchmark speeds, 30 s pieces adding up to ``--false-alarm-minutes``;
target 0 (``--speed-ripple a f``: the spindle's true speed ripples (1 + a sin 2 pi f t),
the readings following it).  Then ``--step-minutes`` of stable cuts whose depth steps hard between 10 %
and 90 % of the limit every 0.5 s, with and without the detector's step guard
(``--step-ringing``: each step also rings the least-damped mode, ``SyntheticCut.step_ringing``;
without it the steps run twice, plain and ringing).
Then ``--engagement-minutes`` of stable cuts with uneven teeth whose radial engagement
steps and ramps at constant depth (``engagement_false_alarms``).  Also printed: the
detector's cost per 1024-sample chunk.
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
from chatter_monitor.detection.listening import ChatterFrequencies  # noqa: E402
from chatter_monitor.detection.synthetic import SyntheticCut, synthesise  # noqa: E402
from chatter_monitor.model.config import reconstruct  # noqa: E402
from chatter_monitor.stability.receptance import build_structure  # noqa: E402
from chatter_monitor.stability.stability_map import StabilityMap  # noqa: E402

FS = 20000.0
CHUNK = 1024


def limit(m, speed):
    iv = m.intervals_at(speed)
    return float(iv[:, 0].min()) if iv.size else float(m.depth_max)


def harmonic_bins(settings: DetectorSettings, speed: float, f_hz: float) -> float:
    """Distance of ``f_hz`` from the nearest spindle harmonic in bins of the detector's
    short segment at ``speed`` (the comb claims at least ~3.8 bins each side, more
    around a strong harmonic: closer chatter waits for the 4x longer analysis)."""
    f_spin = speed / (2 * math.pi)
    k = round(f_hz / f_spin)
    return abs(f_hz - k * f_spin) / (settings.sample_rate_hz / settings.segment(speed))


def bench_setup(map_path: str, n_speeds: int):
    """The map, its cutter configuration and structure, the number of teeth, the map's
    chatter frequencies and ``n_speeds`` benchmark speeds (rad/s, geometric, from 1.5x the
    map's lowest speed or 800 rad/s up to where tooth passing stays below 0.4 fs and 60 %
    of the instability threshold)."""
    m = StabilityMap.load(map_path)
    cfg = reconstruct(m.config)
    st = build_structure(cfg)
    teeth = cfg.cutting.teeth
    lo = max(m.speed_range[0] * 1.5, 800.0)
    hi = min(0.4 * FS * 2 * math.pi / teeth, 0.6 * (m.system_threshold or m.speed_range[1]))
    return m, cfg, st, teeth, ChatterFrequencies(m), np.geomspace(lo, hi, n_speeds)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default=str(ROOT / "bags" / "stability_map.json.gz"))
    ap.add_argument("--speeds", type=int, default=8)
    ap.add_argument("--chunk", type=int, default=CHUNK,
                    help="samples per chunk fed to the detector (a DAQ's buffer); the decisions "
                         "do not depend on it, the time a node can have them does")
    ap.add_argument("--snr", type=float, nargs="+", default=[10.0, 20.0, 30.0])
    ap.add_argument("--factors", type=float, nargs="+", default=[2.0, 3.0])
    ap.add_argument("--false-alarm-minutes", type=float, default=10.0)
    ap.add_argument("--step-minutes", type=float, default=2.0,
                    help="stable cuts with hard depth steps (10 %% <-> 90 %% of the limit every 0.5 s)")
    ap.add_argument("--false-alarm-target-minutes", type=float, default=10.0,
                    help="the zero-false-alarm span the amplitude bound assumes (issue 9: 10 min)")
    ap.add_argument("--speed-ripple", type=float, nargs=2, default=[0.0, 0.0],
                    metavar=("FRACTION", "HZ"),
                    help="true spindle-speed ripple (1 + a sin 2 pi f t) in the latency, "
                         "false-alarm, depth-step and engagement cuts (the readings follow it)")
    ap.add_argument("--engagement-minutes", type=float, default=2.0,
                    help="stable cuts whose radial engagement steps and ramps at constant depth")
    ap.add_argument("--masked-only", action="store_true",
                    help="the detector without harmonic removal: every analysis listens in the "
                         "masked spectrum (DetectorSettings.harmonic_removal=False, the default "
                         "before it)")
    ap.add_argument("--latency-ringing", action="store_true",
                    help="the latency cases' depth step kicks the least-damped mode and the "
                         "chatter grows from that kick (SyntheticCut.step_ringing), not from "
                         "the noise-level seed")
    ap.add_argument("--step-ringing", action="store_true",
                    help="the depth steps and engagement changes ring the least-damped mode "
                         "(SyntheticCut.step_ringing); without it the depth steps run twice, "
                         "plain and ringing")
    args = ap.parse_args()

    m, cfg, st, teeth, freqs, speeds = bench_setup(args.map, args.speeds)
    settings = DetectorSettings(FS, teeth, harmonic_removal=not args.masked_only)
    cache: dict = {}

    print(f"map {args.map}: {teeth} teeth; {FS:g} Hz, {args.chunk}-sample chunks; detector "
          f"threshold {settings.threshold_db:g} dB, release {settings.release_db:g} dB, "
          f"window {settings.window_revolutions():g} revolutions (>= "
          f"{1.5 * settings.min_segment_s * 1e3:.0f} ms)")
    print()
    print("latency (depth step at 0.5 s into factor x the map's limit; onset = generator's"
          + ("; the step kicks the least-damped mode and the chatter grows from the kick"
             if args.latency_ringing else "")
          + (f"; speed ripple {100 * args.speed_ripple[0]:g} % at {args.speed_ripple[1]:g} Hz)"
             if args.speed_ripple[0] else ")"))
    print(f"{'speed':>7} {'f_spin':>7} {'factor':>6} {'SNR':>4} {'sigma':>7} {'f_c':>6} "
          f"{'latency':>9} {'revs':>6} {'target':>8} {'met':>4} {'bound':>6} {'to harm':>7}  measured f")
    print(f"{'rad/s':>7} {'Hz':>7} {'':>6} {'dB':>4} {'1/s':>7} {'Hz':>6} {'ms':>9} {'':>6} "
          f"{'ms':>8} {'':>4} {'ms':>6} {'bins':>7}")
    rows = []
    t_start = time.perf_counter()
    for speed in speeds:
        lim = limit(m, float(speed))
        for factor in args.factors:
            for snr in args.snr:
                cut = SyntheticCut(FS, 1.5, [(0.0, float(speed))],
                                   [(0.0, 0.5 * lim), (0.5, 0.5 * lim), (0.5005, factor * lim)],
                                   snr_db=snr, seed=int(speed) * 7 + int(snr) + int(10 * factor),
                                   speed_ripple=tuple(args.speed_ripple),
                                   step_ringing=args.latency_ringing)
                sig = synthesise(cut, st, cfg.cutting, cache)
                if not sig.chatters:
                    print(f"{speed:7.0f} {'':>7} {factor:6.1f} {snr:4.0f}  (time-domain model: "
                          f"stable at this depth, not a chatter case)")
                    continue
                det = detect_signal(sig.x, settings, sig.speed_readings, freqs,
                                    speed_times_s=sig.speed_times_s, chunk=args.chunk)
                on = next((e for e in det.events if e.kind == "onset" and e.t_s > sig.onset_s),
                          None)
                early = [e for e in det.events if e.kind == "onset" and e.t_s <= sig.onset_s]
                f_spin = speed / (2 * math.pi)
                target = max(10.0 / f_spin, 0.1)
                p = max(sig.points, key=lambda q: q.growth_rate_per_s)
                lat = None if on is None or on.t_s - sig.onset_s > 1.0 else on.t_s - sig.onset_s
                # the decision exists only once the chunk holding its last sample has arrived
                avail = None if lat is None else \
                    math.ceil(on.t_s * FS / args.chunk - 1e-9) * args.chunk / FS - sig.onset_s
                bound = sig.amplitude_bound_s(60.0 * args.false_alarm_target_minutes)
                rows.append((speed, factor, snr, p.growth_rate_per_s, lat, target, bool(early), bound,
                             avail))
                print(f"{speed:7.0f} {f_spin:7.1f} {factor:6.1f} {snr:4.0f} "
                      f"{p.growth_rate_per_s:7.1f} {p.frequency_hz:6.0f} "
                      + (f"{lat * 1e3:9.0f} {lat * f_spin:6.1f}" if lat is not None else
                         f"{'missed':>9} {'':>6}")
                      + f" {target * 1e3:8.0f} {('yes' if lat is not None and lat <= target else 'no'):>4}"
                      + (f" {bound * 1e3:6.0f}" if bound is not None else f" {'-':>6}")
                      + f" {harmonic_bins(settings, speed, p.frequency_hz):7.1f}"
                      + (f"  {on.chatter_frequency_hz:.0f} Hz" if on is not None else "")
                      + (f"  (chunk end +{(avail - lat) * 1e3:.0f} ms)" if avail is not None else "")
                      + ("  (EARLY decision before the onset!)" if early else ""))
    n = len(rows)
    found = [r for r in rows if r[4] is not None]
    met = [r for r in found if r[4] <= r[5]]
    early = sum(r[6] for r in rows)
    lats = np.array([r[4] for r in found]) if found else np.zeros(0)
    print()
    print(f"chatter cases: {n}; detected within 1 s: {len(found)} ({100.0 * len(found) / max(n, 1):.1f} %, "
          f"target >= 95 %); within max(10 rev, 100 ms): {len(met)} "
          f"({100.0 * len(met) / max(n, 1):.1f} %); decisions before the onset: {early}")
    if lats.size:
        print(f"latency median {np.median(lats) * 1e3:.0f} ms, p90 {np.percentile(lats, 90) * 1e3:.0f} ms, "
              f"max {lats.max() * 1e3:.0f} ms (to the decision's last sample)")
        avails = np.array([r[8] for r in found])
        print(f"at the end of the {args.chunk}-sample chunk that carries that sample (the earliest a node "
              f"fed such chunks can decide): median {np.median(avails) * 1e3:.0f} ms, p90 "
              f"{np.percentile(avails, 90) * 1e3:.0f} ms, max {avails.max() * 1e3:.0f} ms; within "
              f"target {sum(r[8] <= r[5] for r in found)}/{n}")
    bounded = [r for r in rows if r[7] is not None]
    out_of_reach = [r for r in bounded if r[7] > r[5]]
    print(f"amplitude bound (the coherent main line above the largest envelope the stable seed reaches "
          f"in {args.false_alarm_target_minutes:g} min; SyntheticSignal.amplitude_bound_s): "
          f"beyond the target in {len(out_of_reach)}/{n} cases"
          + (" (" + ", ".join(f"{r[0]:.0f} rad/s {r[1]:g}x sigma {r[3]:.0f}" for r in out_of_reach) + ")"
             if out_of_reach else ""))
    extra = [r[4] - r[7] for r in bounded if r[4] is not None]
    if extra:
        print(f"detector's own delay (latency - bound): median {np.median(extra) * 1e3:.0f} ms, "
              f"p90 {np.percentile(extra, 90) * 1e3:.0f} ms, max {max(extra) * 1e3:.0f} ms; within target "
              f"among the cases the bound allows: {sum(r[4] is not None and r[4] <= r[5] for r in bounded if r[7] <= r[5])}"
              f"/{len(bounded) - len(out_of_reach)}")
    for snr in args.snr:
        sel = [r for r in rows if r[2] == snr]
        ok = [r for r in sel if r[4] is not None]
        print(f"  SNR {snr:4.0f} dB: detected {len(ok)}/{len(sel)}, within target "
              f"{sum(r[4] <= r[5] for r in ok)}/{len(sel)}"
              + (f", median {np.median([r[4] for r in ok]) * 1e3:.0f} ms" if ok else ""))
    for factor in args.factors:
        sel = [r for r in rows if r[1] == factor]
        ok = [r for r in sel if r[4] is not None]
        sig_med = np.median([r[3] for r in sel]) if sel else float("nan")
        print(f"  depth {factor:g} x limit (median sigma {sig_med:.0f} 1/s): detected {len(ok)}/{len(sel)}, "
              f"within target {sum(r[4] <= r[5] for r in ok)}/{len(sel)}")
    print(f"(latency part: {time.perf_counter() - t_start:.0f} s)")

    # ---------------------------------------------------------------- false alarms
    print()
    ripple = (f", speed ripple {100 * args.speed_ripple[0]:g} % at {args.speed_ripple[1]:g} Hz"
              if args.speed_ripple[0] else "")
    print(f"false alarms: stable cuts at half the limit, runout 10 %, SNR 40 dB{ripple}, "
          f"{args.false_alarm_minutes:g} min in 30 s pieces")
    cand = np.linspace(speeds[0], speeds[-1], 300)
    rec = st.receptance(np.outer(cand, teeth * np.arange(1, 3)), cand)
    resonant = cand[np.argsort(np.abs(rec.yy).max(axis=1))[::-1]]
    picks = []
    for s in resonant:
        if all(abs(s - q) > 0.05 * q for q in picks):
            picks.append(float(s))
        if len(picks) >= 3:
            break
    fa_speeds = picks + [float(s) for s in speeds]
    pieces = int(math.ceil(args.false_alarm_minutes * 2))
    alarms = 0
    total_s = 0.0
    analyses = 0
    cost = []
    for k in range(pieces):
        speed = fa_speeds[k % len(fa_speeds)]
        lim = limit(m, speed)
        cut = SyntheticCut(FS, 30.0, [(0.0, speed)], [(0.0, 0.5 * lim)], snr_db=40.0, runout=0.1,
                           seed=1000 + k, speed_ripple=tuple(args.speed_ripple))
        sig = synthesise(cut, st, cfg.cutting, cache)
        if sig.chatters:
            print(f"  {speed:7.0f} rad/s: the time-domain model chatters at half the map's limit; skipped")
            continue
        t0 = time.perf_counter()
        det, n_on = false_alarms_in(sig, settings, freqs, f"{speed:.0f} rad/s")
        cost.append((time.perf_counter() - t0) / (sig.x.size / CHUNK))
        alarms += n_on
        total_s += cut.duration_s
        analyses += det.analyses
    print(f"  {total_s / 60:.1f} min of stable signal at {len(set(fa_speeds))} speeds "
          f"({', '.join(f'{s:.0f}' for s in fa_speeds[:3])} rad/s resonant), {analyses} analyses: "
          f"{alarms} false alarms (target 0)")
    if cost:
        print(f"  detector cost: {np.median(cost) * 1e3:.2f} ms per {CHUNK}-sample chunk (median; "
              f"a chunk is {CHUNK / FS * 1e3:.1f} ms of signal)")
    if args.step_minutes > 0:
        step_false_alarms(args.step_minutes, fa_speeds, m, st, cfg, settings, freqs, cache,
                          ringing=args.step_ringing, ripple=args.speed_ripple)
        if not args.step_ringing:
            # the same steps ringing the least-damped mode, always: a change that only the
            # ringing cuts catch (the harmonic removal's 25 false alarms) went unseen for
            # sessions while runs left --step-ringing out
            step_false_alarms(args.step_minutes, fa_speeds, m, st, cfg, settings, freqs, cache,
                              ringing=True, ripple=args.speed_ripple)
    if args.engagement_minutes > 0:
        engagement_false_alarms(args.engagement_minutes, fa_speeds, m, st, cfg, settings, freqs,
                                cache, ringing=args.step_ringing, ripple=args.speed_ripple)
    return 0


def false_alarms_in(sig, settings, freqs, where: str):
    """The detector over a stable cut: (detector, number of onsets), the first printed."""
    det = detect_signal(sig.x, settings, sig.speed_readings, freqs,
                        speed_times_s=sig.speed_times_s, chunk=CHUNK)
    onsets = [e for e in det.events if e.kind == "onset"]
    if onsets:
        e = onsets[0]
        level = "" if e.indicator_db is None else f", {e.indicator_db:.1f} dB"
        print(f"  FALSE ALARM at {where}, t = {e.t_s:.3f} s, {e.chatter_frequency_hz:.0f} Hz"
              f"{level}, heard {e.heard}")
    return det, len(onsets)


def engagement_false_alarms(minutes, fa_speeds, m, st, cfg, settings, freqs, cache,
                            ringing=False, ripple=(0.0, 0.0)) -> None:
    """Stable cuts at half the map's limit whose radial engagement changes at constant
    depth (``SyntheticCut.engagement_knots``: the arc's far edge stepping every 0.5 s
    between the configuration's and two thirds of its arc, or ramping between it and
    half of it over 1 s and held 1 s, in turn), runout 10 %, uneven teeth 5 %, SNR 40 dB,
    30 s pieces: false alarms (the forced response follows the engagement; the
    regenerative part keeps the configuration's)."""
    c = cfg.cutting
    a0, b0 = float(c.entry_angle_deg), float(c.exit_angle_deg)
    print()
    print(f"engagement changes: stable cuts at half the limit, the arc {a0:g}-{b0:g} deg stepping "
          f"to {a0:g}-{a0 + 2 * (b0 - a0) / 3:g} deg every 0.5 s or ramping to {a0:g}-"
          f"{a0 + (b0 - a0) / 2:g} deg over 1 s, runout 10 %, uneven teeth 5 %, SNR 40 dB, "
          f"{minutes:g} min in 30 s pieces" + ("; each change rings the least-damped mode"
                                                if ringing else "") + _ripple_text(ripple))
    alarms = steps = 0
    total = 0.0
    for k in range(int(math.ceil(minutes * 2))):
        speed = fa_speeds[k % len(fa_speeds)]
        lim = limit(m, speed)
        if k % 2 == 0:
            narrow = a0 + 2 * (b0 - a0) / 3
            knots = []
            for j in range(60):                  # held 0.4995 s, stepped in 0.5 ms
                e = b0 if j % 2 == 0 else narrow
                knots += [(0.5 * j, a0, e), (0.5 * j + 0.4995, a0, e)]
            what = "steps"
        else:
            half = a0 + (b0 - a0) / 2
            knots = [(float(t), a0, b0 if ((t + 1) // 2) % 2 == 0 else half) for t in range(31)]
            what = "ramps"
        offsets = tuple(0.05 * np.random.default_rng(5000 + k).standard_normal(c.teeth))
        cut = SyntheticCut(FS, 30.0, [(0.0, speed)], [(0.0, 0.5 * lim)], snr_db=40.0, runout=0.1,
                           seed=5000 + k, tooth_offsets=offsets, engagement_knots=tuple(knots),
                           step_ringing=ringing, speed_ripple=tuple(ripple))
        sig = synthesise(cut, st, cfg.cutting, cache)
        if sig.chatters:
            print(f"  {speed:7.0f} rad/s: the time-domain model chatters at half the map's limit; skipped")
            continue
        _, n_on = false_alarms_in(sig, settings, freqs, f"{speed:.0f} rad/s ({what})")
        alarms += n_on
        steps += 59 if what == "steps" else 0
        total += cut.duration_s
    print(f"  {total / 60:.1f} min, {steps} engagement steps and {int(total / 60 * 15)} ramps: "
          f"{alarms} false alarms (target 0)")


def _ripple_text(ripple) -> str:
    return f"; speed ripple {100 * ripple[0]:g} % at {ripple[1]:g} Hz" if ripple[0] else ""


def step_false_alarms(minutes, fa_speeds, m, st, cfg, settings, freqs, cache, ringing=False,
                      ripple=(0.0, 0.0)) -> None:
    """Stable cuts whose depth steps hard (0.5 ms) between 10 % and 90 % of the map's
    limit every 0.5 s, runout 10 %, SNR 40 dB, 30 s pieces: false alarms with the
    step guard (the default) and without it (``transient_db=0``) on the same signals,
    and the share of analyses that waited for steady cutting."""
    print()
    print(f"depth steps: stable cuts stepping 10 % <-> 90 % of the limit every 0.5 s (0.5 ms "
          f"steps), runout 10 %, SNR 40 dB, {minutes:g} min in 30 s pieces"
          + ("; each step rings the least-damped mode" if ringing else "") + _ripple_text(ripple))
    off = replace(settings, transient_db=0.0)
    alarms = {"guard": 0, "off": 0}
    waited = analysed = steps = 0
    total = 0.0
    for k in range(int(math.ceil(minutes * 2))):
        speed = fa_speeds[k % len(fa_speeds)]
        lim = limit(m, speed)
        depth = [(0.0, 0.1 * lim)]
        for j in range(1, 60):
            a, b = (0.1, 0.9) if j % 2 else (0.9, 0.1)
            depth += [(0.5 * j, a * lim), (0.5 * j + 5e-4, b * lim)]
        cut = SyntheticCut(FS, 30.0, [(0.0, speed)], depth, snr_db=40.0, runout=0.1, seed=3000 + k,
                           step_ringing=ringing, speed_ripple=tuple(ripple))
        sig = synthesise(cut, st, cfg.cutting, cache)
        if sig.chatters:
            print(f"  {speed:7.0f} rad/s: the time-domain model chatters at 90 % of the map's limit; skipped")
            continue
        for name, sett in (("guard", settings), ("off", off)):
            det = ChatterDetector(sett, freqs, keep_spectrum=False)
            states = []
            orig = det._analyse

            def spy(t, _orig=orig, _states=states):
                out = _orig(t)
                _states.append(out.status == "waiting" and "stepped" in out.reason)
                return out

            det._analyse = spy
            feed_signal(det, sig.x, sig.speed_readings, CHUNK, sig.speed_times_s)
            n_on = sum(e.kind == "onset" for e in det.events)
            alarms[name] += n_on
            if name == "guard":
                waited += sum(states)
                analysed += len(states)
                if n_on:
                    e = next(e for e in det.events if e.kind == "onset")
                    print(f"  FALSE ALARM at {speed:.0f} rad/s, t = {e.t_s:.3f} s, "
                          f"{e.chatter_frequency_hz:.0f} Hz, {e.indicator_db:.1f} dB")
        steps += 59
        total += cut.duration_s
    print(f"  {total / 60:.1f} min, {steps} steps: {alarms['guard']} false alarms with the step "
          f"guard (target 0), {alarms['off']} without it; {100.0 * waited / max(analysed, 1):.0f} % "
          f"of the analyses waited for steady cutting after a step")


if __name__ == "__main__":
    sys.exit(main())
