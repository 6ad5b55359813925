"""``chatter-monitor lobes``: compute a stability map and write it to a file."""

from __future__ import annotations

import argparse
from pathlib import Path

from chatter_monitor.core.errors import ConfigError, MapFileError
from chatter_monitor.core.overwrite import refuse_overwrite
from chatter_monitor.stability.lobes import compute_map
from chatter_monitor.core.progress import ProgressPrinter
from chatter_monitor.cli.common import (add_config_arguments, add_unit_arguments, display_units, fmt_opt,
                                        load_config, print_json)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_arguments(parser)
    for action in parser._actions:          # CONFIG is optional with --tools
        if action.dest == "config":
            action.nargs, action.required, action.default = "?", False, None
    parser.add_argument("-o", "--output", metavar="MAP",
                        help="map file to write (.json, or .json.gz compressed)")
    parser.add_argument("--tools", metavar="TOOLS_YAML",
                        help="instead of CONFIG: build (or check) the map of every tool of a "
                             "tool library (config/tools.yaml), in parallel on all cores")
    parser.add_argument("--jobs", type=int, default=None, metavar="N",
                        help="with --tools: processes to use (default: one per core)")
    parser.add_argument("--json", action="store_true", help="print a JSON summary")
    add_unit_arguments(parser, reads_values=False)
    parser.add_argument("--quiet", action="store_true", help="no progress display")


def map_summary(smap) -> dict:
    return {
        "critical_depth_m": smap.critical_depth,
        "instability_threshold_rad_s": smap.system_threshold,
        "high_speed_region_onset_rad_s": smap.high_speed_region_onset,
        "speed_range_rad_s": list(smap.speed_range),
        "method": smap.method,
        "resolution": smap.resolution,
    }


def run_tools(args: argparse.Namespace) -> int:
    """``lobes --tools``: every map of the library, loaded when current or computed and cached."""
    import os
    import time

    from chatter_monitor.monitor.tools import load_library, load_maps
    if args.config or args.output or args.overrides:
        raise ConfigError("--tools: give either a tool library or CONFIG -o MAP, not both")
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"--jobs: must be at least 1, got {args.jobs}")
    library = load_library(args.tools)
    say = (lambda text: None) if args.quiet else (lambda text: print(f"[tools] {text}", flush=True))
    say(f"{library.path}: {len(library.tools)} tool(s); {os.cpu_count()} core(s)")
    t0 = time.monotonic()
    maps = load_maps(library, workers=args.jobs, log=say)
    summary = {str(n): {**map_summary(maps[n]), "stability_map": library.tools[n].stability_map,
                        "name": library.tools[n].name} for n in sorted(maps)}
    if args.json:
        print_json({"tools": summary, "elapsed_s": time.monotonic() - t0})
        return 0
    for n in sorted(maps):
        m, tool = maps[n], library.tools[n]
        lo, hi = m.speed_range
        u = display_units(args)
        print(f"tool {n:<4} {tool.stability_map or '(not cached)'}  ({m.speeds.size} speeds, "
              f"{u.speed_number(lo)}-{u.speed_text(hi)}; threshold "
              f"{'none' if m.system_threshold is None else u.speed_text(m.system_threshold)})")
    print(f"{len(maps)} map(s) in {time.monotonic() - t0:.1f} s")
    return 0


def run(args: argparse.Namespace) -> int:
    if getattr(args, "tools", None):
        return run_tools(args)
    if not args.config:
        raise ConfigError("CONFIG: a cutter configuration is required (or --tools TOOLS_YAML)")
    if not args.output:
        raise ConfigError("-o/--output: the map file to write is required")
    if not str(args.output).lower().endswith((".json", ".json.gz")):
        raise ConfigError(f"-o/--output {args.output}: a map is written as .json or .json.gz")
    refuse_overwrite(args.output, [args.config], "-o/--output")
    cfg = load_config(args)
    progress = None if args.quiet else ProgressPrinter()
    smap = compute_map(cfg, progress=progress)
    out = Path(args.output)
    try:
        smap.save(out)
    except OSError as exc:
        raise MapFileError(f"{out}: cannot write the map: {exc.strerror}") from None
    if args.json:
        print_json(map_summary(smap))
        return 0
    lo, hi = smap.speed_range
    u = display_units(args)
    print(f"stability map       {out}  ({smap.speeds.size} speeds, {u.speed_number(lo)}-{u.speed_text(hi)}, "
          f"depth up to {u.depth_text(smap.depth_max)})")
    print(f"critical depth      {'none found' if smap.critical_depth is None else u.depth_text(smap.critical_depth)}"
          " (lowest boundary below the system threshold)")
    print(f"system threshold    {'none found' if smap.system_threshold is None else u.speed_text(smap.system_threshold)}")
    print(f"high-speed region   onset {'none in range' if smap.high_speed_region_onset is None else u.speed_text(smap.high_speed_region_onset)}")
    if smap.spindle_range is not None:
        print(f"spindle range       {u.speed_number(smap.spindle_range[0])}-{u.speed_text(smap.spindle_range[1])}")
    print(f"method              {smap.method} {smap.resolution}")
    for note in smap.notes:
        print(f"note                {note}")
    return 0
