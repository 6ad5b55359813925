"""Entry points of the monitor node: ``chatter-monitor node`` and ``ros2 run chatter_monitor monitor``.

::

    chatter-monitor node --ros-args --params-file config/monitor.yaml \\
        -p speed_unit:=rpm -r spindle_speed:=/cell/spindle/speed

Everything after ``node`` belongs to ROS (``--ros-args ...``).  Exit status:
0 after SIGINT/SIGTERM (recordings finalised), 2 with one line on stderr for
an invalid parameter, a missing or corrupt map or bad ROS arguments.

rclpy is imported only when the node runs, so ``chatter-monitor --help`` and
the physics subcommands work without ROS installed.  The node itself is
:class:`chatter_monitor.ros.monitor_node.MonitorNode`.
"""

from __future__ import annotations

import gc
import sys
from pathlib import Path

from chatter_monitor.core.errors import ChatterMonitorError, ConfigError

PROG = "chatter-monitor node"


def add_arguments(parser) -> None:
    """Nothing for argparse: the node takes ROS arguments only (see ``--help`` after ``node``)."""
    parser.epilog = ("Arguments after 'node' are ROS arguments, e.g. --ros-args --params-file "
                     "config/monitor.yaml -p speed_unit:=rpm. 'chatter-monitor node --help' "
                     "lists the parameters.")


def usage() -> str:
    from chatter_monitor.ros.params import PARAMETERS
    lines = [f"usage: {PROG} [--managed] [--ros-args [--params-file FILE] [-p NAME:=VALUE ...] "
             f"[-r FROM:=TO ...]]", "",
             "--managed: the lifecycle (managed) node: configure / activate through the "
             "lifecycle services.", "",
             "ROS 2 chatter monitor node 'chatter_monitor'.", "", "parameters:"]
    for spec in PARAMETERS:
        default = repr(spec.default)
        lines.append(f"  {spec.name} (default {default}{', start-up only' if spec.read_only else ''})")
        lines.append(f"      {spec.description}")
    return "\n".join(lines) + "\n"


def _leading_args(ros_argv: list[str]) -> list[str]:
    """The arguments before ``--ros-args`` (ours, not ROS's)."""
    return ros_argv[:ros_argv.index("--ros-args")] if "--ros-args" in ros_argv else list(ros_argv)


def _check_params_files(ros_argv: list[str]) -> None:
    """A missing, unreadable or malformed --params-file is our one-line error (rcl would
    add a log line of its own)."""
    for flag, path in zip(ros_argv, ros_argv[1:]):
        if flag == "--params-file":
            p = Path(path)
            if not p.is_file():
                raise ConfigError(f"--params-file {path}: "
                                  f"{'is a directory' if p.is_dir() else 'no such file'}")
            try:
                p.open("rb").close()
            except OSError as exc:
                raise ConfigError(f"--params-file {path}: cannot read: {exc.strerror}") from None
            # malformed YAML: our one line, before rcl prints its own ERROR line and ours
            from chatter_monitor.core.yamlio import loads, read_text
            loads(read_text(p, what="a ROS parameters file"), source=f"--params-file {path}")


