"""Shared command-line pieces: the CONFIG argument with ``--set`` overrides."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from chatter_monitor.core.jsonio import clean_json
from chatter_monitor.model import config as config_mod

__all__ = ["add_config_arguments", "add_unit_arguments", "clean_json", "display_units", "fmt_opt",
           "load_config", "print_json"]


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", metavar="CONFIG", help="cutter configuration (YAML, SI units)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="dotted.key=value",
                        help="override a configuration value (value parsed as YAML); repeatable")


def load_config(args: argparse.Namespace) -> config_mod.ModelConfig:
    return config_mod.load(args.config, args.overrides)


def print_json(obj: Any) -> None:
    json.dump(clean_json(obj), sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


def fmt_opt(value: float | None, spec: str = ".1f", none: str = "none found") -> str:
    return none if value is None else format(value, spec)


def add_unit_arguments(parser: argparse.ArgumentParser) -> None:
    """``--speed-unit rpm|rad_s`` and ``--depth-unit mm|m``: the units of every number this
    command prints and of every speed/depth value it reads (JSON keeps its SI keys).

    The default is SI (rad/s, m), the project's convention on every command line: a number
    typed without a unit flag never changes its meaning.  Machinists add
    ``--speed-unit rpm --depth-unit mm``."""
    from chatter_monitor.core.units import DEPTH_UNITS, SPEED_UNITS
    parser.add_argument("--speed-unit", choices=tuple(SPEED_UNITS), default="rad_s",
                        help="unit of spindle speeds read and printed; default rad_s")
    parser.add_argument("--depth-unit", choices=tuple(DEPTH_UNITS), default="m",
                        help="unit of depths of cut read and printed; default m")


def display_units(args: argparse.Namespace):
    """The :class:`~chatter_monitor.core.units.DisplayUnits` of ``--speed-unit`` / ``--depth-unit``."""
    from chatter_monitor.core.units import DisplayUnits
    return DisplayUnits(getattr(args, "speed_unit", "rad_s"), getattr(args, "depth_unit", "m"))
