"""Bundled bags with a ``/vibration`` topic (issue 9), generated from the map's own model.

``chatter-monitor make-bags`` writes them next to the classical scenarios
(:mod:`chatter_monitor.bags.scenarios`).  The signal comes from
:mod:`chatter_monitor.detection.synthetic` -- the time-domain simulation of
the map's cutter configuration for the regenerative part, the receptance for
the forced response, runout and sensor noise -- so after a change of the
physics the bags are regenerated from the new map with the same command.

``vibration_chatter``  fixed spindle speed; the depth of cut is ramped from
                       half the map's limit into the lobe (3x the limit; 5x if
                       the time-domain model needs it), held, and stepped back.
                       The speed is the first candidate where the time-domain
                       model chatters with a frequency clear of the spindle
                       harmonics and inside the map's listening bands.
``vibration_forced``   heavy forced vibration and no chatter: the speed where
                       a tooth-passing harmonic sits on a structural mode,
                       strong runout, 40 dB SNR, a speed change to a second
                       resonant speed and back (the comb must follow), depth
                       at 40 % of the map's limit along the way.

Topics: ``/spindle_speed`` (Float64, rad/s, 100 Hz, noise), ``/depth_of_cut``
(Float64, m, 10 Hz), ``/vibration`` (``std_msgs/msg/Float32MultiArray``,
acceleration in m/s^2 at 20 kHz in 1024-sample chunks, layout
``dim = [{label: samples, size: 1024, stride: 1024}]``, ``data_offset 0``; each
chunk logged 1 ms after its last sample, +-0.3 ms jitter).  The ground truth
(onset of growth, chatter frequency, growth rates) and what the offline
detector decides are written to each bag's ``custom_data``; generation fails
if the detector would not find the designed outcome.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chatter_monitor.bags.rosbag2 import BagWriter, QosProfile, float64_cdr
from chatter_monitor.core.errors import BagError
from chatter_monitor.detection.detector import ChatterDetector, DetectorSettings
from chatter_monitor.detection.listening import ChatterFrequencies
from chatter_monitor.detection.synthetic import SyntheticCut, SyntheticSignal, synthesise
from chatter_monitor.recording.multiarray import (FLOAT32_MULTI_ARRAY, chunk_message,
                                                  decode_multi_array,
                                                  encode_float32_multi_array)
from chatter_monitor.stability.stability_map import StabilityMap

VIBRATION_TOPIC = "/vibration"
SPEED_TOPIC = "/spindle_speed"
DEPTH_TOPIC = "/depth_of_cut"
FLOAT64 = "std_msgs/msg/Float64"
SAMPLE_RATE_HZ = 20000.0
CHUNK = 1024
LATENCY_NS = 1_000_000
JITTER_NS = 300_000
EPOCH_NS = 1_736_150_400 * 1_000_000_000
SEED = 20240609
SCENARIOS = ("vibration_chatter", "vibration_forced")
INPUT_QOS = (QosProfile(history="keep_last", depth=10, reliability="reliable", durability="volatile"),)
#: the vibration topic is offered like a DAQ driver would: best effort, a few chunks deep
VIBRATION_QOS = (QosProfile(history="keep_last", depth=50, reliability="best_effort",
                            durability="volatile"),)


@dataclass
class VibrationPlan:
    name: str
    title: str
    cut: SyntheticCut
    notes: str
    expect_chatter: bool


def _model(stability_map: StabilityMap):
    from chatter_monitor.model.config import reconstruct
    from chatter_monitor.stability.receptance import build_structure
    if not stability_map.config:
        raise BagError("stability map: carries no cutter configuration; vibration bags need "
                       "the structure for the time-domain simulation")
    cfg = reconstruct(stability_map.config)
    return cfg, build_structure(cfg)


def _limit(m: StabilityMap, speed: float) -> float:
    iv = m.intervals_at(speed)
    return float(iv[:, 0].min()) if iv.size else float(m.depth_max)


def _harmonic_offset_hz(f: float, speed: float) -> float:
    fs = speed / (2 * math.pi)
    return abs(f / fs - round(f / fs)) * fs


def _usable_speeds(m: StabilityMap) -> np.ndarray:
    lo, hi = m.speed_range
    top = hi
    if m.system_threshold:
        top = min(top, 0.6 * m.system_threshold)
    # tooth passing below the anti-alias band for the forced lines to be seen
    teeth = int(m.config.get("cutting", {}).get("teeth", 8)) if m.config else 8
    top = min(top, 0.4 * SAMPLE_RATE_HZ * 2 * math.pi / teeth)
    return np.geomspace(max(lo * 1.5, 800.0), max(top, lo * 2), 14)


def plan_chatter(m: StabilityMap, cfg, structure, cache: dict, seed: int) -> VibrationPlan:
    freqs = ChatterFrequencies(m)
    cands = _usable_speeds(m)
    # try the middle of the range first (neither the slowest nor the fastest speeds)
    order = np.argsort(np.abs(np.log(cands) - np.log(np.median(cands))))
    for i in order:
        speed = float(cands[i])
        lim = _limit(m, speed)
        if not (lim < m.depth_max / 5):
            continue
        for factor in (3.0, 5.0):
            probe = SyntheticCut(SAMPLE_RATE_HZ, 0.2, [(0.0, speed)], [(0.0, factor * lim)])
            sig = synthesise(probe, structure, cfg.cutting, cache)
            p = sig.points[0]
            pred = freqs.at(speed)
            inside = pred.size and np.min(np.abs(pred - p.frequency_hz) / p.frequency_hz) < 0.1
            if p.growth_rate_per_s > 15.0 and _harmonic_offset_hz(p.frequency_hz, speed) > 80.0 \
                    and inside and p.frequency_hz < 0.4 * SAMPLE_RATE_HZ:
                ramp = [(3.0 + 0.2 * k, (0.5 + (factor - 0.5) * k / 5) * lim) for k in range(6)]
                depth = [(0.0, 0.5 * lim)] + ramp + [(6.5, factor * lim), (6.6, 0.5 * lim),
                                                     (9.0, 0.5 * lim)]
                cut = SyntheticCut(SAMPLE_RATE_HZ, 9.0, [(0.0, speed)], depth, snr_db=20.0,
                                   runout=0.05, seed=seed)
                notes = (f"speed {speed:.0f} rad/s, tooth passing {cfg.cutting.teeth * speed / (2 * math.pi):.0f} Hz; "
                         f"depth {0.5 * lim * 1e3:.4f} mm -> {factor * lim * 1e3:.4f} mm "
                         f"(3.0-4.0 s) -> {0.5 * lim * 1e3:.4f} mm at 6.6 s; map limit "
                         f"{lim * 1e3:.4f} mm; SNR 20 dB")
                return VibrationPlan("vibration_chatter",
                                     "depth ramped into a lobe at fixed speed: chatter starts",
                                     cut, notes, True)
    raise BagError("stability map: no speed where the time-domain model chatters clear of the "
                   "spindle harmonics inside the listening bands; cannot build vibration_chatter")


def plan_forced(m: StabilityMap, cfg, structure, cache: dict, seed: int) -> VibrationPlan:
    cands = np.linspace(_usable_speeds(m)[0], _usable_speeds(m)[-1], 400)
    teeth = cfg.cutting.teeth
    rec = structure.receptance(np.outer(cands, teeth * np.arange(1, 3)), cands)
    mag = np.abs(rec.yy).max(axis=1)
    order = np.argsort(mag)[::-1]
    first = float(cands[order[0]])
    second = next((float(cands[k]) for k in order if abs(cands[k] - first) > 0.15 * first), first * 1.2)
    path = np.linspace(min(first, second), max(first, second), 40)
    lim = min(_limit(m, float(s)) for s in path)
    depth = 0.4 * lim
    for _ in range(4):
        cut = SyntheticCut(SAMPLE_RATE_HZ, 9.0, [(0.0, first), (3.0, first), (4.5, second),
                                                  (6.0, second), (7.0, first), (9.0, first)],
                           [(0.0, depth)], snr_db=40.0, runout=0.1, seed=seed + 1)
        probe = SyntheticCut(SAMPLE_RATE_HZ, 0.2, [(0.0, first)], [(0.0, depth)])
        p1 = synthesise(probe, structure, cfg.cutting, cache).points[0]
        p2 = synthesise(SyntheticCut(SAMPLE_RATE_HZ, 0.2, [(0.0, second)], [(0.0, depth)]),
                        structure, cfg.cutting, cache).points[0]
        if p1.growth_rate_per_s < -3.0 and p2.growth_rate_per_s < -3.0:
            notes = (f"speed {first:.0f} rad/s (a tooth-passing harmonic on a mode) -> "
                     f"{second:.0f} rad/s (3.0-4.5 s) -> back at 6.0-7.0 s; depth "
                     f"{depth * 1e3:.4f} mm (40 % of the lowest map limit on the way); runout 10 %, "
                     f"SNR 40 dB")
            return VibrationPlan("vibration_forced",
                                 "heavy forced vibration at resonant tooth passing, no chatter",
                                 cut, notes, False)
        depth *= 0.5
    raise BagError("stability map: no stable depth for vibration_forced")


PLANNERS = {"vibration_chatter": plan_chatter, "vibration_forced": plan_forced}


def chunk_times_ns(n_samples: int, rng) -> list[tuple[int, int, int]]:
    """(first sample, end sample, log time ns) of each chunk."""
    out = []
    for i in range(0, n_samples - CHUNK + 1, CHUNK):
        end = i + CHUNK
        t = EPOCH_NS + int(round(end / SAMPLE_RATE_HZ * 1e9)) + LATENCY_NS \
            + int(rng.integers(-JITTER_NS, JITTER_NS + 1))
        out.append((i, end, t))
    return out


def messages(sig: SyntheticSignal, seed: int):
    """(log_time_ns, topic, cdr bytes) of a synthetic signal, in time order."""
    rng = np.random.default_rng([seed, 9])
    items = []
    for t, v in zip(sig.speed_times_s, sig.speed_readings):
        items.append((EPOCH_NS + int(round(t * 1e9)) + 2_000_000, SPEED_TOPIC, float64_cdr(float(v))))
    dk = np.asarray(sig.cut.depth_knots, dtype=float)
    td = np.arange(0.0, sig.cut.duration_s, 0.1) + 0.005
    depth = np.interp(td, dk[:, 0], dk[:, 1]) * (1 + 2e-3 * rng.standard_normal(td.size))
    for t, v in zip(td, depth):
        items.append((EPOCH_NS + int(round(t * 1e9)), DEPTH_TOPIC, float64_cdr(float(v))))
    x32 = sig.x.astype(np.float32)
    for a, b, t in chunk_times_ns(sig.x.size, rng):
        items.append((t, VIBRATION_TOPIC, encode_float32_multi_array(chunk_message(x32[a:b]))))
    items.sort(key=lambda it: (it[0], it[1]))
    return items


# --------------------------------------------------------------------------- offline fusion
@dataclass
class FusedStep:
    t_s: float
    verdict: str
    model_verdict: str
    mismatch: str | None
    chatter: bool
    indicator_db: float | None
    chatter_frequency_hz: float | None


def replay_offline(stability_map: StabilityMap, items, *, sample_rate_hz: float = SAMPLE_RATE_HZ,
                   teeth: int | None = None, start_ns: int = EPOCH_NS) -> tuple[list[FusedStep], ChatterDetector]:
    """The node's fusion over (log_time_ns, topic, cdr) messages, offline: every input
    and every chunk gives one fused step (times in s from ``start_ns``)."""
    from chatter_monitor.bags.rosbag2 import decode_float64
    from chatter_monitor.monitor.evaluator import Evaluator
    from chatter_monitor.monitor.fusion import Fusion

    teeth = teeth or int(stability_map.config.get("cutting", {}).get("teeth", 8))
    freqs = ChatterFrequencies(stability_map)
    det = ChatterDetector(DetectorSettings(sample_rate_hz, teeth), freqs, keep_spectrum=False)
    ev = Evaluator(stability_map)
    fu = Fusion(ev, teeth, frequencies=freqs)
    speed = depth = None
    state = None
    steps: list[FusedStep] = []
    for t_ns, topic, data in items:
        t = (t_ns - start_ns) / 1e9
        if topic == SPEED_TOPIC:
            speed = decode_float64(data)
            det.set_speed(speed, t)
        elif topic == DEPTH_TOPIC:
            depth = decode_float64(data)
        elif topic == VIBRATION_TOPIC:
            state = det.add_chunk(decode_multi_array(data, FLOAT32_MULTI_ARRAY), t_end_s=t)
        if speed is None or depth is None:
            continue
        model = ev.evaluate(speed, depth, t_ns)
        st = fu.fuse(model, state, t)
        steps.append(FusedStep(t, st.evaluation.verdict, model.verdict, st.mismatch,
                               bool(state and state.chatter),
                               None if state is None else state.indicator_db,
                               None if state is None else state.chatter_frequency_hz))
    return steps, det


def transitions(steps: list[FusedStep]) -> list[FusedStep]:
    out = []
    for s in steps:
        if not out or (s.verdict, s.mismatch) != (out[-1].verdict, out[-1].mismatch):
            out.append(s)
    return out


def write_bag(out: Path, plan: VibrationPlan, sig: SyntheticSignal, items, custom: dict) -> Path:
    path = out / plan.name
    with BagWriter(path, overwrite=True, custom_data=custom) as bag:
        bag.add_topic(SPEED_TOPIC, FLOAT64, INPUT_QOS)
        bag.add_topic(DEPTH_TOPIC, FLOAT64, INPUT_QOS)
        bag.add_topic(VIBRATION_TOPIC, FLOAT32_MULTI_ARRAY, VIBRATION_QOS)
        for t, topic, data in items:
            bag.write(topic, data, t)
    return path


def make_vibration_bags(stability_map: StabilityMap, out_dir: str | Path, *, seed: int = SEED,
                        names: tuple[str, ...] = SCENARIOS, log=lambda text: None,
                        map_label: str = "") -> list[dict]:
    """Generate the vibration bags and ``VIBRATION.md``; one summary dict per bag
    (as :func:`chatter_monitor.bags.scenarios.make_bags`)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg, structure = _model(stability_map)
    cache: dict = {}
    results = []
    for name in names:
        plan = PLANNERS[name](stability_map, cfg, structure, cache, seed)
        sig = synthesise(plan.cut, structure, cfg.cutting, cache)
        if sig.chatters != plan.expect_chatter:
            raise BagError(f"{name}: the time-domain model {'does not chatter' if plan.expect_chatter else 'chatters'} "
                           f"on the planned cut")
        items = messages(sig, seed)
        steps, det = replay_offline(stability_map, items)
        onsets = [e for e in det.events if e.kind == "onset"]
        trans = transitions(steps)
        if plan.expect_chatter and not onsets:
            raise BagError(f"{name}: the detector does not find the chatter of the planned cut")
        if not plan.expect_chatter and onsets:
            raise BagError(f"{name}: the detector reports chatter at {onsets[0].t_s:.2f} s on a "
                           f"stable cut")
        first = onsets[0] if onsets else None
        expected = ", then ".join(
            f"{s.verdict}{' (model ' + s.model_verdict + ')' if s.verdict != s.model_verdict else ''}"
            f"{' [model_mismatch: ' + s.mismatch + ']' if s.mismatch else ''} at {s.t_s:.1f} s"
            for s in trans)
        truth = (f"ground truth: growth starts at {sig.onset_s:.3f} s "
                 f"(time-domain growth rate {max(p.growth_rate_per_s for p in sig.points):.1f} 1/s, "
                 f"chatter {max(sig.points, key=lambda p: p.growth_rate_per_s).frequency_hz:.0f} Hz); "
                 f"detected at {first.t_s:.3f} s, {first.chatter_frequency_hz:.0f} Hz"
                 if first is not None and sig.onset_s is not None else
                 "ground truth: the time-domain growth rate stays negative (no chatter); "
                 "the detector decides nothing")
        custom = {
            "chatter_monitor.scenario": name,
            "chatter_monitor.description": plan.title,
            "chatter_monitor.plan": plan.notes,
            "chatter_monitor.seed": str(seed),
            "chatter_monitor.map_config_hash": stability_map.config_hash,
            "chatter_monitor.vibration_sample_rate_hz": f"{SAMPLE_RATE_HZ:g}",
            "chatter_monitor.vibration_chunk_samples": str(CHUNK),
            "chatter_monitor.ground_truth_onset_s": "none" if sig.onset_s is None else repr(sig.onset_s),
            "chatter_monitor.expected_detection_onset_s": "none" if first is None else repr(first.t_s),
            "chatter_monitor.expected_chatter_frequency_hz":
                "none" if first is None else repr(first.chatter_frequency_hz),
            "chatter_monitor.expected_verdicts": " ".join(s.verdict for s in trans),
        }
        path = write_bag(out, plan, sig, items, custom)
        size = sum(f.stat().st_size for f in path.iterdir())
        results.append({"name": name, "path": str(path), "title": plan.title,
                        "notes": plan.notes + "; " + truth, "duration_s": plan.cut.duration_s,
                        "messages": len(items), "bytes": size, "expected": expected,
                        "verdicts": [s.verdict for s in trans]})
        log(f"{path}: {plan.title}; {size / 1024:.0f} KiB; {truth}")
    write_notes(out, results, stability_map, map_label, seed)
    return results


