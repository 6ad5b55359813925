"""``chatter-monitor demo``: the whole product in one command.

1. Computes the default stability map (``config/example2_sigma05.yaml``) or
   reuses the cached one (:func:`chatter_monitor.monitor.mapcache.load_or_compute`).
2. Starts the monitor node as a subprocess, with MCAP recording and a Rerun
   ``.rrd`` (``rerun_mode save``), on a ROS domain of its own with discovery
   kept on this host.
3. Replays the bundled scenario bags into it over DDS (``chatter-monitor
   replay``) and prints the node's warnings (``/chatter_monitor/warning``) as
   they arrive.
4. Stops the node with SIGINT (recordings finalised) and leaves in ``out/``:
   the node's MCAP (with a rosbag2 ``metadata.yaml``, so ``out/`` is a bag),
   ``chatter_monitor.rrd``, ``node.log`` and ``summary.txt``.

Ctrl-C at any point stops the node and the replay and still writes what it can.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from datetime import datetime, timezone
from pathlib import Path

from chatter_monitor.core.errors import ChatterMonitorError

DEFAULT_CONFIG = "config/example2_sigma05.yaml"
DEFAULT_BAGS = ("speed_sweep", "depth_step", "high_speed", "vibration_chatter")
#: the node's vibration input (issue 9): the vibration bags' sample rate
VIBRATION_SAMPLE_RATE_HZ = 20000.0
STATUS_NAME = "chatter_monitor: cutting stability"
PACKAGE = "chatter_monitor"


# --------------------------------------------------------------------------- resources
def find_resource(rel: str) -> Path | None:
    """A file shipped with the package: working directory, source checkout (the editable
    install of the README), install prefix (pip's data_files, colcon's share)."""
    checkout = Path(__file__).resolve().parents[2]       # <checkout>/chatter_monitor/cli/demo.py
    candidates = [Path.cwd() / rel, checkout / rel,
                  Path(sys.prefix) / "share" / PACKAGE / rel]
    try:  # colcon / ROS install
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(PACKAGE)) / rel)
    except Exception:
        pass
    for c in candidates:
        if c.exists():
            return c
    return None


def _bag_path(name: str) -> Path:
    p = Path(name)
    if p.exists():
        return p
    found = find_resource(f"bags/{name}")
    if found is None:
        raise ChatterMonitorError(f"bag {name!r}: not a path and not one of the bundled bags "
                                  f"({', '.join(DEFAULT_BAGS)})")
    return found


#: Valid ROS_DOMAIN_ID values: Fast DDS (and the RTPS port mapping, 7400 + 250 * id + offsets
#: below 65536) accepts 0..232 on Linux; ROS 2 recommends 0..101 to stay clear of the
#: ephemeral port range, but does not forbid the rest.
DOMAIN_ID_MAX = 232


def default_domain_id() -> int:
    """The exported ROS_DOMAIN_ID if there is one, else a domain away from the usual 0 and
    from the test suites' ranges (80-99, from the process id)."""
    exported = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if exported:
        return parse_domain_id(exported, "ROS_DOMAIN_ID")
    return 80 + os.getpid() % 20


def parse_domain_id(text, what: str = "--domain-id") -> int:
    """A ROS_DOMAIN_ID, 0..232; ChatterMonitorError naming ``what`` otherwise."""
    try:
        value = int(str(text).strip())
    except ValueError:
        raise ChatterMonitorError(f"{what}: must be an integer 0..{DOMAIN_ID_MAX}, "
                                  f"got {text!r}") from None
    if not 0 <= value <= DOMAIN_ID_MAX:
        raise ChatterMonitorError(f"{what}: must be 0..{DOMAIN_ID_MAX}, got {value}")
    return value


