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


def add_unit_arguments(parser: argparse.ArgumentParser, *, reads_values: bool) -> None:
    """``--speed-unit rpm|rad_s`` and ``--depth-unit mm|m``: the units of every number this
    command prints and of every speed/depth value it reads (JSON keeps its SI keys).

    A command that reads speeds or depths typed on its command line (``check``,
    ``simulate``) defaults to SI (rad/s, m), the project's convention: a number typed
    without a unit flag never changes its meaning; machinists add
    ``--speed-unit rpm --depth-unit mm``.  A command that only prints (``analyze``,
    ``lobes``, ``plot``: its optional axis ranges are read in the same unit) defaults to
    rpm and mm, what the shop reads."""
    from chatter_monitor.core.units import DEPTH_UNITS, SPEED_UNITS
    speed, depth = ("rad_s", "m") if reads_values else ("rpm", "mm")
    parser.set_defaults(_unit_defaults=(speed, depth))
    parser.add_argument("--speed-unit", choices=tuple(SPEED_UNITS), default=speed,
                        help=f"unit of spindle speeds read and printed; default {speed}")
    parser.add_argument("--depth-unit", choices=tuple(DEPTH_UNITS), default=depth,
                        help=f"unit of depths of cut read and printed; default {depth}")


def display_units(args: argparse.Namespace):
    """The :class:`~chatter_monitor.core.units.DisplayUnits` of ``--speed-unit`` / ``--depth-unit``."""
    from chatter_monitor.core.units import DisplayUnits
    speed, depth = getattr(args, "_unit_defaults", ("rad_s", "m"))
    return DisplayUnits(getattr(args, "speed_unit", speed), getattr(args, "depth_unit", depth))
