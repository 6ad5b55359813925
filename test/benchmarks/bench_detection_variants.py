"""Faster chatter decisions, measured: detector variants beside the default detector.

    python test/benchmarks/bench_detection_variants.py [--map bags/stability_map.json.gz]
        [--false-alarm-minutes 10]

The same cases as ``bench_detection.py`` (45 depth steps into 2x / 3x the map's limit at
8 speeds and SNR 10/20/30 dB; stable cuts with 10 % runout at 40 dB SNR, 30 s pieces),
synthesised once, then run through each variant:

* ``default``   -- the node's detector (``DetectorSettings`` defaults);
* ``no step guard`` -- ``transient_db=0``: decisions also from windows that hold the
  depth step (``bench_detection.py --step-minutes`` counts its false alarms on stable
  cuts with steps; these stable cuts have none);
* ``hop/8``     -- analyses every 1/8 segment instead of 1/4;
* ``1 segment`` -- the newest segment alone (no Welch averaging: +3 dB on a growing line);
* ``growth``    -- a second, early decision: indicator >= ``warn`` dB and rising at every
  analysis over the minimum duration by >= ``rise`` dB at a steady frequency (+-2 bins),
  on top of the level rule -- regenerative chatter grows exponentially, forced vibration
  does not;
* ``growth strict`` -- the same with 12 dB / 10 dB rise over max(8 revolutions, 50 ms);
* ``segments <= 50 ms`` -- segments of at most 50 ms (whole revolutions, at least 4): the
  16-revolution segment is 126 ms at 800 rad/s, longer than the target itself, and the
  step guard waits for one whole segment after a depth step;
* ``min segment 30 ms`` -- ``min_segment_s`` 0.03 instead of 0.04 (above 2400 rad/s the
  40 ms floor, not 16 revolutions, sets the segment).

``--variants NAME ...`` runs only those (and the default).

Also printed for the default detector: how close the stable cuts come to its threshold
(maximum indicator, analyses at or above the threshold, longest such run), i.e. the
margin its zero false alarms rest on.  These variants are measurements of designs, not
the node's detector (they subclass its analysis loop, so they follow it).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_detection import CHUNK, FS, bench_setup, limit  # noqa: E402
from chatter_monitor.detection.detector import (ChatterDetector, DetectorSettings, Event,  # noqa: E402
                                                feed_signal)
from chatter_monitor.detection.synthetic import SyntheticCut, synthesise  # noqa: E402


class Variant(ChatterDetector):
    """The default detector with a different hop and an optional growth decision."""

    hop_div = 4              # analyses per segment
    warn_db = None           # growth decision off
    rise_db = 6.0
    span_revolutions = 3.0
    span_s = 0.02
    dip_db = 0.0             # allowed dip between consecutive analyses

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.history: list[tuple[float, float, float]] = []

    def _hop(self, speed):
        if speed is None or speed <= 0:
            return 1024
        return max(64, self.settings.segment(speed) // self.hop_div)

    def _decide(self, t, indicator, peak, speed, *rest):
        h = self.history
        h.append((t, indicator, peak))
        was = self.chatter
        super()._decide(t, indicator, peak, speed, *rest)   # (rest: the half-tooth rise, heard)
        if self.warn_db is None or was or self.chatter or indicator < self.warn_db:
            return
        span = max(self.span_s, self.span_revolutions * 2 * math.pi / speed)
        df = self.settings.sample_rate_hz / self.settings.segment(speed)
        older = [r for r in h if r[0] < t - span - 1e-9]
        if not older:
            return
        win = [older[-1]] + [r for r in h if r[0] >= t - span - 1e-9]
        vals = [r[1] for r in win]
        if len(vals) < 3 or vals[-1] - vals[0] < self.rise_db:
            return
        if any(b < a - self.dip_db for a, b in zip(vals, vals[1:])):
            return
        if any(abs(r[2] - peak) > 2 * df for r in win[1:]):
            return
        self.chatter = True
        self.onset_s = t
        self.events.append(Event("onset", t, peak, indicator, speed))


class CappedSettings(DetectorSettings):
    """Segments of at most ``MAX_SEGMENT_S`` (whole revolutions, at least 4)."""

    MAX_SEGMENT_S = 0.05

    def segment(self, speed_rad_s: float) -> int:
        f = speed_rad_s / (2 * math.pi)
        if f <= 0:
            return super().segment(speed_rad_s)
        revs = min(self.segment_revolutions, max(4.0, math.floor(self.MAX_SEGMENT_S * f)))
        return max(int(math.ceil(revs * self.sample_rate_hz / f)), 256,
                   int(math.ceil(self.min_segment_s * self.sample_rate_hz)))


VARIANTS = {
    "default": {},
    "no step guard": {"transient_db": 0.0},
    "hop/8": {"hop_div": 8},
    "1 segment": {"segments": 1},
    "growth 10/6 dB": {"hop_div": 8, "warn_db": 10.0, "rise_db": 6.0},
    "growth strict": {"hop_div": 8, "warn_db": 12.0, "rise_db": 10.0, "span_revolutions": 8.0,
                      "span_s": 0.05, "dip_db": 1.0},
    "segments <= 50 ms": {"settings_class": CappedSettings},
    "min segment 30 ms": {"min_segment_s": 0.03},
}
CLASS_KEYS = ("hop_div", "warn_db", "rise_db", "span_revolutions", "span_s", "dip_db",
              "settings_class")


def run(name, teeth, freqs, sig):
    spec = VARIANTS[name]
    cls = type("V", (Variant,), {k: v for k, v in spec.items() if k in CLASS_KEYS})
    settings = spec.get("settings_class", DetectorSettings)(
        FS, teeth, **{k: v for k, v in spec.items() if k not in CLASS_KEYS})
    det = cls(settings, freqs, keep_spectrum=False)
    t0 = time.perf_counter()
    feed_signal(det, sig.x, sig.speed_readings, CHUNK, sig.speed_times_s)
    return det, (time.perf_counter() - t0) / math.ceil(sig.x.size / CHUNK)


def longest_run(flags: np.ndarray) -> int:
    """Length of the longest run of True in ``flags``."""
    edges = np.flatnonzero(np.diff(np.r_[0, flags.astype(int), 0]))
    return int((edges[1::2] - edges[::2]).max()) if edges.size else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default=str(ROOT / "bags" / "stability_map.json.gz"))
    ap.add_argument("--false-alarm-minutes", type=float, default=10.0)
    ap.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS),
                    metavar="NAME", help="only these variants (and the default): "
                                         + ", ".join(VARIANTS))
    args = ap.parse_args()
    m, cfg, st, teeth, freqs, speeds = bench_setup(args.map, 8)
    cache: dict = {}

    print("synthesising the latency cases ...", flush=True)
    cases = []
    for speed in speeds:
        lim = limit(m, float(speed))
        for factor in (2.0, 3.0):
            for snr in (10.0, 20.0, 30.0):
                cut = SyntheticCut(FS, 1.5, [(0.0, float(speed))],
                                   [(0.0, 0.5 * lim), (0.5, 0.5 * lim), (0.5005, factor * lim)],
                                   snr_db=snr, seed=int(speed) * 7 + int(snr) + int(10 * factor))
                sig = synthesise(cut, st, cfg.cutting, cache)
                if sig.chatters:
                    cases.append((float(speed), sig))
    print(f"synthesising {args.false_alarm_minutes:g} min of stable cuts ...", flush=True)
    cand = np.linspace(speeds[0], speeds[-1], 300)
    rec = st.receptance(np.outer(cand, teeth * np.arange(1, 3)), cand)
    picks: list[float] = []
    for s in cand[np.argsort(np.abs(rec.yy).max(axis=1))[::-1]]:
        if all(abs(s - q) > 0.05 * q for q in picks):
            picks.append(float(s))
        if len(picks) >= 3:
            break
    fa_speeds = picks + [float(s) for s in speeds]
    stable = []
    for k in range(int(math.ceil(args.false_alarm_minutes * 2))):
        speed = fa_speeds[k % len(fa_speeds)]
        cut = SyntheticCut(FS, 30.0, [(0.0, speed)], [(0.0, 0.5 * limit(m, speed))], snr_db=40.0,
                           runout=0.1, seed=1000 + k)
        sig = synthesise(cut, st, cfg.cutting, cache)
        if not sig.chatters:
            stable.append((speed, sig))
    minutes = sum(s.x.size for _, s in stable) / FS / 60

    print()
    print(f"{len(cases)} chatter cases, {minutes:.1f} min of stable signal; target: decision within "
          f"max(10 rev, 100 ms) of the generator's onset, 0 false alarms, >= 95 % detected")
    print(f"{'variant':>16} {'detected':>9} {'in target':>10} {'median':>7} {'p90':>6} {'max':>6} "
          f"{'false alarms':>13} {'ms/chunk':>9}")
    margin = None
    for name in ["default"] + [v for v in args.variants if v != "default"]:
        lats, met, early = [], 0, 0
        for speed, sig in cases:
            det, _ = run(name, teeth, freqs, sig)
            on = next((e for e in det.events if e.kind == "onset" and e.t_s > sig.onset_s), None)
            early += any(e.kind == "onset" and e.t_s <= sig.onset_s for e in det.events)
            if on is not None and on.t_s - sig.onset_s <= 1.0:
                lat = on.t_s - sig.onset_s
                lats.append(lat)
                met += lat <= max(10.0 * 2 * math.pi / speed, 0.1)
        alarms, cost, values = 0, [], []
        for speed, sig in stable:
            det, c = run(name, teeth, freqs, sig)
            cost.append(c)
            alarms += sum(e.kind == "onset" for e in det.events)
            if name == "default":
                values.append(np.array([r[1] for r in det.history]))
        if values:
            v = np.concatenate(values)
            margin = (v.max(), int((v >= DetectorSettings.threshold_db).sum()), v.size,
                      max(longest_run(a >= DetectorSettings.threshold_db) for a in values))
        L = np.array(lats) * 1e3
        print(f"{name:>16} {len(lats):>4}/{len(cases):<4} {met:>4} ({100 * met / len(cases):3.0f} %) "
              f"{np.median(L):5.0f} ms {np.percentile(L, 90):4.0f} {L.max():6.0f} "
              f"{alarms:>6}{' (+%d early)' % early if early else '':>7} {np.median(cost) * 1e3:8.2f}",
              flush=True)
    if margin is not None:
        print()
        thr = DetectorSettings.threshold_db
        print(f"default detector on the stable cuts: indicator max {margin[0]:.1f} dB (threshold {thr:g} dB), "
              f"{margin[1]} of {margin[2]} analyses at or above it, longest run "
              f"{margin[3]} consecutive analyses"
              + (" -- held off only by the minimum duration" if margin[1] else
                 f" -- {thr - margin[0]:.1f} dB below the threshold"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
