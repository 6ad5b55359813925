"""``chatter-monitor check``: one operating point against a stability map.

Exit status (so that a script can gate on it): 0 the point is stable (a
near-limit or near-threshold warning is still 0), 1 it is not stable (inside
an unstable depth interval, or at or above the system instability threshold,
where the bar whirls unstably at any depth), 2 an error (bad arguments or map
file, a speed or depth off the map, an implausible input).
"""

from __future__ import annotations

import argparse
import math

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.monitor.evaluation import ABOVE_THRESHOLD, CHATTER, INVALID_INPUT
from chatter_monitor.monitor.evaluator import Evaluator
from chatter_monitor.stability.stability_map import StabilityMap
from chatter_monitor.cli.common import print_json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("map", metavar="MAP", help="stability map file (from 'lobes')")
    parser.add_argument("--speed", type=float, required=True, help="spindle speed, rad/s")
    parser.add_argument("--depth", type=float, required=True, help="axial depth of cut, m")
    parser.add_argument("--margin", type=float, default=0.2,
                        help="required depth margin (fraction of the limit) for the "
                             "recommended speed; default 0.2")
    parser.add_argument("--threshold-fraction", type=float, default=0.9,
                        help="stay below this fraction of the instability threshold; default 0.9")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    smap = StabilityMap.load(args.map)
    lo, hi = smap.speed_range
    if not (math.isfinite(args.speed) and lo <= args.speed <= hi):
        raise ConfigError(f"--speed: {args.speed} rad/s is outside the map's range [{lo:g}, {hi:g}]")
    if not (math.isfinite(args.depth) and 0 <= args.depth <= smap.depth_max):
        raise ConfigError(f"--depth: {args.depth} m is outside [0, {smap.depth_max:g}] m")
    ev = Evaluator(smap, warn_margin=args.margin,
                   threshold_warn_fraction=args.threshold_fraction).evaluate(args.speed, args.depth)
    result = {
        "stable": smap.is_stable(args.speed, args.depth),
        "unstable_intervals_m": smap.intervals_at(args.speed).tolist(),
        "limit_depth_m": ev.limit_depth_m,
        "depth_margin": ev.depth_margin,
        "instability_threshold_rad_s": smap.system_threshold,
        "recommended_spindle_speed_rad_s": ev.recommended_spindle_speed_rad_s,
        "verdict": ev.verdict,
        "message": ev.message,
        "map_method": smap.method or "zoa",
    }
    if ev.verdict == INVALID_INPUT:
        raise ConfigError(f"--speed/--depth: {ev.message}")
    status = 0 if result["stable"] and ev.verdict not in (CHATTER, ABOVE_THRESHOLD) else 1
    result["exit_status"] = status
    if args.json:
        print_json(result)
        return status
    print(f"{'stable' if status == 0 else 'NOT STABLE'} at {args.speed:.1f} rad/s, "
          f"depth {args.depth * 1e3:.4g} mm  [{ev.verdict}]")
    print(f"  {ev.message}")
    return status
