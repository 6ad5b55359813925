"""``chatter-monitor plot``: the stability lobe diagram as a picture (PNG, SVG, HTML)."""

from __future__ import annotations

import argparse
import math

import numpy as np

from chatter_monitor.cli.common import add_unit_arguments, display_units
from chatter_monitor.core.errors import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("map", metavar="MAP", help="stability map file (from 'lobes')")
    parser.add_argument("-o", "--output", required=True, metavar="FILE",
                        help="picture to write: .png, .svg or .html (self-contained page)")
    add_unit_arguments(parser, reads_values=False)
    parser.add_argument("--bag", metavar="BAG",
                        help="overlay the operating points of a bag, coloured by the monitor's verdict")
    parser.add_argument("--bag-speed-unit", choices=("rad_s", "rpm"), default="rad_s",
                        help="unit of the bag's spindle_speed topic; default rad_s")
    parser.add_argument("--bag-depth-unit", choices=("m", "mm"), default="m",
                        help="unit of the bag's depth_of_cut topic; default m")
    parser.add_argument("--campbell", metavar="CONFIG",
                        help="add the Campbell diagram of this cutter configuration below")
    parser.add_argument("--depth-max", type=float, metavar="D",
                        help="top of the depth axis in --depth-unit (default: a few times the "
                             "critical depth, or above the bag's deepest cut)")
    parser.add_argument("--full-depth", action="store_true",
                        help="show the map's whole depth range")
    parser.add_argument("--log-depth", action="store_true", help="logarithmic depth axis (whole map)")
    parser.add_argument("--speed-range", type=float, nargs=2, metavar=("LOW", "HIGH"),
                        help="speed axis range in --speed-unit (default: the spindle's range, "
                             "or around the bag's speeds)")
    parser.add_argument("--pockets", type=int, default=3, metavar="N",
                        help="mark the N deepest stable pockets (0: none); default 3")
    parser.add_argument("--title", help="title of the picture (default: from the map's configuration)")


def bag_points(bag, smap, *, speed_unit: str = "rad_s", depth_unit: str = "m"):
    """Operating points of a bag with the monitor's verdicts (as ``evaluate-bag`` gives them)."""
    from chatter_monitor.bags.offline import bag_inputs, evaluate_messages, report_damage
    from chatter_monitor.core.units import DEPTH_UNITS, SPEED_UNITS
    from chatter_monitor.monitor.evaluator import Evaluator
    from chatter_monitor.recording.plots import OperatingPoints

    info, reader, inputs = bag_inputs(bag)
    speeds, depths, verdicts = [], [], []
    for ev in evaluate_messages(inputs, Evaluator(smap), speed_scale=SPEED_UNITS[speed_unit],
                                depth_scale=DEPTH_UNITS[depth_unit]):
        if ev.spindle_speed_rad_s is None or ev.depth_of_cut_m is None:
            continue
        speeds.append(ev.spindle_speed_rad_s)
        depths.append(ev.depth_of_cut_m)
        verdicts.append(ev.verdict)
    report_damage(reader.stopped.describe(info) if reader.stopped else None, len(speeds),
                  "no operating point could be read", "drew what was readable")
    return OperatingPoints(np.asarray(speeds), np.asarray(depths), tuple(verdicts),
                           label=f"{getattr(bag, 'name', None) or bag}")


def bag_pictures(smap, bags, out_dir, *, say=print) -> list:
    """``lobes_<bag>.png`` in ``out_dir`` for each bag (rpm, mm): the demo's pictures.
    A picture that cannot be drawn is reported through ``say`` and skipped."""
    from pathlib import Path

    from chatter_monitor.core.errors import ChatterMonitorError
    from chatter_monitor.core.units import SHOP
    written = []
    for bag in bags:
        path = Path(out_dir) / f"lobes_{Path(bag).name}.png"
        try:
            make_picture(smap, path, units=SHOP, points=bag_points(bag, smap),
                         title=f"{Path(bag).name} on the stability lobe diagram")
        except (ChatterMonitorError, OSError, ValueError) as exc:
            say(f"[demo] note: no picture for {bag}: {exc}")
            continue
        written.append(path)
    return written


def make_picture(smap, output, *, units, points=None, campbell_config=None, depth_max_m=None,
                 full_depth=False, log_depth=False, speed_range_rad_s=None, pockets=3, title=None):
    """Draw and write the picture; returns (path, view)."""
    from chatter_monitor.recording.map_view import default_view
    from chatter_monitor.recording.plots import check_output, lobe_figure, save_figure, summary_rows

    out = check_output(output)
    if full_depth or log_depth:
        depth_max_m = smap.depth_max if depth_max_m is None else depth_max_m
    view = default_view(smap, speeds_rad_s=None if points is None else points.speeds_rad_s,
                        depths_m=None if points is None else points.depths_m,
                        depth_max_m=depth_max_m, speed_range_rad_s=speed_range_rad_s,
                        log_depth=log_depth)
    campbell = None
    if campbell_config is not None:
        from chatter_monitor.model import config as config_mod
        from chatter_monitor.model.rotor import RotorModel
        cfg = config_mod.load(campbell_config)
        if cfg.bar is None:
            raise ConfigError(f"--campbell {campbell_config}: needs a 'bar:' section (rotor model)")
        model = RotorModel(cfg)
        thr = model.run_thresholds()
        top = max([t for t in thr.mode_thresholds if t is not None] + [smap.speed_range[1]])
        campbell = (model.run_campbell(np.linspace(0.0, 1.05 * top, 600)), thr)
    fig, _, _ = lobe_figure(smap, units=units, view=view, points=points, campbell=campbell,
                            pockets=pockets, title=title)
    path = save_figure(fig, out, title=title or "Stability lobe diagram", summary=summary_rows(smap, units))
    return path, view


def run(args: argparse.Namespace) -> int:
    from chatter_monitor.stability.stability_map import StabilityMap

    units = display_units(args)
    smap = StabilityMap.load(args.map)
    depth_max_m = None
    if args.depth_max is not None:
        if not (math.isfinite(args.depth_max) and args.depth_max > 0):
            raise ConfigError(f"--depth-max: must be a positive depth in {units.depth_symbol}, "
                              f"got {args.depth_max:g}")
        depth_max_m = units.depth_si(args.depth_max)
    speed_range = None
    if args.speed_range is not None:
        lo, hi = args.speed_range
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
            raise ConfigError(f"--speed-range: must be 0 <= LOW < HIGH in {units.speed_symbol}, "
                              f"got {lo:g} {hi:g}")
        speed_range = (units.speed_si(lo), units.speed_si(hi))
    if args.pockets < 0:
        raise ConfigError(f"--pockets: must be >= 0, got {args.pockets}")
    points = None
    if args.bag:
        points = bag_points(args.bag, smap, speed_unit=args.bag_speed_unit, depth_unit=args.bag_depth_unit)
    path, view = make_picture(smap, args.output, units=units, points=points, campbell_config=args.campbell,
                              depth_max_m=depth_max_m, full_depth=args.full_depth, log_depth=args.log_depth,
                              speed_range_rad_s=speed_range, pockets=args.pockets, title=args.title)
    print(f"picture             {path}")
    print(f"speed axis          {units.speed_text(view.speed_low_rad_s)} - {units.speed_text(view.speed_high_rad_s)}")
    print(f"depth axis          {units.depth_text(view.depth_min_m)} - {units.depth_text(view.depth_max_m)}"
          + (" (log)" if view.log_depth else ""))
    if points is not None:
        print(f"operating points    {len(points.verdicts)} from {args.bag}")
    return 0