def write_notes(out: Path, results: list[dict], stability_map: StabilityMap, map_label: str,
                seed: int) -> Path:
    lines = [
        "# Vibration bags",
        "",
        "rosbag2 bags (MCAP) like the others, plus `/vibration`: `std_msgs/msg/Float32MultiArray`,",
        f"tool-tip acceleration (m/s^2, y direction) at {SAMPLE_RATE_HZ:g} Hz in {CHUNK}-sample "
        "chunks, layout",
        f"`dim = [{{label: samples, size: {CHUNK}, stride: {CHUNK}}}]`, `data_offset: 0`, offered "
        "best effort (a DAQ driver's QoS).",
        "Replay them into a node started with `-p vibration_sample_rate_hz:=20000`.",
        "",
        f"Generated (do not edit) by `chatter-monitor make-bags` from `{map_label or 'the map'}` "
        f"(config hash `{stability_map.config_hash[:12]}`, seed {seed}) with",
        "`chatter_monitor/detection/synthetic.py`: the time-domain simulation of the map's cutter",
        "(growth rate, chatter frequency and sidebands), the forced response of eq. (16) with",
        "runout through the tip receptance, white sensor noise at the stated SNR.  The ground",
        "truth (the time the simulated growth rate turns positive) and what the monitor's",
        "detector and fusion report offline are in each bag's `custom_data` and here:",
        "",
    ]
    for r in results:
        lines.append(f"- `{r['name']}/` ({r['duration_s']:.0f} s, {r['title']}; {r['notes']}): "
                     f"the monitor reports {r['expected']}.")
    lines.append("")
    path = out / "VIBRATION.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


__all__ = ["SCENARIOS", "VIBRATION_TOPIC", "SAMPLE_RATE_HZ", "CHUNK", "make_vibration_bags",
           "replay_offline", "transitions", "messages", "PLANNERS"]
