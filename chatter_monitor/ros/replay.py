"""``chatter-monitor replay``: publish a recorded bag over ROS 2, like ``ros2 bag play``.

Messages are published as their recorded CDR bytes (no decode / re-encode) on
their recorded topics (or remapped ones), at their recorded log times scaled
by ``--rate``, with the QoS the recording offered (reliability and durability
from ``offered_qos_profiles``, adapted as ``ros2 bag play`` does: reliable only
if every recorded publisher was reliable; keep-last depth as recorded but at
least 1000, see :func:`rclpy_qos`).

The bag must carry the monitor's inputs (``/spindle_speed`` and/or
``/depth_of_cut``, ``std_msgs/msg/Float64``) unless ``--topics`` names others.
``--clock [HZ]`` also publishes ``/clock`` (``rosgraph_msgs/Clock``) with the
bag's time, as ``ros2 bag play --clock`` does, so a node started with
``use_sim_time:=true`` runs on the bag's clock; when the replay ends the clock
stops (and such a node reports STALE).
A truncated MCAP file replays up to its last complete chunk and a warning says
where it stopped.  Bad input is a one-line error with exit status 2 (raised as
:class:`~chatter_monitor.core.errors.BagError`).
"""

from __future__ import annotations

import argparse
import importlib
import math
import re
import signal
import sys
import time

from chatter_monitor.core.errors import BagError, ChatterMonitorError

MONITOR_TOPICS = {"/spindle_speed": "std_msgs/msg/Float64", "/depth_of_cut": "std_msgs/msg/Float64"}
NODE_NAME = "chatter_monitor_replay"
REPLAY_MIN_DEPTH = 1000


# --------------------------------------------------------------------------- argument helpers
#: a ROS 2 topic name: tokens of letters, digits and '_' (not starting with a digit)
#: separated by single '/', optionally absolute; no spaces, no '//', no trailing '/'
_TOPIC = re.compile(r"/?[A-Za-z_][A-Za-z0-9_]*(?:/[A-Za-z_][A-Za-z0-9_]*)*")
#: replay rates accepted (a rate of 1e-300 would wait forever)
RATE_RANGE = (0.01, 100.0)


def _absolute(topic: str) -> str:
    topic = topic.strip()
    if len(topic) > 200 or not _TOPIC.fullmatch(topic) or "__" in topic:
        shown = topic if len(topic) <= 60 else topic[:57] + "..."
        raise BagError(f"invalid topic name {shown!r} (ROS 2 names: letters, digits, '_' "
                       f"and '/' separators)")
    return topic if topic.startswith("/") else "/" + topic


def parse_remaps(items: list[str]) -> dict[str, str]:
    remaps = {}
    for item in items:
        if ":=" not in item:
            raise BagError(f"--remap {item[:80]!r}: expected FROM:=TO")
        src, dst = item.split(":=", 1)
        try:
            remaps[_absolute(src)] = _absolute(dst)
        except BagError as exc:
            raise BagError(f"--remap: {exc}") from None
    return remaps


def positive_rate(text: str) -> float:
    try:
        rate = float(text)
    except ValueError:
        raise BagError(f"--rate: rate must be a number, got {text[:40]!r}") from None
    if not (math.isfinite(rate) and rate > 0):
        raise BagError(f"--rate: rate must be a positive number, got {text[:40]}")
    if not RATE_RANGE[0] <= rate <= RATE_RANGE[1]:
        raise BagError(f"--rate: rate must be within {RATE_RANGE[0]:g} to {RATE_RANGE[1]:g}, "
                       f"got {rate:g}")
    return rate


#: the longest wait an option may ask for, s (a day: time.sleep overflows near 1e300)
MAX_SECONDS = 86400.0


def non_negative(text: str, option: str = "--start-offset") -> float:
    try:
        value = float(text)
    except ValueError:
        raise BagError(f"{option}: expected seconds, got {text[:40]!r}") from None
    if not (math.isfinite(value) and 0 <= value <= MAX_SECONDS):
        raise BagError(f"{option}: must be 0 to {MAX_SECONDS:g} seconds, got {value:.6g}")
    return value


