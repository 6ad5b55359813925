"""The bundled scenario bags, generated deterministically from a stability map.

``chatter-monitor make-bags --map MAP --out bags/`` writes one rosbag2 (MCAP)
bag per scenario and ``bags/README.md``.  The operating points are chosen from
the map itself, so the scenarios keep their meaning when the solver or the
preset changes:

``speed_sweep``  constant depth; the spindle speed dwells in a stable pocket,
                 ramps into a lobe, dwells there, ramps into the next pocket...
                 The depth is the one that gives the most pocket/lobe
                 alternations below the threshold warning band.
``depth_step``   fixed speed at the deepest stable pocket; the depth of cut
                 steps from half the limit to near the limit, into the lobe,
                 and back.
``high_speed``   depth well below every lobe; the speed ramps from 75 % of the
                 system instability threshold into the warning band, past the
                 threshold, and back down.

Signals: ``/spindle_speed`` (std_msgs/msg/Float64, rad/s) at about 100 Hz with
Gaussian measurement noise, sample-time jitter and S-curve (bounded
acceleration) ramps; ``/depth_of_cut`` (Float64, m) at about 10 Hz with a
little noise.  A fixed seed makes the bags byte-for-byte reproducible.

The expected verdicts written to the README and to each bag's ``custom_data``
are what :func:`chatter_monitor.bags.offline.evaluate_messages` (the live node's
evaluator) reports on the generated messages; generation fails if the
scenario's designed verdict sequence does not appear, i.e. if the map offers no
meaningful scenario.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chatter_monitor.core.errors import BagError, ChatterMonitorError
from chatter_monitor.monitor.evaluation import (ABOVE_THRESHOLD, CHATTER, NEAR_LIMIT, NEAR_THRESHOLD, STABLE)
from chatter_monitor.monitor.evaluator import DEFAULT_HYSTERESIS, Evaluator
from chatter_monitor.stability.stability_map import StabilityMap
from chatter_monitor.bags.rosbag2 import BagWriter, QosProfile, float64_cdr

SPEED_TOPIC = "/spindle_speed"
DEPTH_TOPIC = "/depth_of_cut"
FLOAT64 = "std_msgs/msg/Float64"
SEED = 20240607
#: start of every bag: 2025-01-06 08:00:00 UTC (a Monday morning shift)
EPOCH_NS = 1_736_150_400 * 1_000_000_000
SPEED_PERIOD_NS = 10_000_000     # 100 Hz
DEPTH_PERIOD_NS = 100_000_000    # 10 Hz
DEPTH_PHASE_NS = 5_000_000       # depth samples sit between two speed samples
JITTER_NS = 400_000              # +-0.4 ms uniform sample-time jitter
SPEED_NOISE = 2e-4               # relative 1-sigma speed noise (encoder)
DEPTH_NOISE = 2e-3               # relative 1-sigma depth noise
SPEED_ACCEL = 1500.0             # rad/s^2, mean acceleration of a ramp
WARN_MARGIN, WARN_FRACTION = 0.2, 0.9   # the node's defaults (issue 4)
STABLE_FRACTION = 0.72           # "comfortably stable": depth <= 0.72 x the limit (margin 0.28)
SCENARIOS = ("speed_sweep", "depth_step", "high_speed")
#: bags with a /vibration topic (issue 9): chatter_monitor/bags/vibration.py, notes in VIBRATION.md
VIBRATION_SCENARIOS = ("vibration_chatter", "vibration_forced")


# --------------------------------------------------------------------------- profiles
@dataclass(frozen=True)
class Segment:
    """Hold ``value`` (``ramp=False``) or ramp to it (S-curve) over ``duration_s``."""

    value: float
    duration_s: float
    ramp: bool = False


def profile(start: float, segments: list[Segment], t_s: np.ndarray) -> np.ndarray:
    """Piecewise signal: holds and smoothstep ramps (bounded acceleration)."""
    out = np.full(t_s.shape, float(start))
    t0, v0 = 0.0, float(start)
    for seg in segments:
        t1 = t0 + seg.duration_s
        sel = (t_s >= t0) & (t_s < t1)
        if seg.ramp:
            x = (t_s[sel] - t0) / seg.duration_s
            out[sel] = v0 + (seg.value - v0) * (3 * x ** 2 - 2 * x ** 3)
        else:
            out[sel] = seg.value
        out[t_s >= t1] = seg.value
        t0, v0 = t1, seg.value
    return out


def total_duration(segments: list[Segment]) -> float:
    return float(sum(s.duration_s for s in segments))


def ramp_time(a: float, b: float) -> float:
    """A ramp's duration at about SPEED_ACCEL, between 1.5 and 4 s."""
    return float(np.clip(abs(b - a) / SPEED_ACCEL * 1.5, 1.5, 4.0))


