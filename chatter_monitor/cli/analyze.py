"""``chatter-monitor analyze``: rotor dynamics of a cutter-bar configuration."""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.core.overwrite import refuse_overwrite
from chatter_monitor.model.rotor import RotorModel
from chatter_monitor.cli.common import (add_config_arguments, add_unit_arguments, display_units, fmt_opt,
                                        load_config, print_json)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_unit_arguments(parser, reads_values=False)
    parser.add_argument("--campbell", metavar="FILE.csv",
                        help="write Campbell / decay-rate data to a CSV file")


def analysis_summary(model: RotorModel) -> dict:
    """The ``--json`` object (SI units; thresholds None where none below the limit)."""
    thr = model.run_thresholds()
    d = model.damping
    return {
        "natural_frequencies_hz": (model.natural_frequencies() / (2 * np.pi)).tolist(),
        "specific_damping_capacity": d.specific_damping_capacity,
        "loss_factor": d.loss_factor,
        "internal_damping_ratio": d.internal_ratio,
        "external_damping_ratio": d.external_ratio,
        "critical_speed_rad_s": thr.critical_speed,
        "mode_instability_thresholds_rad_s": list(thr.mode_thresholds),
        "instability_threshold_rad_s": thr.system_threshold,
    }, thr


def run(args: argparse.Namespace) -> int:
    if args.campbell:
        refuse_overwrite(args.campbell, [args.config], "--campbell")
    cfg = load_config(args)
    if cfg.bar is None:
        raise ConfigError(f"{args.config}: 'analyze' needs a 'bar:' section (rotor model)")
    model = RotorModel(cfg)
    summary, thr = analysis_summary(model)
    if args.campbell:
        speeds = np.linspace(0.0, thr.search_limit, cfg.analysis.campbell_points)
        rows = model.run_campbell(speeds).to_csv_rows()
        path = Path(args.campbell)
        try:
            with path.open("w", newline="") as fh:
                csv.writer(fh).writerows(rows)
        except OSError as exc:
            raise ConfigError(f"--campbell {path}: cannot write: {exc.strerror}") from None
    if args.json:
        print_json(summary)
        return 0
    print(f"configuration       {cfg.source}  ({cfg.bar.layup}, N = {cfg.modes}, "
          f"rotary inertia: {cfg.galerkin.rotary_inertia})")
    print("natural frequencies " + ", ".join(f"{f:.2f}" for f in summary["natural_frequencies_hz"]) + " Hz")
    print(f"damping             specific damping capacity {100 * summary['specific_damping_capacity']:.4f} %, "
          f"loss factor {100 * summary['loss_factor']:.4f} %")
    print(f"                    zeta_I = {summary['internal_damping_ratio']:.5f}, "
          f"zeta_E = {summary['external_damping_ratio']:.5f}")
    u = display_units(args)

    def speed(v):
        return f"none below {u.speed_text(thr.search_limit)}" if v is None else u.speed_text(v)
    print(f"critical speed      {speed(thr.critical_speed)}")
    for j, t in enumerate(thr.mode_thresholds, start=1):
        mark = "  <- system threshold" if thr.governing_mode == j else ""
        print(f"threshold FW{j}       {speed(t)}{mark}")
    print(f"system threshold    {speed(thr.system_threshold)}")
    if args.campbell:
        print(f"Campbell data       {args.campbell}")
    return 0
