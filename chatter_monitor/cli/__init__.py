"""``chatter-monitor`` command line (the top layer): argument parsing, unit edges, exit codes."""

from chatter_monitor.cli.main import main

__all__ = ["main"]
