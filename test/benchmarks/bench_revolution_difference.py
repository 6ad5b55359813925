"""Would one-revolution differencing beat the detector's latency floors?  An offline
measurement of a design, not the node's detector.

    python test/benchmarks/bench_revolution_difference.py [--revolutions 8]
        [--stable-s 20] [--speed-ripple FRACTION HZ]

Every forced (synchronous) component repeats once per spindle revolution, so
y(t) = x(t) - x(t - T), T = 1 / f_spin, removes all of them at once -- and a depth or
engagement step leaves y disturbed for one revolution only, where the spectral comb
needs a whole 16-revolution segment after it (126 ms at 800 rad/s) and chatter within a
few bins of a harmonic waits for the 4x longer analysis (436-599 ms at 1074 rad/s).
A line at f passes with gain 2 |sin(pi f / f_spin)|, and so does the noise there: the
spectrum is divided by that gain squared (whitened) before the indicator.

Here T is the mean of the speed readings over the cut (their noise, 2e-4 per reading,
averages to ~1e-5; a real spindle drifts), the delay an exact FFT phase shift of the
whole signal, and the indicator the detector's: the strongest line in the map's
listening bands over the median floor, in dB over the noise in 25 Hz, Welch of two
``--revolutions`` segments, with +-2 bins around each spindle harmonic left out (the
residuals of the period's error).  A decision: the indicator at or over 15 dB for the
minimum duration (max(10 ms, 3 revolutions), on a 5 ms grid), from windows wholly one
revolution after the step.

Printed: per latency case of ``bench_detection.py`` the default detector's latency and
the differenced one's; over ``--stable-s`` of stable cuts (half the limit, 10 % runout,
40 dB SNR) at each benchmark speed the largest differenced indicator and its decisions
(false alarms).  ``--speed-ripple a f``: the true speed ripples (1 + a sin 2 pi f t),
which no constant T follows.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_detection import CHUNK, FS, bench_setup, limit  # noqa: E402
from chatter_monitor.detection.detector import DetectorSettings, detect_signal  # noqa: E402
from chatter_monitor.detection.listening import listening_mask  # noqa: E402
from chatter_monitor.detection.spectrum import noise_floor, segment_psds, window_samples  # noqa: E402
from chatter_monitor.detection.synthetic import SyntheticCut, synthesise  # noqa: E402

THRESHOLD_DB = 15.0
GRID_S = 0.005


def delayed(x: np.ndarray, tau_s: float) -> np.ndarray:
    """x delayed by tau_s (fractional: a phase shift on a zero-padded FFT)."""
    n = 1 << int(math.ceil(math.log2(2 * x.size)))
    f = np.fft.rfftfreq(n, 1.0 / FS)
    return np.fft.irfft(np.fft.rfft(x, n) * np.exp(-2j * np.pi * f * tau_s), n)[:x.size]


def indicators(y: np.ndarray, f_spin: float, predicted: np.ndarray, seg: int,
               t_from: float, t_to: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, indicator dB) of the differenced signal y on the GRID_S grid."""
    need = window_samples(seg, 2)
    ts, vals = [], []
    ref = 10 * math.log10(seg / FS * 25.0)
    for t in np.arange(t_from, t_to, GRID_S):
        e = int(round(t * FS))
        if e - need < 0 or e > y.size:
            continue
        freqs, psds = segment_psds(y[e - need:e], FS, seg, 2)
        # whitened: the difference multiplies every density by 4 sin^2(pi f / f_spin) --
        # white noise too, 4x between the harmonics and 0 on them (unwhitened, the
        # median floor sat at 2x and a stable mode's noise-excited response between
        # two harmonics stood 3 dB high: 15.9 dB in 80 s of stable cuts)
        gain = 4 * np.sin(np.pi * freqs / f_spin) ** 2
        psd = psds.mean(axis=0) / np.maximum(gain, 1e-3)
        df = freqs[1] - freqs[0]
        k = np.rint(freqs / f_spin)
        free = np.abs(freqs - k * f_spin) > 2 * df
        floor = noise_floor(psd, free)
        listen, _ = listening_mask(freqs, predicted, 0.15, 20.0, 0.45 * FS)
        cand = listen & free
        if not cand.any():
            continue
        ts.append(t)
        vals.append(10 * math.log10(float(np.max(np.where(cand, psd / floor, 0.0)))) - ref)
    return np.array(ts), np.array(vals)


