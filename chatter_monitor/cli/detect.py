"""``chatter-monitor detect SIGNAL``: chatter detection on a recorded signal, offline.

SIGNAL is a ``.wav`` (mono, or the first channel) or a one-column ``.csv`` of
an accelerometer or microphone at ``--sample-rate-hz``, cut at a constant
spindle speed ``--speed`` (rad/s, or rpm with ``--speed-unit rpm``) with a
``--teeth``-tooth cutter.  With ``--map`` the detector listens around the map's
predicted chatter frequencies at that speed; without, over the whole band.

A speed in the wrong unit would put the spindle harmonics 9.55 times off and make
the cut's own tooth-passing lines read as chatter; when the signal's strong lines
are the harmonics of the same number in the other unit, and not of the speed given,
the command refuses (exit 2) and says which flag to change
(:mod:`chatter_monitor.detection.speed_check`).

``--json`` prints ``chatter`` (bool: a chatter decision was made),
``onset_s`` (time of the first chatter decision from the start of the
signal, or null), ``chatter_frequency_hz`` (at that decision, or null),
``indicator`` (the final indicator, dB over the noise in 25 Hz, or null if the
signal is too short for one), ``threshold`` (dB), plus the decision times,
the data a decision needs and the listening bands.
"""

from __future__ import annotations

import argparse
import math
import sys