@dataclass
class Plan:
    """A scenario before sampling: what it is and its speed and depth profiles."""

    name: str
    title: str
    speed_start: float
    speed_segments: list[Segment]
    depth_start: float
    depth_segments: list[Segment]
    designed: tuple[str, ...]      # verdicts that must appear, in this order
    notes: str

    @property
    def duration_s(self) -> float:
        return max(total_duration(self.speed_segments), total_duration(self.depth_segments))


# --------------------------------------------------------------------------- map analysis
class MapView:
    """The parts of a map the scenarios are chosen from (conservative lookups)."""

    def __init__(self, m: StabilityMap):
        self.map = m
        self.speeds = np.asarray(m.speeds, dtype=float)
        first = np.minimum(np.asarray(m.first_unstable_depth, dtype=float), m.depth_max)
        # between grid speeds the evaluator uses the union of both neighbours:
        # take the lowest limit of each grid speed and its neighbours
        padded = np.concatenate([[first[0]], first, [first[-1]]])
        self.limit_low = np.minimum(np.minimum(padded[:-2], padded[1:-1]), padded[2:])
        self.limit = first
        lo, hi = m.speed_range
        thr = m.system_threshold
        self.threshold = thr if thr is not None and math.isfinite(thr) and lo < thr else None
        # stay well clear of the map's edges and of the threshold warning band
        top = hi * 0.98
        if self.threshold is not None:
            top = min(top, (WARN_FRACTION - DEFAULT_HYSTERESIS) * self.threshold * 0.96)
        self.usable = (self.speeds >= lo * 1.03 + 10 * SPEED_NOISE * lo) & (self.speeds <= top)
        if self.usable.sum() < 5:
            raise BagError("stability map: too few grid speeds below the threshold warning band "
                           "to build scenarios")

    def unstable_robust(self, i: int, depth: float) -> bool:
        """Depth (with noise) inside an unstable interval at grid speed i and around it."""
        m = self.map
        s = self.speeds
        probes = [s[i]]
        if i > 0:
            probes.append(0.5 * (s[i - 1] + s[i]))
        if i + 1 < s.size:
            probes.append(0.5 * (s[i] + s[i + 1]))
        for d in (depth * (1 - 4 * DEPTH_NOISE), depth * (1 + 4 * DEPTH_NOISE)):
            for sp in probes:
                if m.is_stable(float(sp), float(d)):
                    return False
        return True

    def runs_at_depth(self, depth: float) -> list[tuple[str, int, int]]:
        """Alternating runs ('stable' | 'chatter', first index, last index) over usable speeds."""
        kinds = []
        for i in range(self.speeds.size):
            if not self.usable[i]:
                kinds.append(None)
            elif depth <= STABLE_FRACTION * self.limit_low[i]:
                kinds.append("stable")
            elif self.unstable_robust(i, depth):
                kinds.append("chatter")
            else:
                kinds.append(None)      # near a boundary: neither
        runs: list[tuple[str, int, int]] = []
        i = 0
        while i < len(kinds):
            if kinds[i] is None:
                i += 1
                continue
            j = i
            while j + 1 < len(kinds) and kinds[j + 1] == kinds[i]:
                j += 1
            if j - i + 1 >= 3:          # at least three grid speeds wide
                if runs and runs[-1][0] == kinds[i]:
                    runs[-1] = (kinds[i], runs[-1][1], j)
                else:
                    runs.append((kinds[i], i, j))
            i = j + 1
        while runs and runs[0][0] != "stable":
            runs.pop(0)
        while runs and runs[-1][0] != "stable":
            runs.pop()
        return runs

    def pockets(self) -> list[int]:
        """Grid indices of local maxima of the chatter limit (stable pockets), deepest first."""
        f = self.limit
        idx = [i for i in range(1, f.size - 1)
               if self.usable[i] and f[i] > f[i - 1] and f[i] >= f[i + 1]
               and f[i] < self.map.depth_max]
        return sorted(idx, key=lambda i: -f[i])


