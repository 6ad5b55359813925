"""``chatter-monitor`` command line: one entry point, several subcommands.

Subcommands are imported lazily so that the physics commands never load ROS.
Every module listed in ``SUBCOMMANDS`` provides ``add_arguments(parser)`` and
``run(args) -> int``.  A :class:`ChatterMonitorError` anywhere ends the
command with a one-line message and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from chatter_monitor.core.errors import ChatterMonitorError

#: name -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "analyze": ("chatter_monitor.cli.analyze",
                "rotor dynamics of a cutter bar: frequencies, damping, critical speed, thresholds"),
    "lobes": ("chatter_monitor.cli.lobes", "compute a stability map and write it to a file"),
    "check": ("chatter_monitor.cli.check", "check one operating point against a stability map"),
    "plot": ("chatter_monitor.cli.plot", "draw the stability lobe diagram (PNG, SVG or HTML)"),
    "simulate": ("chatter_monitor.cli.simulate",
                 "time-domain simulation of the regenerative cutting process"),
    "node": ("chatter_monitor.ros.node", "run the ROS 2 monitor node (rclpy)"),
    "replay": ("chatter_monitor.ros.replay", "publish a recorded bag over ROS 2, like 'ros2 bag play'"),
    "evaluate-bag": ("chatter_monitor.bags.offline", "evaluate a bag offline with the monitor's evaluator"),
    "make-bags": ("chatter_monitor.bags.scenarios", "regenerate the bundled scenario bags"),
    "reindex": ("chatter_monitor.cli.reindex",
                "write metadata.yaml so a recording directory is a rosbag2 bag (after a crash)"),
    "detect": ("chatter_monitor.cli.detect",
               "detect chatter in a recorded vibration or sound signal (WAV or CSV)"),
    "demo": ("chatter_monitor.cli.demo", "the main job: default map, live node, bag replay, recordings"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # usage errors: one line, status 2 (argparse default too)
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = _Parser(prog="chatter-monitor",
                     description="Chatter and rotor-instability monitor for composite cutter bars.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, (module, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if only is None or only == name:
            importlib.import_module(module).add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    only = argv[0] if argv and argv[0] in SUBCOMMANDS else None
    if only is None and not any(a in ("-h", "--help") for a in argv):
        only = "__none__"  # unknown command: let argparse report it
    try:
        parser = build_parser(only)
        if only == "node":  # everything after 'node' belongs to ROS (--ros-args ...)
            args = parser.parse_args(argv[:1])
            args.ros_argv = argv[1:]
        else:
            args = parser.parse_args(argv)
        return int(importlib.import_module(args._module).run(args) or 0)
    except ChatterMonitorError as exc:
        print(f"chatter-monitor: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("chatter-monitor: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except OSError as exc:   # the environment (a path that cannot be created or written)
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"chatter-monitor: error: {where}{exc.strerror or type(exc).__name__}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