def message_class(type_name: str, topic: str):
    """``pkg/msg/Name`` -> the rclpy message class (BagError if not installed)."""
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        raise BagError(f"topic {topic}: {type_name!r} is not a ROS 2 message type name")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError):
        raise BagError(f"topic {topic}: message type {type_name} is not installed") from None


def rclpy_qos(profiles):
    """The publisher QoS for a topic recorded with these offered profiles."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    depths = [p.depth for p in profiles if p.history == "keep_last" and p.depth > 0]
    # At least REPLAY_MIN_DEPTH: a reliable writer keeps a sample until every matched reader
    # has acknowledged it, so a subscriber whose side of discovery completes a little after
    # ours (seen on a loaded machine: the first ~200 messages of a bag lost with depth 10)
    # still gets the first messages.  Depth is not a matching (RxO) policy: no reader
    # becomes incompatible.
    depth = max(max(depths) if depths else 10, REPLAY_MIN_DEPTH)
    reliable = all(p.reliability == "reliable" for p in profiles)   # True if none recorded
    transient = bool(profiles) and all(p.durability == "transient_local" for p in profiles)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)


# --------------------------------------------------------------------------- plan
class ReplayPlan:
    """What will be published: checked before rclpy starts (bad input -> BagError)."""

    def __init__(self, bag: str, *, topics: list[str] | None = None,
                 remaps: dict[str, str] | None = None, start_offset_s: float = 0.0):
        from chatter_monitor.bags.rosbag2 import BagReader, decode_float64, open_bag
        self._decode_float64 = decode_float64
        self.info = open_bag(bag)
        remaps = dict(remaps or {})
        have = self.info.topics
        if topics:
            wanted = [_absolute(t) for t in topics]
            missing = [t for t in wanted if t not in have]
            if missing:
                raise BagError(f"{self.info.path}: bag has no topic {', '.join(missing)} "
                               f"(topics: {', '.join(sorted(have)) or 'none'})")
        else:
            wanted = [t for t in have if have[t].message_count > 0] or list(have)
            if not any(t in have for t in MONITOR_TOPICS):
                raise BagError(f"{self.info.path}: bag has neither /spindle_speed nor /depth_of_cut "
                               f"(topics: {', '.join(sorted(have)) or 'none'}); "
                               f"name the topics to replay with --topics")
        for t in wanted:
            expected = MONITOR_TOPICS.get(t)
            if expected is not None and have[t].type != expected:
                raise BagError(f"{self.info.path}: topic {t} has type {have[t].type}, "
                               f"the monitor expects {expected}")
        unknown_remaps = [r for r in remaps if r not in wanted]
        if unknown_remaps:
            raise BagError(f"--remap {unknown_remaps[0]}: not a replayed topic "
                           f"({', '.join(wanted)})")
        if start_offset_s * 1e9 > self.info.duration_ns:
            raise BagError(f"--start-offset {start_offset_s:g} s is past the end of the bag "
                           f"({self.info.duration_ns / 1e9:.3f} s)")
        self.topics = wanted
        self.output = {t: remaps.get(t, t) for t in wanted}
        self.types = {t: have[t].type for t in wanted}
        self.classes = {t: message_class(have[t].type, t) for t in wanted}
        self.start_ns = self.info.starting_time_ns + int(round(start_offset_s * 1e9))
        self.reader = BagReader(self.info)
        self.count = sum(have[t].message_count for t in wanted)
        self.bad_payloads = 0
        # read the first message now: a schema that contradicts metadata.yaml fails here
        self._first = None
        self._iter = None
        self.rewind()

    def rewind(self) -> None:
        self._iter = self.reader.messages(topics=set(self.topics), start_time_ns=self.start_ns)
        self._first = next(self._iter, None)
        if self._first is None and self.reader.stopped is None:
            raise BagError(f"{self.info.path}: no messages to replay on {', '.join(self.topics)}")
        if self._first is None:
            raise BagError(f"{self.reader.stopped.describe(self.info)}: nothing readable to replay")

    def messages(self):
        first, self._first = self._first, None
        if first is not None:
            yield first
        for msg in self._iter:
            if MONITOR_TOPICS.get(msg.topic) == "std_msgs/msg/Float64":
                try:
                    self._decode_float64(msg.data, msg.topic)
                except BagError:
                    self.bad_payloads += 1
                    continue
            yield msg


# --------------------------------------------------------------------------- progress
class Progress:
    """The replay's position as a :class:`~chatter_monitor.core.progress.ProgressPrinter` line."""

    def __init__(self, plan: ReplayPlan, rate: float, enabled: bool = True):
        from chatter_monitor.core.progress import ProgressPrinter
        self.printer = ProgressPrinter(prefix="[replay]", elapsed=False) if enabled else None
        self.duration = max(plan.info.end_time_ns - plan.start_ns, 1)
        self.origin = plan.info.starting_time_ns
        self.start = plan.start_ns
        self.rate = rate

    def update(self, stamp_ns: int, sent: int, loop: int, force: bool = False) -> None:
        if self.printer is None:
            return
        frac = min(max((stamp_ns - self.start) / self.duration, 0.0), 1.0)
        self.printer(frac, f"bag time {(stamp_ns - self.origin) / 1e9:8.3f} / "
                           f"{(self.start - self.origin + self.duration) / 1e9:.3f} s  "
                           f"{sent} messages  rate {self.rate:g}" + (f"  loop {loop}" if loop else ""),
                     force=force)

    def done(self) -> None:
        if self.printer is not None:
            self.printer.done()