# --------------------------------------------------------------------------- scenario plans
def plan_speed_sweep(view: MapView, max_runs: int = 5) -> Plan:
    usable = view.limit[view.usable]
    lo_d, hi_d = float(usable.min()), float(min(usable.max(), view.map.depth_max))
    best = None
    for depth in np.geomspace(lo_d * 1.02, hi_d, 160):
        runs = view.runs_at_depth(float(depth))
        if len(runs) < 3:
            continue
        width = min(r[2] - r[1] + 1 for r in runs)
        score = (min(len(runs), max_runs), width)
        if best is None or score > best[0]:
            best = (score, float(depth), runs)
    if best is None:
        raise BagError("stability map: no depth of cut has a stable pocket, a lobe and another "
                       "pocket below the threshold warning band; cannot build speed_sweep")
    _, depth, runs = best
    if len(runs) > max_runs:   # keep the max_runs consecutive runs whose narrowest is widest
        starts = range(0, len(runs) - max_runs + 1, 2)
        k = max(starts, key=lambda k: min(r[2] - r[1] for r in runs[k:k + max_runs]))
        runs = runs[k:k + max_runs]
    s = view.speeds
    centres = []
    for n, (kind, i, j) in enumerate(runs):
        idx = np.arange(i, j + 1)
        if kind == "chatter":          # the middle of the lobe
            k = (i + j) // 2
        elif 0 < n < len(runs) - 1:    # a pocket between two lobes: its deepest point
            k = i + int(np.argmax(view.limit_low[i:j + 1]))
        else:                          # first / last pocket: comfortably inside, near the lobe
            ok = idx[depth <= 0.6 * view.limit_low[i:j + 1]]
            ok = ok[(ok >= i + 2) & (ok <= j - 2)] if j - i >= 4 else ok
            if ok.size:
                k = int(ok.max() if n == 0 else ok.min())
            else:
                k = i + int(np.argmax(view.limit_low[i:j + 1]))
        centres.append(float(s[k]))
    kinds = [kind for kind, _, _ in runs]
    if len(runs) <= 3:   # few lobes: sweep up and back down again
        centres = centres + centres[-2::-1]
        kinds = kinds + kinds[-2::-1]
    segments = [Segment(centres[0], 2.5)]
    for a, b in zip(centres[:-1], centres[1:]):
        segments += [Segment(b, ramp_time(a, b), ramp=True), Segment(b, 2.5)]
    designed = tuple(STABLE if kind == "stable" else CHATTER for kind in kinds)
    notes = (f"depth {depth * 1e3:.4f} mm; speeds visited "
             + " -> ".join(f"{c:.0f}" for c in centres) + " rad/s")
    return Plan(name="speed_sweep",
                title="speed sweep through stable pockets and lobes at constant depth",
                speed_start=centres[0], speed_segments=segments,
                depth_start=depth, depth_segments=[Segment(depth, total_duration(segments))],
                designed=designed, notes=notes)


def _first_interval_top(view: MapView, speed: float) -> float:
    iv = view.map.intervals_at(speed)
    return float(iv[0, 1]) if iv.size else view.map.depth_max


def plan_depth_step(view: MapView) -> Plan:
    pockets = view.pockets()
    if pockets:
        k = pockets[0]
    else:   # no pocket: the usable speed with the deepest limit
        cand = np.where(view.usable & (view.limit < view.map.depth_max))[0]
        if cand.size == 0:
            raise BagError("stability map: no speed below the threshold warning band has a "
                           "chatter limit under depth_max; cannot build depth_step")
        k = int(cand[np.argmax(view.limit_low[cand])])
    speed = float(view.speeds[k])
    limit = float(view.limit_low[k])
    top = _first_interval_top(view, speed)
    d_stable, d_near = 0.5 * limit, 0.9 * limit
    d_chatter = min(1.3 * limit, 0.5 * (limit + top))
    if not view.unstable_robust(k, d_chatter):
        raise BagError(f"stability map: the lobe at {speed:.0f} rad/s is too thin for a "
                       f"depth step into chatter")
    hold = 3.0
    # steps, not ramps: a new pass starts at its programmed depth
    depth_segments = [Segment(d_stable, hold), Segment(d_near, hold),
                      Segment(d_chatter, hold), Segment(d_stable, hold)]
    dur = total_duration(depth_segments)
    notes = (f"speed {speed:.0f} rad/s (chatter limit {limit * 1e3:.4f} mm); depth "
             f"{d_stable * 1e3:.4f} -> {d_near * 1e3:.4f} -> {d_chatter * 1e3:.4f} -> "
             f"{d_stable * 1e3:.4f} mm")
    return Plan(name="depth_step", title="depth step into chatter at fixed speed",
                speed_start=speed, speed_segments=[Segment(speed, dur)],
                depth_start=d_stable, depth_segments=depth_segments,
                designed=(STABLE, NEAR_LIMIT, CHATTER, STABLE), notes=notes)


