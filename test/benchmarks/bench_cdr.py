"""Do the hand-written CDR encoders (recording/schemas.py) earn their keep?

    python test/benchmarks/bench_cdr.py [-n N]

Per message, side by side, for the three recorded types built as the node
builds them (a diagnostic status with the eight key-values, a Float64):

- ``fast``      schemas.FAST_ENCODERS (dict -> bytes)
- ``mcap_ros2`` the encoder behind mcap_ros2.writer.Writer (dict -> bytes)
- ``rosbags``   rosbags' Typestore.serialize_cdr (dict -> typestore message -> bytes)
- ``rclpy``     rclpy.serialization.serialize_message of the rclpy message the
                node publishes anyway (so no build cost is counted for it)

then McapRecorder.write of one input update (four messages:
the input, /diagnostics, ~/stability_margin, ~/recommended_spindle_speed)
with the fast encoders and with mcap_ros2's only.  Every encoder's bytes are
compared with the fast encoder's first (they must be identical).

End to end, whole process (evaluate-bag with --mcap):

    hyperfine -w 1 -r 10 \
        '.venv/bin/python test/benchmarks/bench_cdr.py --evaluate-bag bags/speed_sweep --encoders fast' \
        '.venv/bin/python test/benchmarks/bench_cdr.py --evaluate-bag bags/speed_sweep \
         --encoders mcap_ros2 --out /tmp/b.mcap'
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from chatter_monitor.monitor import outputs as O  # noqa: E402
from chatter_monitor.monitor.evaluation import STABLE, Evaluation  # noqa: E402
from chatter_monitor.recording import schemas  # noqa: E402

EV = Evaluation(verdict=STABLE, level=0, message="stable: depth 1.00 mm at 1000 rad/s, 40% below "
                "the limit 1.67 mm", spindle_speed_rad_s=1000.0, depth_of_cut_m=0.001,
                limit_depth_m=0.00167, depth_margin=0.4, instability_threshold_rad_s=52000.0,
                threshold_margin=0.98, recommended_spindle_speed_rad_s=None, stamp_ns=1_750_000_000)


def per_call(fn, n: int) -> float:
    fn()
    t = time.perf_counter_ns()
    for _ in range(n):
        fn()
    return (time.perf_counter_ns() - t) / n / 1000.0


def encoders():
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    T = store.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Status, KV = T["diagnostic_msgs/msg/DiagnosticStatus"], T["diagnostic_msgs/msg/KeyValue"]

    def rosbags_diag(d):
        h = d["header"]
        return store.serialize_cdr(T[O.DIAGNOSTIC_ARRAY](
            header=Header(stamp=Time(sec=h["stamp"]["sec"], nanosec=h["stamp"]["nanosec"]),
                          frame_id=h["frame_id"]),
            status=[Status(level=s["level"], name=s["name"], message=s["message"],
                           hardware_id=s["hardware_id"],
                           values=[KV(key=kv["key"], value=kv["value"]) for kv in s["values"]])
                    for s in d["status"]]), O.DIAGNOSTIC_ARRAY).tobytes()

    def rosbags_float(d):
        return store.serialize_cdr(T[O.FLOAT64](data=d["data"]), O.FLOAT64).tobytes()

    dyn = {t: schemas.generic_encoder(t, schemas.SCHEMAS[t]) for t in (O.FLOAT64, O.DIAGNOSTIC_ARRAY)}
    out = {"fast": schemas.FAST_ENCODERS, "mcap_ros2": dyn,
           "rosbags": {O.FLOAT64: rosbags_float, O.DIAGNOSTIC_ARRAY: rosbags_diag}}
    return out


def same_message(type_name: str, a: bytes, b: bytes) -> bool:
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    return store.deserialize_cdr(a, type_name) == store.deserialize_cdr(b, type_name)


def rclpy_messages():
    try:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from rclpy.serialization import serialize_message
        from std_msgs.msg import Float64
    except ImportError:
        return None
    d = O.diagnostic_array(EV, hardware_id="cutter_bar")
    s = d["status"][0]
    msg = DiagnosticArray(status=[DiagnosticStatus(
        level=bytes([s["level"]]), name=s["name"], message=s["message"],
        hardware_id=s["hardware_id"], values=[KeyValue(key=kv["key"], value=kv["value"])
                                              for kv in s["values"]])])
    msg.header.stamp.sec, msg.header.stamp.nanosec = d["header"]["stamp"].values()
    return {O.FLOAT64: (serialize_message, Float64(data=1000.0)),
            O.DIAGNOSTIC_ARRAY: (serialize_message, msg)}


def evaluate_bag(bag: str, encoders: str, out: str) -> None:
    """``chatter-monitor evaluate-bag BAG --map bags/stability_map.json.gz --mcap OUT`` in
    this process, with the fast encoders or with mcap_ros2's only (to time the two side by side as whole processes)."""
    from chatter_monitor.cli.main import main as cli
    if encoders == "mcap_ros2":
        schemas.FAST_ENCODERS.clear()
    root = Path(__file__).resolve().parents[2]
    sys.exit(cli(["evaluate-bag", bag, "--map", str(root / "bags" / "stability_map.json.gz"),
                  "--mcap", out, "--json"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=20000)
    ap.add_argument("--evaluate-bag", metavar="BAG", help="run evaluate-bag on BAG (end to end)")
    ap.add_argument("--encoders", choices=("fast", "mcap_ros2"), default="fast")
    ap.add_argument("--out", default="/tmp/bench_cdr.mcap")
    args = ap.parse_args()
    if args.evaluate_bag:
        return evaluate_bag(args.evaluate_bag, args.encoders, args.out)
    n = args.n
    msgs = {O.FLOAT64: O.float64(1000.0), O.DIAGNOSTIC_ARRAY: O.diagnostic_array(
        EV, hardware_id="cutter_bar")}
    build = per_call(lambda: O.diagnostic_array(EV, hardware_id="cutter_bar"), n)
    encs = encoders()
    ros = rclpy_messages()
    print(f"per message, us (mean of {n}); building the DiagnosticArray dict: {build:.2f} us")
    print(f"{'type':<38}" + "".join(f"{k:>11}" for k in [*encs, "rclpy"]))
    for t, m in msgs.items():
        ref = encs["fast"][t](m)
        row = f"{t:<38}"
        for name, e in encs.items():
            assert e[t](m) == ref, f"{name} encodes {t} differently"
            row += f"{per_call(lambda: e[t](m), n):11.2f}"
        if ros is not None:
            fn, obj = ros[t]
            # (Fast CDR leaves its padding bytes uninitialised: compare decoded)
            assert same_message(t, fn(obj), ref), f"rclpy encodes {t} differently"
            row += f"{per_call(lambda: fn(obj), n):11.2f}"
        print(row)

    from chatter_monitor.recording.mcap_log import McapRecorder
    from chatter_monitor.stability.stability_map import StabilityMap
    import numpy as np
    smap = StabilityMap(speeds=np.array([500.0, 60000.0]), depth_max=0.01,
                        intervals=[np.zeros((0, 2))] * 2, system_threshold=None)
    outputs = O.Outputs("cutter_bar")
    print(f"\nend to end: McapRecorder.write of one input update (4 messages, incl. building "
          f"them), us, mean of {n}")
    for label, fast in (("fast encoders", True), ("mcap_ros2 only", False)):
        saved = dict(schemas.FAST_ENCODERS)
        if not fast:
            schemas.FAST_ENCODERS.clear()
        try:
            with tempfile.TemporaryDirectory() as d:
                rec = McapRecorder(d, stability_map=smap)
                i = [0]

                def update():
                    i[0] += 1
                    t = 1_750_000_000_000_000_000 + i[0] * 1_000_000
                    rec.write(*outputs.input("spindle_speed", 1000.0), t)
                    for out in outputs.evaluation(EV).messages:
                        rec.write(*out, t)
                print(f"  {label:<16}{per_call(update, n):8.2f}")
                rec.close()
        finally:
            schemas.FAST_ENCODERS.update(saved)


if __name__ == "__main__":
    main()
