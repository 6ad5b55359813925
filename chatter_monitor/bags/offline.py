"""``chatter-monitor evaluate-bag``: a bag through the monitor's evaluator, offline.

The same :class:`~chatter_monitor.monitor.evaluator.Evaluator` as the live node, fed
with the bag's messages in recorded order and stamped with their recorded log
times, as fast as the machine allows; optionally the same MCAP and Rerun
recorders as the node.  Prints each verdict transition (time from the start of
the bag, speed, depth, limit depth, recommended speed), or JSON.

Semantics shared with the node (see :func:`evaluate_messages`): an evaluation
on every input update once both a speed and a depth have been received; a
stale record when the recorded stream has a gap longer than
``stale_timeout_s`` (the node's 1 Hz idle check would see it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

from chatter_monitor.core.errors import BagError, ChatterMonitorError, ConfigError
from chatter_monitor.core.overwrite import refuse_overwrite
from chatter_monitor.core.jsonio import clean_json
from chatter_monitor.monitor.evaluation import STALE_INPUT, Evaluation
from chatter_monitor.monitor.inputs import DEPTH, SPEED, InputState

SPEED_TOPIC = "/spindle_speed"
DEPTH_TOPIC = "/depth_of_cut"
FLOAT64 = "std_msgs/msg/Float64"


@dataclass(frozen=True)
class ValueMessage:
    """One decoded input: which topic, when (ns), what value (in the topic's unit)."""

    topic: str
    stamp_ns: int
    value: float


def evaluate_messages(messages: Iterable[ValueMessage], evaluator, *,
                      speed_topic: str = SPEED_TOPIC, depth_topic: str = DEPTH_TOPIC,
                      speed_scale: float = 1.0, depth_scale: float = 1.0,
                      stale_timeout_s: float | None = 1.0,
                      on_input=None) -> Iterator[Evaluation]:
    """Evaluations in input order, exactly as the node makes them (bag time for receipt time).

    Every speed or depth update yields one evaluation: stale ("waiting for
    ...") until both have been received, stale while either is older than
    ``stale_timeout_s``, else the evaluator's verdict.  Between two inputs, the
    moment an input becomes older than the timeout yields one stale record (the
    node's housekeeping timer).  ``on_input(msg)`` is called for every input
    after its evaluation (the node records the input after publishing).
    """
    from chatter_monitor.monitor.evaluation import STALE

    names = {speed_topic: SPEED, depth_topic: DEPTH}
    scale = {speed_topic: speed_scale, depth_topic: depth_scale}
    inputs = InputState(stale_timeout_s)    # recorded log times stand in for receipt times
    level = STALE                           # the node starts stale, waiting for input
    for msg in messages:
        if msg.topic not in names:
            continue
        expiry = inputs.expiry_ns()
        if expiry is not None and level != STALE and msg.stamp_ns > expiry:
            # the node's housekeeping timer would have seen the gap at ``expiry``
            ev = evaluator.stale(expiry, detail=inputs.staleness(expiry + 1))
            level = ev.level
            yield ev
        inputs.update(names[msg.topic], msg.value, msg.stamp_ns)
        why = inputs.staleness(msg.stamp_ns)
        if why is not None:
            ev = evaluator.stale(msg.stamp_ns, detail=why)
        else:
            ev = evaluator.evaluate(inputs.values[SPEED] * scale[speed_topic],
                                    inputs.values[DEPTH] * scale[depth_topic], msg.stamp_ns)
        level = ev.level
        yield ev
        if on_input is not None:
            on_input(msg)


def transitions(evaluations: Iterable[Evaluation], initial: str | None = STALE_INPUT) -> list[Evaluation]:
    """The evaluations whose verdict differs from the previous one.

    ``initial`` is the verdict before the first evaluation: the node starts
    stale, so a leading stale record is not a transition.
    """
    out: list[Evaluation] = []
    previous = initial
    for ev in evaluations:
        if ev.verdict != previous:
            out.append(ev)
            previous = ev.verdict
    return out


def verdict_sequence(evaluations: Iterable[Evaluation], *, drop_stale_ends: bool = True) -> list[str]:
    """Verdict of each transition; leading and trailing stale records dropped if asked
    (before the first and after the last input a live node is stale by design)."""
    seq = [e.verdict for e in transitions(evaluations)]
    if drop_stale_ends:
        while seq and seq[0] == STALE_INPUT:
            seq.pop(0)
        while seq and seq[-1] == STALE_INPUT:
            seq.pop()
    return seq


# --------------------------------------------------------------------------- bag input
def bag_inputs(bag_path: str | Path, *, speed_topic: str = SPEED_TOPIC,
               depth_topic: str = DEPTH_TOPIC, stop_report=None):
    """Open a bag, check it has the monitor's topics, return (info, reader, iterator of
    ValueMessage).  Messages on other topics are skipped."""
    from chatter_monitor.bags.rosbag2 import BagReader, decode_float64, open_bag

    info = open_bag(bag_path)
    info.require_topics({speed_topic: FLOAT64, depth_topic: FLOAT64})
    reader = BagReader(info)

    def gen():
        for m in reader.messages(topics={speed_topic, depth_topic}):
            yield ValueMessage(m.topic, m.log_time_ns, decode_float64(m.data, m.topic))
    return info, reader, gen()


def report_damage(stopped: str | None, used: int, nothing: str, partial: str) -> None:
    """A damaged bag (``stopped``: where its reading stopped, or None): BagError when none
    of it was ``used`` (``nothing`` says what could not be done), else a warning that the
    command did ``partial``."""
    if stopped and used == 0:
        raise BagError(f"{stopped}: {nothing}")
    if stopped:
        print(f"chatter-monitor: warning: {stopped}; {partial}", file=sys.stderr)


# --------------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    from chatter_monitor.monitor.settings import BY_NAME, DEPTH_UNITS, SPEED_UNITS
    parser.add_argument("bag", metavar="BAG", help="rosbag2 bag directory (metadata.yaml + .mcap)")
    parser.add_argument("--map", required=True, metavar="MAP", help="stability map file")
    parser.add_argument("--mcap", metavar="OUT.mcap",
                        help="record inputs and outputs to this MCAP file, as the node does")
    parser.add_argument("--rrd", metavar="OUT.rrd", help="write a Rerun recording to this file")
    parser.add_argument("--json", action="store_true", help="print the transitions as JSON")
    parser.add_argument("--speed-topic", default=SPEED_TOPIC, help=f"(default {SPEED_TOPIC})")
    parser.add_argument("--depth-topic", default=DEPTH_TOPIC, help=f"(default {DEPTH_TOPIC})")
    parser.add_argument("--speed-unit", choices=tuple(SPEED_UNITS), default="rad_s",
                        help="unit of the speed topic, as the node's speed_unit (default rad_s)")
    parser.add_argument("--depth-unit", choices=tuple(DEPTH_UNITS), default="m",
                        help="unit of the depth topic, as the node's depth_unit (default m)")
    for name in ("warn_margin", "threshold_warn_fraction", "hysteresis", "stale_timeout_s"):
        spec = BY_NAME[name]
        parser.add_argument("--" + name.replace("_", "-"), type=float, default=spec.default,
                            metavar="X", help=f"as the node's parameter (default {spec.default:g})")
    parser.add_argument("--hardware-id", default=BY_NAME["hardware_id"].default,
                        help="hardware_id of the recorded diagnostics")
    parser.add_argument("--display-speed-unit", choices=BY_NAME["display_speed_unit"].choices,
                        default=BY_NAME["display_speed_unit"].default,
                        help="unit of the speeds printed, in the messages and the Rerun view, as the "
                             "node's display_speed_unit (default rpm)")
    parser.add_argument("--display-depth-unit", choices=BY_NAME["display_depth_unit"].choices,
                        default=BY_NAME["display_depth_unit"].default,
                        help="unit of the depths printed (default mm)")


def _fmt(value, scale=1.0, spec=".1f") -> str:
    return "-" if value is None else format(value * scale, spec)


def run(args: argparse.Namespace) -> int:
    from chatter_monitor.monitor.evaluator import Evaluator
    from chatter_monitor.monitor.settings import DEPTH_UNITS, SPEED_UNITS, validate_value
    from chatter_monitor.stability.stability_map import StabilityMap

    for name in ("warn_margin", "threshold_warn_fraction", "hysteresis", "stale_timeout_s"):
        setattr(args, name, validate_value(name, getattr(args, name)))
    try:
        args.hardware_id = validate_value("hardware_id", args.hardware_id)
    except ConfigError as exc:
        raise ConfigError(f"--hardware-id{str(exc)[len('hardware_id'):]}") from None
    if args.speed_topic == args.depth_topic:
        raise ConfigError(f"--speed-topic / --depth-topic: both are {args.speed_topic}")
    for flag in ("mcap", "rrd"):
        if getattr(args, flag):
            refuse_overwrite(getattr(args, flag), [args.bag, args.map], f"--{flag}")
    info, reader, inputs = bag_inputs(args.bag, speed_topic=args.speed_topic,
                                      depth_topic=args.depth_topic)
    stability_map = StabilityMap.load(args.map)
    from chatter_monitor.core.units import DisplayUnits
    units = DisplayUnits(args.display_speed_unit, args.display_depth_unit)
    evaluator = Evaluator(stability_map, warn_margin=args.warn_margin,
                          threshold_warn_fraction=args.threshold_warn_fraction,
                          hysteresis=args.hysteresis,
                          input_units=(args.speed_unit, args.depth_unit), units=units)
    bag_hash = info.custom_data.get("chatter_monitor.map_config_hash")
    if bag_hash and stability_map.config_hash and bag_hash != stability_map.config_hash:
        print(f"chatter-monitor: note: {args.bag} was generated from another map "
              f"(config hash {bag_hash[:12]}, {args.map} has {stability_map.config_hash[:12]})",
              file=sys.stderr)

    sink = Recorders(stability_map, mcap_path=args.mcap, rrd_path=args.rrd,
                     hardware_id=args.hardware_id, start_ns=info.starting_time_ns,
                     speed_topic=args.speed_topic, depth_topic=args.depth_topic, units=units)
    t0 = time.perf_counter()
    count = 0
    trans: list[Evaluation] = []
    try:
        for ev in evaluate_messages(inputs, evaluator, speed_topic=args.speed_topic,
                                    depth_topic=args.depth_topic,
                                    speed_scale=SPEED_UNITS[args.speed_unit],
                                    depth_scale=DEPTH_UNITS[args.depth_unit],
                                    stale_timeout_s=args.stale_timeout_s, on_input=sink.input):
            count += 1
            if sink.evaluation(ev):
                trans.append(ev)
    finally:
        sink.close()
    elapsed = time.perf_counter() - t0
    start = info.starting_time_ns
    stopped = reader.stopped.describe(info) if reader.stopped else None
    if args.json:
        doc = {"bag": str(args.bag), "map": str(args.map), "evaluations": count,
               "elapsed_s": round(elapsed, 4), "truncated": stopped,
               "mcap": str(args.mcap) if args.mcap else None,
               "rrd": str(args.rrd) if args.rrd else None,
               "transitions": [{"time_s": (e.stamp_ns - start) / 1e9, **e.to_dict()}
                               for e in trans]}
        json.dump(clean_json(doc), sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(f"{args.bag}: {count} evaluations in {elapsed:.3f} s, "
              f"{len(trans)} verdict transitions")
        sk, dk = units.speed_unit, units.depth_unit
        sv, dv = 1.0 / units.speed_scale, 1.0 / units.depth_scale
        dspec = ".4f" if dk == "mm" else ".7f"
        print(f"{'time_s':>8}  {'verdict':<16}{'speed_' + sk:>12}{'depth_' + dk:>12}"
              f"{'limit_' + dk:>12}{'recommended_' + sk:>19}")
        for e in trans:
            print(f"{(e.stamp_ns - start) / 1e9:8.3f}  {e.verdict:<16}"
                  f"{_fmt(e.spindle_speed_rad_s, sv, '.0f'):>12}{_fmt(e.depth_of_cut_m, dv, dspec):>12}"
                  f"{_fmt(e.limit_depth_m, dv, dspec):>12}"
                  f"{_fmt(e.recommended_spindle_speed_rad_s, sv, '.0f'):>19}")
    report_damage(stopped, count, "nothing could be evaluated", "evaluated what was readable")
    if sink.error:
        raise ChatterMonitorError(sink.error)
    return 0




class Recorders:
    """The node's MCAP and Rerun outputs for one evaluation stream, on bag time.

    Writes what :class:`~chatter_monitor.ros.monitor_node.MonitorNode` writes
    (the list of :class:`~chatter_monitor.monitor.outputs.Outputs`: topic
    names, types, messages and QoS profiles are the node's), for each input
    and each evaluation.  :meth:`evaluation` returns True when the verdict changed.
    """

    def __init__(self, stability_map, *, mcap_path=None, rrd_path=None,
                 hardware_id: str = "cutter_bar", start_ns: int = 0,
                 speed_topic: str = SPEED_TOPIC, depth_topic: str = DEPTH_TOPIC, units=None):
        from chatter_monitor.core.units import SHOP
        from chatter_monitor.monitor.outputs import Outputs
        units = units or SHOP

        self.mcap = self.rerun = None
        self.error: str | None = None
        self.outputs = Outputs(hardware_id, names={SPEED: speed_topic, DEPTH: depth_topic}, units=units)
        self._roles = {speed_topic: SPEED, depth_topic: DEPTH}
        self.mcap_path = Path(mcap_path) if mcap_path else None
        if self.mcap_path is not None:
            from chatter_monitor.recording.mcap_log import McapRecorder
            if self.mcap_path.suffix != ".mcap":
                raise ChatterMonitorError(f"--mcap {self.mcap_path}: the file name must end in .mcap")
            if self.mcap_path.is_dir():
                raise ChatterMonitorError(f"--mcap {self.mcap_path}: is a directory")
            qos = {topic: q.yaml() for topic, q in self.outputs.qos_profiles().items()}
            self._tmpdir = self.mcap_path.parent / f".{self.mcap_path.name}.parts"
            self.mcap = McapRecorder(self._tmpdir, prefix="evaluate_bag",
                                     stability_map=stability_map, qos_profiles=qos,
                                     chunk_interval_s=None, clock_ns=lambda: start_ns)
            if not self.mcap.healthy:
                raise ChatterMonitorError(f"--mcap {self.mcap_path}: {self.mcap.error}")
        if rrd_path:
            from chatter_monitor.recording.rerun_log import RerunRecorder
            if Path(rrd_path).is_dir():
                raise ChatterMonitorError(f"--rrd {rrd_path}: is a directory")
            self.rerun = RerunRecorder("save", path=str(rrd_path), stability_map=stability_map, units=units)

    def input(self, msg: ValueMessage) -> None:
        if self.mcap is not None:
            self.mcap.write(*self.outputs.input(self._roles[msg.topic], msg.value), msg.stamp_ns)

    def evaluation(self, ev: Evaluation) -> bool:
        step = self.outputs.evaluation(ev)
        if self.mcap is not None:
            for out in step.messages:
                self.mcap.write(*out, ev.stamp_ns)
        if self.rerun is not None:
            self.rerun.log_evaluation(ev, ev.stamp_ns)
            if step.warning is not None:
                self.rerun.log_warning(step.warning, ev.stamp_ns, ev.level)
        return step.changed

    def close(self) -> None:
        if self.mcap is not None:
            self.mcap.close()
            if not self.mcap.healthy:
                self.error = f"--mcap {self.mcap_path}: {self.mcap.error}"
            elif self.mcap.paths:
                self.mcap.paths[-1].replace(self.mcap_path)
            for leftover in self._tmpdir.glob("*"):
                leftover.unlink()
            try:
                self._tmpdir.rmdir()
            except OSError:
                pass
            self.mcap = None
        if self.rerun is not None:
            self.rerun.close()
            if not self.rerun.healthy and self.error is None:
                self.error = f"--rrd: {self.rerun.error}"
            self.rerun = None