def plan_high_speed(view: MapView) -> Plan:
    thr = view.threshold
    lo, hi = view.map.speed_range
    if thr is None:
        raise BagError("stability map: no system instability threshold inside the map's speed "
                       "range; cannot build high_speed")
    s_base = 0.75 * thr
    s_warn = 0.5 * (WARN_FRACTION + 1.0) * thr          # 95 % of the threshold
    # the threshold sits halfway between the warning speed and the top speed, so
    # it is crossed at the ramps' fastest, not while the spindle settles
    s_above = min(thr + (thr - s_warn), 0.5 * (thr + hi))
    if s_above <= thr * (1 + 10 * SPEED_NOISE) or s_base <= lo * 1.05:
        raise BagError("stability map: its speed range does not extend far enough around the "
                       f"threshold {thr:.0f} rad/s for high_speed")
    s = view.speeds
    # every grid speed from the base speed up to the threshold (the union rule
    # between grid speeds is covered by taking each speed's and its neighbours' limits)
    band = (s >= s_base * 0.97) & (s < thr)
    limit = float(view.limit[band].min()) if band.any() else view.map.depth_max
    depth = min(0.5 * limit, 0.5 * view.map.depth_max)
    segments = [Segment(s_base, 2.5),
                Segment(s_warn, ramp_time(s_base, s_warn), ramp=True), Segment(s_warn, 2.5),
                Segment(s_above, 1.2, ramp=True), Segment(s_above, 1.5),
                Segment(s_warn, 1.2, ramp=True),
                Segment(s_base, ramp_time(s_warn, s_base), ramp=True), Segment(s_base, 2.5)]
    notes = (f"depth {depth * 1e3:.4f} mm; speed {s_base:.0f} -> {s_warn:.0f} -> {s_above:.0f} "
             f"-> {s_base:.0f} rad/s (threshold {thr:.0f} rad/s)")
    return Plan(name="high_speed",
                title="high-speed run approaching and crossing the system instability threshold",
                speed_start=s_base, speed_segments=segments,
                depth_start=depth, depth_segments=[Segment(depth, total_duration(segments))],
                designed=(STABLE, NEAR_THRESHOLD, ABOVE_THRESHOLD, NEAR_THRESHOLD, STABLE),
                notes=notes)


PLANNERS = {"speed_sweep": plan_speed_sweep, "depth_step": plan_depth_step,
            "high_speed": plan_high_speed}


# --------------------------------------------------------------------------- sampling
@dataclass
class Samples:
    speed_t_ns: np.ndarray
    speed: np.ndarray
    depth_t_ns: np.ndarray
    depth: np.ndarray

    def messages(self):
        """(log_time_ns, topic, value) in time order."""
        items = [(int(t), SPEED_TOPIC, float(v)) for t, v in zip(self.speed_t_ns, self.speed)]
        items += [(int(t), DEPTH_TOPIC, float(v)) for t, v in zip(self.depth_t_ns, self.depth)]
        items.sort(key=lambda x: x[0])
        return items