# --------------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", metavar="BAG", help="rosbag2 bag directory (metadata.yaml + .mcap)")
    parser.add_argument("--rate", default="1.0", metavar="R",
                        help="playback speed factor (default 1.0)")
    parser.add_argument("--loop", action="store_true", help="replay until interrupted")
    parser.add_argument("--start-offset", default="0", metavar="S",
                        help="start S seconds into the bag")
    parser.add_argument("--topics", nargs="+", metavar="T", help="replay only these topics")
    parser.add_argument("--remap", nargs="+", action="extend", default=[], metavar="FROM:=TO",
                        help="publish topic FROM as TO")
    parser.add_argument("--wait-for-subscribers", default="2", metavar="S",
                        help="wait up to S seconds for a subscriber on every topic before "
                             "starting (default 2; 0: do not wait)")
    parser.add_argument("--delay", default="0.2", metavar="S",
                        help="once every topic has a subscriber, wait S seconds more before "
                             "publishing (default 0.2; like ros2 bag play --delay): a subscriber "
                             "whose own side of discovery finishes later misses what is "
                             "published before, and that takes longer on a loaded machine")
    parser.add_argument("--clock", nargs="?", const="40", default=None, metavar="HZ",
                        help="publish /clock (rosgraph_msgs/Clock) from the bag's time at HZ "
                             "(default 40, like ros2 bag play --clock) and at every message, for "
                             "nodes running with use_sim_time:=true")
    parser.add_argument("--quiet", action="store_true", help="no progress display")


class _Terminate(Exception):
    pass


