"""Shared command-line pieces: the CONFIG argument with ``--set`` overrides."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from chatter_monitor.core.jsonio import clean_json
from chatter_monitor.model import config as config_mod

__all__ = ["add_config_arguments", "clean_json", "fmt_opt", "load_config", "print_json"]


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
