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
from chatter_monitor.cli.common import add_unit_arguments, display_units, print_json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("map", metavar="MAP", help="stability map file (from 'lobes')")
    parser.add_argument("--speed", type=float, required=True,
                        help="spindle speed, in --speed-unit (default rad_s)")
    parser.add_argument("--depth", type=float, required=True,
                        help="axial depth of cut, in --depth-unit (default m)")
    add_unit_arguments(parser, reads_values=True)
    parser.add_argument("--spindle-min-rpm", type=float, metavar="RPM",
                        help="lowest spindle speed a recommendation may use (default: the map's "
                             "spindle range, from its configuration)")
    parser.add_argument("--spindle-max-rpm", type=float, metavar="RPM",
                        help="highest spindle speed a recommendation may use (default: the map's)")
    parser.add_argument("--pockets", type=int, default=3, metavar="N",
                        help="list the N best stable pockets at this depth; default 3")
    parser.add_argument("--margin", type=float, default=0.2,
                        help="required depth margin (fraction of the limit) for the "
                             "recommended speed; default 0.2")
    parser.add_argument("--threshold-fraction", type=float, default=0.9,
                        help="stay below this fraction of the instability threshold; default 0.9")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    from chatter_monitor.core.units import rpm_to_rad_s
    units = display_units(args)
    smap = StabilityMap.load(args.map)
    lo, hi = smap.speed_range
    speed = units.speed_si(args.speed) if math.isfinite(args.speed) else args.speed   # rad/s
    depth = units.depth_si(args.depth) if math.isfinite(args.depth) else args.depth   # m
    if not (math.isfinite(speed) and lo <= speed <= hi):
        raise ConfigError(f"--speed: {args.speed:g} {units.speed_symbol} is outside the map's range "
                          f"{units.speed_text(lo)} - {units.speed_text(hi)}"
                          + ("; recompute the map over this speed (map.speed_min_rad_s / speed_max_rad_s, "
                             "or spindle: {min_rpm, max_rpm} in the configuration)" if math.isfinite(speed) else ""))
    if not (math.isfinite(depth) and 0 <= depth <= smap.depth_max):
        raise ConfigError(f"--depth: {args.depth:g} {units.depth_symbol} is outside 0 - "
                          f"{units.depth_text(smap.depth_max)}")
    if args.pockets < 0:
        raise ConfigError(f"--pockets: must be >= 0, got {args.pockets}")
    limits = {}
    for name, value in (("spindle_min_rad_s", args.spindle_min_rpm), ("spindle_max_rad_s", args.spindle_max_rpm)):
        if value is not None:
            if not (math.isfinite(value) and 0 <= value <= 1e6):
                raise ConfigError(f"--{name.replace('_rad_s', '_rpm').replace('_', '-')}: must be a speed "
                                  f"in [0, 1e6] rpm, got {value:g}")
            limits[name] = rpm_to_rad_s(value)
    if args.spindle_min_rpm is not None and args.spindle_max_rpm is not None \
            and not args.spindle_min_rpm < args.spindle_max_rpm:
        raise ConfigError(f"--spindle-max-rpm: must be above --spindle-min-rpm, got "
                          f"{args.spindle_max_rpm:g} rpm <= {args.spindle_min_rpm:g} rpm")
    try:
        evaluator = Evaluator(smap, warn_margin=args.margin, threshold_warn_fraction=args.threshold_fraction,
                              units=units, input_units=(args.speed_unit, args.depth_unit), **limits)
    except ConfigError as exc:
        raise ConfigError(_as_flags(str(exc))) from None
    ev = evaluator.evaluate(speed, depth)
    args.speed, args.depth = speed, depth          # SI from here on
    pockets = []
    for p in evaluator.best_pockets(depth, args.pockets, near_rad_s=speed):
        gain = p.mrr_gain(speed, depth)
        pockets.append({
            "centre_speed_rad_s": p.centre_speed_rad_s,
            "speed_range_rad_s": [p.speed_low_rad_s, p.speed_high_rad_s],
            "max_stable_depth_m": p.max_stable_depth_m,
            "safe_depth_m": p.safe_depth_m,
            "peak_speed_rad_s": p.peak_speed_rad_s,
            "peak_stable_depth_m": p.peak_stable_depth_m,
            "mrr_gain": gain,
            units.speed_key("centre_speed"): units.speed(p.centre_speed_rad_s),
            units.depth_key("max_stable_depth"): units.depth(p.max_stable_depth_m),
        })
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
        "spindle_range_rad_s": [evaluator.spindle_min_rad_s, evaluator.spindle_max_rad_s],
        # the best pockets at this depth: cut at safe_depth_m (the margin kept) at the centre;
        # mrr_gain = that cut's material removal rate over this one's (same feed per tooth
        # and radial width: MRR is proportional to depth x spindle speed)
        "pockets": pockets,
        units.speed_key("spindle_speed"): units.speed(speed),
        units.depth_key("depth_of_cut"): units.depth(depth),
        units.speed_key("recommended_spindle_speed"): (None if ev.recommended_spindle_speed_rad_s is None
                                                      else units.speed(ev.recommended_spindle_speed_rad_s)),
    }
    if ev.verdict == INVALID_INPUT:
        raise ConfigError(f"--speed/--depth: {_as_flags(ev.message)}")
    status = 0 if result["stable"] and ev.verdict not in (CHATTER, ABOVE_THRESHOLD) else 1
    result["exit_status"] = status
    if args.json:
        print_json(result)
        return status
    print(f"{'stable' if status == 0 else 'NOT STABLE'} at {units.speed_text(speed)}, "
          f"depth {units.depth_text(depth)}  [{ev.verdict}]")
    print(f"  {ev.message}")
    if pockets:
        print(f"  best stable pockets at this depth (cut up to {100 * evaluator.safe_fraction:.0f}% of "
              f"the limit there, the warning margin and hysteresis kept):")
        print(f"  {'centre':>12} {'speed range':>23} {'stable to':>11} {'cut up to':>11} {'MRR gain':>9}")
        for p in evaluator.best_pockets(depth, args.pockets, near_rad_s=speed):
            gain = p.mrr_gain(speed, depth)
            print(f"  {units.speed_text(p.centre_speed_rad_s):>12} "
                  f"{units.speed_number(p.speed_low_rad_s) + '-' + units.speed_text(p.speed_high_rad_s):>23} "
                  f"{units.depth_text(p.max_stable_depth_m):>11} {units.depth_text(p.safe_depth_m):>11} "
                  f"{'-' if gain is None else f'x{gain:.2f}':>9}")
    return status


#: the evaluator's setting names, as this command's flags
_FLAGS = (("warn_margin", "--margin"), ("threshold_warn_fraction", "--threshold-fraction"),
          ("speed_unit", "--speed-unit"), ("depth_unit", "--depth-unit"),
          ("the topic looks like", "the value looks like"), ("is the topic in", "is the value in"))


def _as_flags(text: str) -> str:
    """The evaluator's message (written for the node's settings and topics) in this
    command's terms: ``--margin`` for ``warn_margin``, the value for the topic."""
    for name, flag in _FLAGS:
        text = text.replace(name, flag)
    return text