# --------------------------------------------------------------------------- listener
class Listener:
    """In-process rclpy node: prints warnings, collects the stability verdicts."""

    def __init__(self, out=sys.stdout):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from std_msgs.msg import String

        self._rclpy = rclpy
        rclpy.init(args=None, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("chatter_monitor_demo")
        self.out = out
        self.lock = threading.Lock()
        self.warnings: list[tuple[float, str]] = []
        self.diagnostics: list[tuple[float, str]] = []   # (receipt monotonic, verdict)
        self.model_verdicts: list[tuple[float, str]] = []   # issue 9: the model's beside it
        self._vibration_state: str | None = None
        self.current_bag: str | None = None
        self.t0 = time.monotonic()
        self.node.create_subscription(
            String, "/chatter_monitor/warning", self._on_warning,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag,
                                      QoSProfile(depth=100))
        self.executor = SingleThreadedExecutor(context=self.node.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name="demo-listener", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while self._rclpy.ok():
                self.executor.spin_once(timeout_sec=0.1)
        except Exception:  # shutdown while spinning
            pass

    def _on_warning(self, msg) -> None:
        t = time.monotonic() - self.t0
        with self.lock:
            self.warnings.append((t, msg.data))
        bag = f"[{self.current_bag}] " if self.current_bag else ""
        print(f"  {t:7.2f} s  {bag}WARNING: {msg.data}", file=self.out, flush=True)

    def _on_diag(self, msg) -> None:
        for status in msg.status:
            if status.name.endswith(": vibration"):      # issue 9: the detection, as it changes
                self._on_vibration(status)
                continue
            if status.name != STATUS_NAME:
                continue
            verdict = next((kv.value for kv in status.values if kv.key == "verdict"), "")
            model = next((kv.value for kv in status.values if kv.key == "model_verdict"), verdict)
            with self.lock:
                self.diagnostics.append((time.monotonic(), verdict))
                self.model_verdicts.append((time.monotonic(), model))

    def _on_vibration(self, status) -> None:
        values = {kv.key: kv.value for kv in status.values}
        state = values.get("state", "")
        if state == self._vibration_state or state == "stale":
            self._vibration_state = state
            return
        self._vibration_state = state
        t = time.monotonic() - self.t0
        bag = f"[{self.current_bag}] " if self.current_bag else ""
        print(f"  {t:7.2f} s  {bag}DETECTION: {status.message} | MODEL: "
              f"{values.get('model_verdict', 'none')}"
              + (f" | model_mismatch: {values.get('mismatch')}" if values.get("model_mismatch") == "true" else ""),
              file=self.out, flush=True)

    def model_between(self, t_from: float, t_to: float) -> list[str]:
        with self.lock:
            items = [v for t, v in self.model_verdicts if t_from <= t <= t_to]
        seq: list[str] = []
        for v in items:
            if v != "stale" and (not seq or seq[-1] != v):
                seq.append(v)
        return seq

    def verdicts_between(self, t_from: float, t_to: float) -> list[str]:
        with self.lock:
            items = [v for t, v in self.diagnostics if t_from <= t <= t_to]
        seq: list[str] = []
        for v in items:
            if not seq or seq[-1] != v:
                seq.append(v)
        while seq and seq[0] == "stale":
            seq.pop(0)
        while seq and seq[-1] == "stale":
            seq.pop()
        return seq

    def wait_for_node(self, proc: subprocess.Popen, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if self.diagnostics:
                    return
            if proc.poll() is not None:
                raise ChatterMonitorError(f"the node exited with status {proc.returncode} "
                                          f"during start-up (see its log)")
            time.sleep(0.1)
        raise ChatterMonitorError(f"the node published no /diagnostics within {timeout_s:.0f} s")

    def close(self) -> None:
        try:
            self.node.destroy_node()
        finally:
            if self._rclpy.ok():
                self._rclpy.shutdown()
        self._thread.join(2.0)


# --------------------------------------------------------------------------- processes
def stop_process(proc: subprocess.Popen | None, timeout_s: float = 15.0,
                 signalled: bool = False) -> int | None:
    """SIGINT, then SIGTERM, then SIGKILL; the exit status.

    ``signalled``: a Ctrl-C already reached the process (same process group),
    so give it time to finish on its own before signalling again.
    """
    if proc is None:
        return None
    if signalled:
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            pass
    for sig, wait in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if proc.poll() is not None:
            break
        try:
            proc.send_signal(sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            continue
    return proc.poll()


# --------------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="out", metavar="DIR",
                        help="output directory (default: out)")
    parser.add_argument("--cutter-config", default=None, metavar="YAML",
                        help=f"cutter configuration (default: {DEFAULT_CONFIG})")
    parser.add_argument("--map", default=None, metavar="MAP",
                        help="stability map cache (default: OUT/maps/<config name>.json.gz)")
    parser.add_argument("--bag", action="append", metavar="BAG",
                        help="bag to replay, a path or a bundled name; repeatable "
                             f"(default: {', '.join(DEFAULT_BAGS)})")
    parser.add_argument("--rate", type=float, default=1.0, metavar="R",
                        help="replay rate (default 1.0)")
    parser.add_argument("--domain-id", default=None, metavar="N",
                        help="ROS_DOMAIN_ID for the demo, 0..232 (default: the exported "
                             "ROS_DOMAIN_ID, else 80-99 from the process id)")


#: replay rates the demo accepts (a rate of 1e-300 would wait forever)
RATE_RANGE = (0.01, 100.0)


def _say(text: str) -> None:
    print(text, flush=True)


def run(args: argparse.Namespace) -> int:
    from chatter_monitor.monitor import mapcache

    if not (RATE_RANGE[0] <= args.rate <= RATE_RANGE[1]):
        raise ChatterMonitorError(f"--rate: must be within {RATE_RANGE[0]:g} to {RATE_RANGE[1]:g}, "
                                  f"got {args.rate:g}")
    domain = default_domain_id() if args.domain_id is None else parse_domain_id(args.domain_id)
    config_path = Path(args.cutter_config) if args.cutter_config else find_resource(DEFAULT_CONFIG)
    if config_path is None or not config_path.is_file():
        raise ChatterMonitorError(f"cutter configuration {args.cutter_config or DEFAULT_CONFIG}: "
                                  f"not found")
    bags = [_bag_path(b) for b in (args.bag or DEFAULT_BAGS)]
    from chatter_monitor.bags.rosbag2 import open_bag
    infos = [open_bag(b) for b in bags]   # bad bags fail now, before anything starts
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".chatter_monitor_write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ChatterMonitorError(f"--out {out}: cannot create or write the directory "
                                  f"({exc.strerror or type(exc).__name__})") from None
    map_path = Path(args.map) if args.map else out / "maps" / f"{config_path.stem}.json.gz"
    for old in list(out.glob("chatter_monitor_*.mcap")) + [out / "metadata.yaml"]:
        old.unlink(missing_ok=True)
    rrd = out / "chatter_monitor.rrd"
    node_log = out / "node.log"

    # 1. the map
    t_start = time.monotonic()
    _say(f"[demo] stability map for {config_path} (cache {map_path})")
    from chatter_monitor.core.progress import ProgressPrinter
    progress = ProgressPrinter(prefix="[demo]   stability map", log=_say)
    stability_map = mapcache.load_or_compute(map_path, config_path, progress, log=_say)
    if not map_path.is_file():
        mapcache.save_atomic(stability_map, map_path)
    t_map = time.monotonic() - t_start

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    # absolute paths: the node resolves relative map/config paths against its base_dir
    # (the package share directory), not the working directory
    node_cmd = [sys.executable, "-m", "chatter_monitor.cli", "node", "--ros-args",
                "-p", f"stability_map:={Path(map_path).resolve()}",
                "-p", f"cutter_config:={Path(config_path).resolve()}",
                "-p", f"mcap_dir:={out}", "-p", "rerun_mode:=save", "-p", f"rerun_path:={rrd}",
                "-p", f"vibration_sample_rate_hz:={VIBRATION_SAMPLE_RATE_HZ}"]
    proc = replay = None
    listener = None
    results = []
    interrupted = False
    node_status = None
    log_fh = node_log.open("w")
    try:
        # 2. the node
        _say(f"[demo] starting the monitor node (ROS_DOMAIN_ID={domain}, log {node_log})")
        proc = subprocess.Popen(node_cmd, env=env, stdout=log_fh, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
        listener = Listener()
        listener.wait_for_node(proc, timeout_s=120.0)
        # 3. the bags
        for bag, info in zip(bags, infos):
            name = info.custom_data.get("chatter_monitor.scenario", bag.name)
            expected = info.custom_data.get("chatter_monitor.expected_verdicts", "").split()
            duration = info.duration_ns / 1e9 / args.rate
            _say(f"[demo] replaying {bag} ({duration:.1f} s): "
                 f"{info.custom_data.get('chatter_monitor.description', '')}")
            listener.current_bag = name
            t_from = time.monotonic()
            replay = subprocess.Popen(
                [sys.executable, "-m", "chatter_monitor.cli", "replay", str(bag), "--quiet",
                 "--rate", repr(args.rate), "--wait-for-subscribers", "10"],
                env=env, stdin=subprocess.DEVNULL)
            status = replay.wait()
            replay = None
            if status != 0:
                raise ChatterMonitorError(f"replay of {bag} failed with status {status}")
            time.sleep(0.5)                       # the last diagnostics are on their way
            seen = listener.verdicts_between(t_from, time.monotonic())
            results.append({"bag": str(bag), "name": name, "seen": seen, "expected": expected,
                            "duration_s": duration,
                            "vibration": "/vibration" in info.topics,
                            "model": listener.model_between(t_from, time.monotonic())})
            verdict_line = " -> ".join(seen) or "none"
            match = "" if not expected else (" (as expected)" if seen == expected else
                                             f" (expected {' -> '.join(expected)})")
            _say(f"[demo]   verdicts: {verdict_line}{match}")
            time.sleep(1.2)                       # let the node go stale between runs
        listener.current_bag = None
    except KeyboardInterrupt:
        interrupted = True
        _say("[demo] interrupted: stopping the node")
    finally:
        if replay is not None:
            stop_process(replay, 5.0, signalled=interrupted)
        node_status = stop_process(proc, signalled=interrupted)
        if listener is not None:
            listener.close()
        log_fh.close()

    # 4. results
    mcaps = sorted(out.glob("chatter_monitor_*.mcap"))
    mcap_info = _describe_mcap(mcaps[-1]) if mcaps else "none written"
    if mcaps:
        try:
            from chatter_monitor.recording.mcap_read import write_rosbag2_metadata
            write_rosbag2_metadata(out, mcaps[-1:])
        except Exception as exc:   # a bag index is a convenience, not the result
            _say(f"[demo] note: no metadata.yaml for {mcaps[-1]}: {exc}")
    pictures = []
    if not interrupted:
        from chatter_monitor.cli.plot import bag_pictures
        _say("[demo] drawing the lobe diagram with each bag's operating points")
        pictures = bag_pictures(stability_map, bags, out, say=_say)
    summary = _summary(config_path, map_path, stability_map, domain, results,
                       listener.warnings if listener else [], mcaps, mcap_info, rrd, node_log,
                       node_status, interrupted, t_map, time.monotonic() - t_start, args.rate,
                       pictures=pictures)
    (out / "summary.txt").write_text(summary, encoding="utf-8")
    _say(f"[demo] wrote {out / 'summary.txt'}")
    _say("")
    _say(summary)
    if interrupted:
        return 130
    if node_status not in (0, None):
        raise ChatterMonitorError(f"the node exited with status {node_status} (see {node_log})")
    return 0


def _describe_mcap(path: Path) -> str:
    try:
        from chatter_monitor.recording.mcap_read import read_messages
        stream = read_messages(path, decode=False)
        counts: dict[str, int] = {}
        for m in stream:
            counts[m.topic] = counts.get(m.topic, 0) + 1
        stream.close()
        state = "complete" if stream.complete else f"truncated ({stream.reason})"
        return f"{sum(counts.values())} messages, {state}: " + ", ".join(
            f"{t} {n}" for t, n in sorted(counts.items()))
    except Exception as exc:
        return f"unreadable: {exc}"


def _summary(config_path, map_path, m, domain, results, warnings, mcaps, mcap_info, rrd,
             node_log, node_status, interrupted, t_map, t_total, rate, pictures=()) -> str:
    thr = m.system_threshold
    lines = [
        f"chatter_monitor demo, {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M:%S UTC')}",
        "",
        f"map      {map_path} for {config_path} ({m.config.get('name', '')}, config hash "
        f"{m.config_hash[:12]}); {m.speeds.size} speeds "
        f"{m.speed_range[0]:.0f}-{m.speed_range[1]:.0f} rad/s, system instability threshold "
        + (f"{thr:.0f} rad/s" if thr else "none") + f"; ready in {t_map:.1f} s",
        f"node     chatter-monitor node on ROS_DOMAIN_ID={domain}, exit status {node_status}"
        + (" (interrupted)" if interrupted else ""),
        "",
        f"replayed at rate {rate:g}:",
    ]
    for r in results:
        ref = "the offline fusion" if r.get("vibration") else "evaluate-bag"
        ok = (f"matches {ref}" if r["seen"] == r["expected"] else
              f"differs from {ref}: {' -> '.join(r['expected'])}") if r["expected"] else ""
        lines.append(f"  {r['name']:<12} {' -> '.join(r['seen']) or 'no verdicts'}"
                     + (f"  [{ok}]" if ok else ""))
        if r.get("vibration"):   # issue 9: the detection beside the model's verdict
            lines.append(f"  {'':<12} the model alone: {' -> '.join(r.get('model') or []) or 'none'}")
    lines += ["", f"warnings received on /chatter_monitor/warning: {len(warnings)}"]
    for t, text in warnings:
        lines.append(f"  {t:7.2f} s  {text}")
    lines += [
        "",
        "outputs",
        f"  MCAP    {mcaps[-1] if mcaps else 'none'}: {mcap_info}",
        f"  Rerun   {rrd}" + ("" if rrd.exists() else " (not written)"),
        f"  log     {node_log}",
        *[f"  picture {path}  (lobe diagram, rpm and mm, with the bag's operating points)"
          for path in pictures],
        "",
        "open them",
        f"  rerun {rrd}",
        f"  Foxglove: open {mcaps[-1] if mcaps else 'the .mcap'} (or the bag directory "
        f"{rrd.parent}/) and plot /diagnostics, /chatter_monitor/stability_margin",
        f"  chatter-monitor replay {rrd.parent} --topics /spindle_speed /depth_of_cut"
        f"   (replays the recorded inputs)",
        "",
        f"total {t_total:.1f} s",
        "",
    ]
    return "\n".join(lines)
