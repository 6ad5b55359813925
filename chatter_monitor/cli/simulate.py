"""``chatter-monitor simulate``: time-domain check of one operating point."""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from chatter_monitor.core.errors import ConfigError, SolverError
from chatter_monitor.core.progress import ProgressPrinter
from chatter_monitor.stability.receptance import build_structure
from chatter_monitor.stability.timedomain import simulate
from chatter_monitor.cli.common import (add_config_arguments, add_unit_arguments, display_units, load_config,
                                        print_json)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_arguments(parser)
    parser.add_argument("--speed", type=float, required=True, help="spindle speed, in --speed-unit (default rad_s)")
    parser.add_argument("--depth", type=float, required=True, help="axial depth of cut, in --depth-unit (default m)")
    add_unit_arguments(parser, reads_values=True)
    parser.add_argument("--duration", type=float, default=0.5, help="simulated time, s (default 0.5)")
    parser.add_argument("--csv", metavar="FILE", help="write the tip response (t, y, z in m)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quiet", action="store_true", help="no progress display")


#: simulate()'s parameter names -> this command's options
OPTIONS = {"speed_rad_s": "--speed", "depths_m": "--depth", "duration_s": "--duration",
           "structure": "CONFIG"}

#: Edge limits of the command line (SI): plausible spindle speeds and depths, and a duration
#: that, with timedomain.MAX_STEPS, keeps one run to a few minutes.
SPEED_RANGE_RAD_S = (1.0, 1e6)
DEPTH_RANGE_M = (0.0, 0.5)
MAX_DURATION_S = 10.0


def _check_arguments(args: argparse.Namespace) -> None:
    """Range checks in the units the values were given in; then ``args.speed`` / ``args.depth``
    hold SI (rad/s, m)."""
    u = display_units(args)
    speed_range = tuple(u.speed(v) for v in SPEED_RANGE_RAD_S)
    depth_range = tuple(u.depth(v) for v in DEPTH_RANGE_M)
    for flag, value, (lo, hi), unit in (("--speed", args.speed, speed_range, u.speed_symbol),
                                        ("--depth", args.depth, depth_range, u.depth_symbol),
                                        ("--duration", args.duration, (0.0, MAX_DURATION_S), "s")):
        if not (lo <= value <= hi) or (flag == "--duration" and not value > 0):
            raise ConfigError(f"{flag}: must be within {lo:g} to {hi:g} {unit}"
                              f"{' (and > 0)' if flag == '--duration' else ''}, got {value:g}")
    args.speed, args.depth = float(u.speed_si(args.speed)), float(u.depth_si(args.depth))


def run(args: argparse.Namespace) -> int:
    _check_arguments(args)
    cfg = load_config(args)
    try:
        res = simulate(build_structure(cfg), cfg.cutting, args.speed, [args.depth],
                       duration=args.duration, progress=None if args.quiet else ProgressPrinter())
    except SolverError as exc:           # physics names -> this command's options
        raise exc.for_option(OPTIONS) from None
    if args.csv:
        path = Path(args.csv)
        scale = np.exp(res.log_scale[:, 0])
        try:
            with path.open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["time_s", "tip_y_m", "tip_z_m"])
                for t, y, z, s in zip(res.times, res.tip[:, 0, 0], res.tip[:, 1, 0], scale):
                    w.writerow([f"{t:.9g}", f"{y * s:.9g}", f"{z * s:.9g}"])
        except OSError as exc:
            raise ConfigError(f"--csv {path}: cannot write: {exc.strerror}") from None
    rate = float(res.growth_rate_per_s[0])
    out = {"stable": bool(res.stable[0]), "growth_rate_per_s": rate,
           "speed_rad_s": args.speed, "depth_m": args.depth, "duration_s": args.duration,
           "time_step_s": res.time_step_s, "steps_per_tooth_period": res.steps_per_tooth,
           "steps_in_cut_window": res.steps_in_cut}
    if args.json:
        print_json(out)
        return 0
    print(f"{'stable' if out['stable'] else 'UNSTABLE'}: tip response "
          f"{'decays' if rate < 0 else 'grows'} at {rate:+.3g} 1/s "
          f"({display_units(args).speed_text(args.speed)}, depth {display_units(args).depth_text(args.depth)}, "
          f"{res.times.size - 1} steps of "
          f"{res.time_step_s:.3g} s = {res.steps_per_tooth} per tooth period, "
          f"{res.steps_in_cut} in each tooth's cut)")
    return 0