def run_node(ros_argv: list[str], managed: bool = False) -> int:
    """Start rclpy, run the node until SIGINT/SIGTERM, finalise; the exit status.
    ``managed`` (or ``--managed`` before ``--ros-args``): the lifecycle variant."""
    ros_argv = list(ros_argv)
    for arg in _leading_args(ros_argv):
        if arg in ("-h", "--help"):
            sys.stdout.write(usage())
            return 0
        if arg == "--managed":
            managed = True
            continue
        if arg != "--":
            raise ConfigError(f"unexpected argument {arg!r}: ROS arguments go after --ros-args "
                              f"(e.g. --ros-args -p NAME:=VALUE)")

    _check_params_files(ros_argv)

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from chatter_monitor.ros.monitor_node import MonitorNode

    stopper = _Stopper()
    try:
        # our own signal handling (below), not rclpy's: rclpy's would shut the
        # context down (or raise KeyboardInterrupt) in the middle of a callback
        rclpy.init(args=["chatter_monitor", *ros_argv],
                   signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # RCLError: bad --ros-args, unreadable params file
        stopper.restore()
        text = " ".join(str(exc).split())
        text = text.split(", at /")[0]   # drop rcl's source locations
        raise ConfigError(f"ROS arguments: {text}") from None
    node = None
    try:
        if managed:
            from chatter_monitor.ros.lifecycle_node import ManagedMonitorNode
            node = ManagedMonitorNode()
        else:
            node = MonitorNode()
        # Everything built so far (rclpy, numpy; the map and the recorders unless managed:
        # that node builds them at configure, after this) lives as long as the process:
        # out of the cyclic collector's way, so that a full collection in the running
        # node looks at new objects only (measured: 20-48 ms before, and a 1 kHz input
        # stream waited that long in the queue).  Frozen objects are still freed by
        # reference counting (a map replaced by ~/reload_map holds no cycles).
        from chatter_monitor.ros.params import params_file_problems
        for problem in params_file_problems(ros_argv, node.get_fully_qualified_name()):
            node.get_logger().warning(problem)
        gc.collect()
        gc.freeze()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        stopper.graceful()
        # The node's 20 Hz timer wakes the wait at least every 50 ms, so a
        # signal is acted on within that, always between two callbacks.
        while not stopper.requested and rclpy.ok():
            executor.spin_once(timeout_sec=0.2)
        if stopper.requested:
            node.get_logger().info(f"{stopper.requested}: shutting down")
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ChatterMonitorError:
        raise
    except Exception as exc:
        raise ChatterMonitorError(f"node failed: {type(exc).__name__}: {exc}") from exc
    finally:
        stopper.closing()
        if node is not None:
            try:
                node.close()            # finalises the MCAP: before the context goes
                node.destroy_node()
            except Exception:  # pragma: no cover - shutting down anyway
                pass
        rclpy.try_shutdown()
        stopper.restore()
    return 0


class _Stopper:
    """SIGINT/SIGTERM handling of the node process.

    During start-up (map loading or computing) a signal interrupts at once
    (KeyboardInterrupt; nothing is being recorded yet, the map cache is
    written atomically).  While running, a signal only sets ``requested``:
    the spin loop ends between two callbacks and the recordings are closed
    normally, so no message is half-written.  While closing, further signals
    are ignored for 10 s (closing is bounded: the Rerun sink gives up after
    a few seconds); after that one more forces KeyboardInterrupt.
    """

    SIGNALS = ("SIGINT", "SIGTERM")

    def __init__(self):
        import signal
        self._signal = signal
        self.requested: str | None = None
        self._closing_since: float | None = None
        self._previous = {}
        for name in self.SIGNALS:
            sig = getattr(signal, name)
            try:
                self._previous[sig] = signal.signal(sig, self._interrupt)
            except ValueError:      # not the main thread (embedded use): leave signals alone
                break

    def _interrupt(self, signum, frame):
        raise KeyboardInterrupt

    def _request(self, signum, frame):
        import time
        if self._closing_since is not None:
            if time.monotonic() - self._closing_since > 10.0:
                raise KeyboardInterrupt
            return
        self.requested = self._signal.Signals(signum).name

    def graceful(self) -> None:
        for sig in self._previous:
            self._signal.signal(sig, self._request)

    def closing(self) -> None:
        import time
        self._closing_since = time.monotonic()
        self.graceful()

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            try:
                self._signal.signal(sig, handler if handler is not None else self._signal.SIG_DFL)
            except (TypeError, ValueError):
                pass


def run(args) -> int:
    """``chatter-monitor node``: ``args.ros_argv`` holds everything after ``node``."""
    return run_node(list(getattr(args, "ros_argv", []) or []))


def main(args: list[str] | None = None, managed: bool = False) -> int:
    """``monitor`` console script (``ros2 run chatter_monitor monitor [--ros-args ...]``)."""
    argv = list(sys.argv[1:] if args is None else args)
    try:
        return run_node(argv, managed=managed)
    except ChatterMonitorError as exc:
        print(f"chatter_monitor: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0


def main_managed(args: list[str] | None = None) -> int:
    """``monitor_managed`` console script: the lifecycle (managed) node."""
    return main(args, managed=True)


def __getattr__(name):  # ``from chatter_monitor.ros.node import MonitorNode``
    if name == "MonitorNode":
        from chatter_monitor.ros.monitor_node import MonitorNode
        return MonitorNode
    raise AttributeError(name)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