def sample(plan: Plan, seed: int = SEED) -> Samples:
    rng = np.random.default_rng([seed, SCENARIOS.index(plan.name)])
    dur = plan.duration_s
    n_speed = int(round(dur * 1e9 / SPEED_PERIOD_NS)) + 1
    n_depth = int(dur * 1e9 // DEPTH_PERIOD_NS) + 1
    ts = np.arange(n_speed, dtype=np.int64) * SPEED_PERIOD_NS
    td = np.arange(n_depth, dtype=np.int64) * DEPTH_PERIOD_NS + DEPTH_PHASE_NS
    ts = ts + rng.integers(-JITTER_NS, JITTER_NS + 1, n_speed)
    td = td + rng.integers(-JITTER_NS, JITTER_NS + 1, n_depth)
    ts[0] = 0   # the first speed sample opens the bag
    speed = profile(plan.speed_start, plan.speed_segments, ts / 1e9)
    speed = speed * (1 + SPEED_NOISE * rng.standard_normal(n_speed))
    depth = profile(plan.depth_start, plan.depth_segments, td / 1e9)
    depth = depth * (1 + DEPTH_NOISE * rng.standard_normal(n_depth))
    return Samples(speed_t_ns=ts + EPOCH_NS, speed=speed, depth_t_ns=td + EPOCH_NS, depth=depth)


# --------------------------------------------------------------------------- expected verdicts
def _is_subsequence(needle, haystack) -> bool:
    it = iter(haystack)
    return all(any(v == h for h in it) for v in needle)


def expected_transitions(samples: Samples, stability_map: StabilityMap):
    """What the monitor reports on these samples (the node's evaluator and defaults)."""
    from chatter_monitor.bags.offline import ValueMessage, evaluate_messages, transitions
    ev = Evaluator(stability_map, warn_margin=WARN_MARGIN, threshold_warn_fraction=WARN_FRACTION)
    msgs = (ValueMessage(topic, t, v) for t, topic, v in samples.messages())
    return transitions(evaluate_messages(msgs, ev))


def describe(plan: Plan, trans, start_ns: int = EPOCH_NS) -> str:
    parts = []
    for e in trans:
        parts.append(f"{e.verdict} at {(e.stamp_ns - start_ns) / 1e9:.1f} s")
    return ", then ".join(parts)


# --------------------------------------------------------------------------- writing
QOS = (QosProfile(history="keep_last", depth=10, reliability="reliable", durability="volatile"),)


def write_bag(out_dir: Path, plan: Plan, samples: Samples, stability_map: StabilityMap,
              trans, seed: int) -> Path:
    path = out_dir / plan.name
    custom = {
        "chatter_monitor.scenario": plan.name,
        "chatter_monitor.description": plan.title,
        "chatter_monitor.plan": plan.notes,
        "chatter_monitor.seed": str(seed),
        "chatter_monitor.map_config_hash": stability_map.config_hash,
        "chatter_monitor.map_name": str(stability_map.config.get("name", "")),
        "chatter_monitor.expected_verdicts": " ".join(e.verdict for e in trans),
    }
    with BagWriter(path, overwrite=True, custom_data=custom) as bag:
        bag.add_topic(SPEED_TOPIC, FLOAT64, QOS)
        bag.add_topic(DEPTH_TOPIC, FLOAT64, QOS)
        for t, topic, value in samples.messages():
            bag.write(topic, float64_cdr(value), t)
    return path


def make_bags(stability_map: StabilityMap, out_dir: str | Path, *, seed: int = SEED,
              names: tuple[str, ...] = SCENARIOS, map_label: str = "",
              log=lambda text: None) -> list[dict]:
    """Generate the scenario bags and README; returns one summary dict per bag."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    view = MapView(stability_map)
    results = []
    for name in (n for n in names if n in PLANNERS):
        plan = PLANNERS[name](view)
        samples = sample(plan, seed)
        trans = expected_transitions(samples, stability_map)
        verdicts = [e.verdict for e in trans]
        if not _is_subsequence(plan.designed, verdicts):
            raise BagError(f"{name}: the monitor would report {' -> '.join(verdicts)}, not the "
                           f"designed {' -> '.join(plan.designed)}; the map does not support "
                           f"this scenario")
        path = write_bag(out, plan, samples, stability_map, trans, seed)
        size = sum(f.stat().st_size for f in path.iterdir())
        results.append({"name": name, "path": str(path), "title": plan.title, "notes": plan.notes,
                        "duration_s": round(plan.duration_s, 2),
                        "messages": int(samples.speed.size + samples.depth.size),
                        "bytes": size, "expected": describe(plan, trans),
                        "verdicts": verdicts})
        log(f"{path}: {plan.title}; {size / 1024:.0f} KiB; expects {' -> '.join(verdicts)}")
    if results:
        write_readme(out, results, stability_map, map_label, seed)
    vib = tuple(n for n in names if n in VIBRATION_SCENARIOS)
    if vib:   # issue 9: generated from the map's configuration (time-domain simulation)
        from chatter_monitor.bags import vibration
        results += vibration.make_vibration_bags(stability_map, out, names=vib, log=log,
                                                 map_label=map_label)
    return results


def write_readme(out: Path, results: list[dict], stability_map: StabilityMap, map_label: str,
                 seed: int) -> Path:
    name = stability_map.config.get("name", "")
    thr = stability_map.system_threshold
    lines = [
        "# Scenario bags",
        "",
        "rosbag2 bags (written with `rosbags` for ROS 2 Jazzy -- `ros_distro: rosbags` in `metadata.yaml` --, metadata version 9, MCAP storage, CDR, `ros2msg` schemas,",
        "`offered_qos_profiles` per topic): `/spindle_speed` (`std_msgs/msg/Float64`, rad/s,",
        "~100 Hz, noise, S-curve ramps) and `/depth_of_cut` (`std_msgs/msg/Float64`, m, ~10 Hz).",
        "They open with `ros2 bag play`, Foxglove, Rerun and the `rosbags` library.",
        "",
        f"Generated (do not edit) from the map of `{name or map_label}`"
        + (f" (`{map_label}`)" if map_label and name else "")
        + f", config hash `{stability_map.config_hash[:12]}`, seed {seed}"
        + (f", system instability threshold {thr:.0f} rad/s" if thr else "") + ".",
        _map_method_line(stability_map),
        "The speeds and depths are picked from the map (its pockets, lobes and threshold), so",
        "after a change of the solver or the preset regenerate map and bags:",
        "",
        "    chatter-monitor lobes config/example2_sigma05.yaml -o bags/stability_map.json.gz",
        "    chatter-monitor make-bags --map bags/stability_map.json.gz --out bags",
        "",
        "What the monitor reports with its default parameters (warn_margin 0.2,",
        "threshold_warn_fraction 0.9), times from the start of the bag; check with",
        "`chatter-monitor evaluate-bag bags/NAME --map bags/stability_map.json.gz`, or replay",
        "into a running node with `chatter-monitor replay bags/NAME`:",
        "",
    ]
    entries = {r["name"]: f"- `{r['name']}/` ({r['duration_s']:.0f} s, {r['title']}; {r['notes']}): "
                          f"the monitor reports {r['expected']}." for r in results}
    path = out / "README.md"
    if path.exists() and set(entries) != set(SCENARIOS):
        # (make-bags --only: the other bags' lines stay as they were)
        for line in path.read_text(encoding="utf-8").splitlines():
            for name in SCENARIOS:
                if name not in entries and line.startswith(f"- `{name}/`"):
                    entries[name] = line
    lines += [entries[n] for n in SCENARIOS if n in entries]
    lines += ["", "Bags with a `/vibration` topic (accelerometer chunks, chatter detection: "
              "`vibration_chatter/`, `vibration_forced/`) are described in `VIBRATION.md`.", ""]
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


# --------------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--map", required=True, metavar="MAP",
                        help="stability map file (e.g. from 'chatter-monitor lobes')")
    parser.add_argument("--out", default="bags", metavar="DIR",
                        help="output directory (default: bags)")
    parser.add_argument("--seed", type=int, default=SEED, help=f"random seed (default {SEED})")
    parser.add_argument("--only", nargs="+", choices=SCENARIOS + VIBRATION_SCENARIOS, metavar="NAME",
                        help=f"generate only these scenarios "
                             f"({', '.join(SCENARIOS + VIBRATION_SCENARIOS)})")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    stability_map = StabilityMap.load(args.map)
    names = tuple(args.only) if args.only else SCENARIOS + VIBRATION_SCENARIOS
    try:
        results = make_bags(stability_map, args.out, seed=args.seed, names=names,
                            map_label=str(args.map),
                            log=(lambda text: None) if args.json else
                            (lambda text: print(text, file=sys.stderr)))
    except OSError as exc:
        raise ChatterMonitorError(f"{args.out}: cannot write bags: {exc.strerror}") from None
    if args.json:
        json.dump(results, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        for r in results:
            print(f"{r['name']}: {r['expected']}")
    return 0


def _map_method_line(stability_map) -> str:
    """One README line: how the map's intervals were computed (issue 8)."""
    cfg = stability_map.config if isinstance(stability_map.config, dict) else {}
    sense = (cfg.get("cutting") or {}).get("spin_sense", "with_teeth")
    method = stability_map.method or "zoa"
    name = {"zoa": "zero-order (averaged A(t))",
            "sd": "semi-discretisation (Floquet multipliers)"}.get(method, method)
    return (f"Map method: {name}, chosen by `map.method: {(cfg.get('map') or {}).get('method', 'auto')}`; "
            f"bar spin sense `{sense}` (the bar spins with its teeth since issue 8: limit depths near "
            f"the critical speed and the threshold differ from maps made before).")
