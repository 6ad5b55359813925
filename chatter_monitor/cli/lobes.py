"""``chatter-monitor lobes``: compute a stability map and write it to a file."""

from __future__ import annotations

import argparse
from pathlib import Path

from chatter_monitor.core.errors import MapFileError
from chatter_monitor.stability.lobes import compute_map
from chatter_monitor.core.progress import ProgressPrinter
from chatter_monitor.cli.common import add_config_arguments, fmt_opt, load_config, print_json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_arguments(parser)
    parser.add_argument("-o", "--output", required=True, metavar="MAP",
                        help="map file to write (.json, or .json.gz compressed)")
    parser.add_argument("--json", action="store_true", help="print a JSON summary")
    parser.add_argument("--quiet", action="store_true", help="no progress display")


def map_summary(smap) -> dict:
    return {
        "critical_depth_m": smap.critical_depth,
        "instability_threshold_rad_s": smap.system_threshold,
        "high_speed_region_onset_rad_s": smap.high_speed_region_onset,
        "speed_range_rad_s": list(smap.speed_range),
    }


def run(args: argparse.Namespace) -> int:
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
    print(f"stability map       {out}  ({smap.speeds.size} speeds, {lo:.0f}-{hi:.0f} rad/s, "
          f"depth up to {smap.depth_max * 1e3:.3g} mm)")
    print(f"critical depth      {fmt_opt(None if smap.critical_depth is None else smap.critical_depth * 1e3, '.5f')} mm"
          " (lowest boundary below the system threshold)")
    print(f"system threshold    {fmt_opt(smap.system_threshold)} rad/s")
    print(f"high-speed region   onset {fmt_opt(smap.high_speed_region_onset, none='none in range')} rad/s")
    for note in smap.notes:
        print(f"note                {note}")
    return 0