def decisions(ts: np.ndarray, vals: np.ndarray, hold: float) -> list[float]:
    """Times the indicator has stayed at or over THRESHOLD_DB for ``hold`` s (one per
    episode: an episode ends when it falls under the threshold)."""
    out, above, decided = [], None, False
    for t, v in zip(ts, vals):
        if v < THRESHOLD_DB:
            above, decided = None, False
            continue
        above = t if above is None else above
        if not decided and t - above >= hold - 1e-9:
            out.append(float(t))
            decided = True
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default=str(ROOT / "bags" / "stability_map.json.gz"))
    ap.add_argument("--revolutions", type=float, nargs="+", default=[8.0])
    ap.add_argument("--stable-s", type=float, default=20.0)
    ap.add_argument("--speed-ripple", type=float, nargs=2, default=[0.0, 0.0])
    ap.add_argument("--skip-latency", action="store_true")
    args = ap.parse_args()
    m, cfg, st, teeth, freqs, speeds = bench_setup(args.map, 8)
    settings = DetectorSettings(FS, teeth)
    cache: dict = {}
    ripple = tuple(args.speed_ripple)
    revs = args.revolutions
    print("latency (ms from the generator's onset; target max(10 rev, 100 ms)): default detector | "
          + " | ".join(f"differenced, {r:g}-rev segments" for r in revs))
    met = {r: 0 for r in revs + ["default"]}
    n = 0
    for speed in ([] if args.skip_latency else speeds):
        f_true = speed / (2 * math.pi)
        lim = limit(m, float(speed))
        hold = max(0.01, 3.0 / f_true)
        target = max(10.0 / f_true, 0.1)
        for factor in (2.0, 3.0):
            for snr in (10.0, 20.0, 30.0):
                cut = SyntheticCut(FS, 1.5, [(0.0, float(speed))],
                                   [(0.0, 0.5 * lim), (0.5, 0.5 * lim), (0.5005, factor * lim)],
                                   snr_db=snr, seed=int(speed) * 7 + int(snr) + int(10 * factor),
                                   speed_ripple=ripple)
                sig = synthesise(cut, st, cfg.cutting, cache)
                if not sig.chatters:
                    continue
                n += 1
                det = detect_signal(sig.x, settings, sig.speed_readings, freqs,
                                    speed_times_s=sig.speed_times_s, chunk=CHUNK)
                on = next((e for e in det.events if e.kind == "onset" and e.t_s > sig.onset_s), None)
                cells = []
                lat = None if on is None else on.t_s - sig.onset_s
                met["default"] += lat is not None and lat <= target
                cells.append("missed" if lat is None else f"{lat * 1e3:4.0f}")
                f_spin = float(np.mean(sig.speed_readings)) / (2 * math.pi)
                y = sig.x - delayed(sig.x, 1.0 / f_spin)
                for r in revs:
                    seg = max(256, int(round(r * FS / f_spin)))
                    t0 = sig.onset_s + 1.0 / f_spin + window_samples(seg, 2) / FS
                    ts, vals = indicators(y, f_spin, freqs.at(float(speed)), seg, t0,
                                          sig.onset_s + 1.0)
                    d = decisions(ts, vals, hold)
                    late = d[0] - sig.onset_s if d else None
                    met[r] += late is not None and late <= target
                    cells.append("missed" if late is None else f"{late * 1e3:4.0f}")
                print(f"  {speed:6.0f} rad/s {factor:g}x {snr:3.0f} dB (target {target * 1e3:3.0f}): "
                      + " | ".join(cells))
    print(f"within target: default {met['default']}/{n}; "
          + ", ".join(f"differenced {r:g} rev {met[r]}/{n}" for r in revs))
    print()
    print(f"stable cuts: half the limit, 10 % runout, 40 dB SNR, {args.stable_s:g} s at each speed"
          + (f", speed ripple {100 * ripple[0]:g} % at {ripple[1]:g} Hz" if ripple[0] else ""))
    for r in revs:
        worst, alarms = -math.inf, 0
        for i, speed in enumerate(speeds):
            lim = limit(m, float(speed))
            cut = SyntheticCut(FS, args.stable_s, [(0.0, float(speed))], [(0.0, 0.5 * lim)],
                               snr_db=40.0, runout=0.1, seed=500 + i, speed_ripple=ripple)
            sig = synthesise(cut, st, cfg.cutting, cache)
            if sig.chatters:
                continue
            f_spin = float(np.mean(sig.speed_readings)) / (2 * math.pi)
            y = sig.x - delayed(sig.x, 1.0 / f_spin)
            seg = max(256, int(round(r * FS / f_spin)))
            ts, vals = indicators(y, f_spin, freqs.at(float(speed)), seg, 0.1, args.stable_s)
            if not vals.size:          # the +-2-bin exclusions cover every listening band
                continue
            worst = max(worst, float(vals.max()))
            alarms += len(decisions(ts, vals, max(0.01, 3.0 * 2 * math.pi / float(speed))))
        print(f"  {r:g}-rev segments: largest indicator {worst:.1f} dB (threshold {THRESHOLD_DB:g}), "
              f"{alarms} false decisions" if math.isfinite(worst) else
              f"  {r:g}-rev segments: nothing to listen to (the harmonics' exclusions cover the bands)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