def run(args: argparse.Namespace) -> int:
    # validated here, not by argparse: bad values are one-line errors (exit 2)
    args.rate = positive_rate(str(args.rate))
    args.start_offset = non_negative(str(args.start_offset))
    args.wait_for_subscribers = non_negative(str(args.wait_for_subscribers), "--wait-for-subscribers")
    args.delay = non_negative(str(getattr(args, "delay", "0.2")), "--delay")
    clock_hz = None
    if getattr(args, "clock", None) is not None:
        clock_hz = non_negative(str(args.clock), "--clock")
        if not 0.1 <= clock_hz <= 10000:
            raise BagError(f"--clock: rate must be 0.1..10000 Hz, got {args.clock}")
    plan = ReplayPlan(args.bag, topics=args.topics, remaps=parse_remaps(args.remap),
                      start_offset_s=args.start_offset)
    try:
        import rclpy
        from rclpy.duration import Duration
        from rclpy.signals import SignalHandlerOptions
    except ImportError as exc:
        raise ChatterMonitorError(f"replay needs rclpy (ROS 2 Jazzy): {exc}") from None

    def on_term(signum, frame):
        raise _Terminate()

    previous_term = signal.signal(signal.SIGTERM, on_term)
    rclpy.init(args=None, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    progress = Progress(plan, args.rate, enabled=not args.quiet)
    sent = 0
    try:
        node = rclpy.create_node(NODE_NAME)
        publishers = {}
        for topic in plan.topics:
            qos = rclpy_qos(plan.info.topics[topic].offered_qos_profiles)
            publishers[topic] = node.create_publisher(plan.classes[topic], plan.output[topic], qos)
        clock = None if clock_hz is None else SimClock(node, clock_hz)
        if clock is not None:
            clock.publish(plan.start_ns)
        _wait_for_subscribers(publishers, args.wait_for_subscribers, args.delay)
        if not args.quiet:
            mapping = ", ".join(t if plan.output[t] == t else f"{t} -> {plan.output[t]}"
                                for t in plan.topics)
            print(f"[replay] {plan.info.path}: {plan.count} messages on {mapping}, "
                  f"{(plan.info.end_time_ns - plan.start_ns) / 1e9:.2f} s at rate {args.rate:g}",
                  file=sys.stderr, flush=True)
        loop = 0
        while True:
            t_wall0 = time.monotonic()
            for msg in plan.messages():
                due = t_wall0 + (msg.log_time_ns - plan.start_ns) / 1e9 / args.rate
                if clock is not None:      # keep /clock ticking while waiting
                    clock.wait_until(due, t_wall0, plan.start_ns, args.rate)
                    clock.publish(msg.log_time_ns)
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                publishers[msg.topic].publish(msg.data)
                sent += 1
                progress.update(msg.log_time_ns, sent, loop)
            progress.update(plan.info.end_time_ns, sent, loop, force=True)
            if plan.reader.stopped is not None or not args.loop:
                break
            loop += 1
            plan.rewind()
        for pub in publishers.values():   # let reliable subscribers receive the tail
            pub.wait_for_all_acked(Duration(seconds=1.0))
    except (KeyboardInterrupt, _Terminate):
        progress.done()
        print(f"[replay] interrupted after {sent} messages", file=sys.stderr)
        return 130
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        signal.signal(signal.SIGTERM, previous_term)
    progress.done()
    if plan.bad_payloads:
        print(f"chatter-monitor: warning: skipped {plan.bad_payloads} messages whose payload is "
              f"not a std_msgs/msg/Float64", file=sys.stderr)
    if plan.reader.stopped is not None:
        print(f"chatter-monitor: warning: {plan.reader.stopped.describe(plan.info)}; "
              f"replayed {sent} messages, stopped there", file=sys.stderr)
    elif not args.quiet:
        print(f"[replay] done: {sent} messages", file=sys.stderr)
    return 0


class SimClock:
    """``/clock`` from the bag: the bag time of the replay position, at ``hz`` and at every
    message (QoS as rclpy's time source subscribes: best effort, depth 1)."""

    def __init__(self, node, hz: float):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        self._msg = Clock()
        self.period_s = 1.0 / hz
        self.count = 0
        self._pub = node.create_publisher(Clock, "/clock", QoSProfile(
            depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))

    def publish(self, bag_time_ns: int) -> None:
        sec, nanosec = divmod(int(bag_time_ns), 1_000_000_000)
        self._msg.clock.sec, self._msg.clock.nanosec = sec, nanosec
        self._pub.publish(self._msg)
        self.count += 1

    def wait_until(self, due_monotonic: float, t_wall0: float, start_ns: int, rate: float) -> None:
        """Sleep until ``due_monotonic``, publishing the running bag time every period."""
        while True:
            now = time.monotonic()
            if now >= due_monotonic:
                return
            time.sleep(min(self.period_s, due_monotonic - now))
            if time.monotonic() < due_monotonic:
                self.publish(start_ns + int((time.monotonic() - t_wall0) * rate * 1e9))


def _wait_for_subscribers(publishers: dict, timeout_s: float, delay_s: float = 0.2) -> None:
    if timeout_s <= 0:
        return
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() > 0 for p in publishers.values()):
            time.sleep(delay_s)   # let the subscribers' side of discovery settle
            return
        time.sleep(0.05)
    lonely = [p.topic_name for p in publishers.values() if p.get_subscription_count() == 0]
    print(f"[replay] no subscriber on {', '.join(lonely)} after {timeout_s:g} s; publishing anyway",
          file=sys.stderr)