from chatter_monitor.cli.common import print_json
from chatter_monitor.core.errors import ConfigError
from chatter_monitor.core.units import SPEED_SYMBOLS, SPEED_UNITS
from chatter_monitor.detection.detector import PERIOD_DOUBLING, DetectorSettings, detect_signal
from chatter_monitor.detection.listening import ChatterFrequencies
from chatter_monitor.detection.signalfile import read_signal
from chatter_monitor.detection.speed_check import unit_slip


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("signal", metavar="SIGNAL", help="signal file: .wav or one-column .csv")
    parser.add_argument("--sample-rate-hz", type=float, required=True,
                        help="sample rate of SIGNAL, Hz (a WAV's own rate must agree)")
    parser.add_argument("--speed", type=float, required=True,
                        help="spindle speed, in --speed-unit (rad/s by default)")
    parser.add_argument("--speed-unit", choices=tuple(SPEED_UNITS), default="rad_s",
                        help="unit of --speed; default rad_s (the project's convention: a "
                             "number typed without a unit flag is SI)")
    parser.add_argument("--teeth", type=int, required=True, help="number of teeth of the cutter")
    parser.add_argument("--map", metavar="MAP",
                        help="stability map: listen around its predicted chatter frequencies")
    parser.add_argument("--threshold-db", type=float, default=DetectorSettings.threshold_db,
                        help=f"indicator threshold, dB over the noise in 25 Hz; default "
                             f"{DetectorSettings.threshold_db:g}")
    parser.add_argument("--release-db", type=float, default=DetectorSettings.release_db,
                        help=f"the indicator must fall below this to clear; default "
                             f"{DetectorSettings.release_db:g}")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.sample_rate_hz) and args.sample_rate_hz > 0):
        raise ConfigError(f"--sample-rate-hz: must be a positive number of Hz, got {args.sample_rate_hz}")
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise ConfigError(f"--speed: must be a positive number of {SPEED_SYMBOLS[args.speed_unit]}, "
                          f"got {args.speed}")
    speed = args.speed * SPEED_UNITS[args.speed_unit]        # rad/s from here on
    f_spin = speed / (2 * math.pi)
    unit = SPEED_SYMBOLS[args.speed_unit]
    if f_spin < DetectorSettings.min_spindle_hz:
        raise ConfigError(f"--speed: {args.speed:g} {unit} is a spindle at rest (under "
                          f"{DetectorSettings.min_spindle_hz:g} revolution a second): nothing to detect")
    if f_spin >= 0.5 * args.sample_rate_hz:
        raise ConfigError(f"--speed: {args.speed:.4g} {unit} turns {f_spin:.4g} times a second, above "
                          f"half the sample rate ({0.5 * args.sample_rate_hz:g} Hz): no spindle "
                          f"harmonic can be told from chatter")
    if args.teeth < 1:
        raise ConfigError(f"--teeth: must be a positive integer, got {args.teeth}")
    x, file_rate = read_signal(args.signal)
    if file_rate is not None and abs(file_rate - args.sample_rate_hz) > 0.5:
        raise ConfigError(f"--sample-rate-hz: {args.sample_rate_hz:g} Hz, but {args.signal} says "
                          f"{file_rate:g} Hz")
    if x.size and not x.max() > x.min():
        raise ConfigError(f"{args.signal}: every sample is {x[0]:.6g}: a dead, disconnected or "
                          f"muted sensor? (a real one always has noise)")
    slip = unit_slip(x, args.sample_rate_hz, speed, args.speed_unit)
    if slip:
        raise ConfigError(f"--speed: {slip}")
    try:
        settings = DetectorSettings(sample_rate_hz=args.sample_rate_hz, teeth=args.teeth,
                                    threshold_db=args.threshold_db, release_db=args.release_db)
    except ConfigError as exc:
        key, _, rest = str(exc).partition(":")
        raise ConfigError(f"--{key.replace('_', '-')}:{rest}") from None
    freqs = None
    if args.map:
        from chatter_monitor.stability.stability_map import StabilityMap
        freqs = ChatterFrequencies(StabilityMap.load(args.map))
    det = detect_signal(x, settings, speed, freqs)
    first = det.first_onset()
    st = det.state
    need = settings.needed_samples(speed)
    result = {
        "chatter": first is not None,
        "onset_s": None if first is None else first.t_s,
        "chatter_frequency_hz": None if first is None else first.chatter_frequency_hz,
        "indicator": st.indicator_db,
        "threshold": settings.threshold_db,
        "release": settings.release_db,
        "chatter_at_end": st.chatter,
        "heard": None if first is None else first.heard,
        "half_tooth_rise_db": st.flip_rise_db,
        "events": [{"kind": e.kind, "t_s": e.t_s, "chatter_frequency_hz": e.chatter_frequency_hz,
                    "indicator": e.indicator_db, "heard": e.heard} for e in det.events],
        "duration_s": x.size / settings.sample_rate_hz,
        "samples": int(x.size),
        "needed_samples": need,
        "needed_s": need / settings.sample_rate_hz,
        "predicted_chatter_frequencies_hz": (freqs.at(speed).tolist() if freqs else []),
        "speed_rad_s": speed,
        "tooth_passing_frequency_hz": args.teeth * speed / (2 * math.pi),
        "status": st.status,
        "reason": st.reason,
    }
    if args.json:
        print_json(result)
        return 0
    if x.size < need:
        print(f"too little signal: {x.size} samples ({result['duration_s'] * 1e3:.0f} ms), a decision "
              f"at {args.speed:g} {SPEED_SYMBOLS[args.speed_unit]} needs {need} ({result['needed_s'] * 1e3:.0f} ms)")
        return 0
    if first is None:
        final = "none" if st.indicator_db is None else f"{st.indicator_db:.1f} dB"
        print(f"no chatter: final indicator {final} (threshold "
              f"{settings.threshold_db:g} dB); {st.reason}")
    elif first.heard == PERIOD_DOUBLING:
        print(f"CHATTER from {first.t_s:.3f} s at {first.chatter_frequency_hz:.0f} Hz: a period "
              f"doubling on a spindle harmonic (risen {settings.flip_rise_db:g} dB or more over "
              f"the stable cut's level); {st.reason}")
    else:
        print(f"CHATTER from {first.t_s:.3f} s at {first.chatter_frequency_hz:.0f} Hz "
              f"(indicator {first.indicator_db:.1f} dB, threshold {settings.threshold_db:g} dB); "
              + (f"final: {st.reason}" if st.indicator_db is None
                 else f"final indicator {st.indicator_db:.1f} dB"))
    for e in det.events[1:]:
        print(f"  {e.kind} at {e.t_s:.3f} s", file=sys.stdout)
    return 0
