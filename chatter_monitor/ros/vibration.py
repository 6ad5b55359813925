"""The monitor node's vibration input (issue 9): subscription, detector, fusion, outputs.

Enabled by ``vibration_sample_rate_hz > 0`` (0, the default: no subscription,
the node behaves as before).  The node calls :meth:`VibrationInput.fuse` on
every evaluation; everything ROS-free lives in :mod:`chatter_monitor.detection`
(signal, decisions) and :mod:`chatter_monitor.monitor.fusion` (verdicts).

What a DAQ driver publishes
---------------------------
Topic ``vibration`` (relative, remappable), ``std_msgs/msg/Float32MultiArray``
(or ``Float64MultiArray`` with ``vibration_message_type:=float64``): one
channel of consecutive samples at ``vibration_sample_rate_hz``, any number of
samples per message (typically one DAQ buffer, e.g. 1024), published as soon
as the buffer is full, in order.  ``layout.dim`` may be empty or one
dimension ``{label: "samples", size: N, stride: N}``; ``data_offset`` 0.  The
unit is the sensor's (m/s^2, Pa, V): only spectral ratios are used.  A lost
or late chunk is found from the DDS source timestamp (the publisher's write
time) against the sample count, and a chunk lost on the way also from the gap
in the DDS publication sequence numbers (one publisher on the topic; any
length, shorter than ``vibration_gap_tolerance_s`` too); reported on the
vibration status (``gaps``, ``missing_s``) and never stitched: the analysis
restarts after it.  A late chunk is held until the next one shows whether
samples were lost (:mod:`chatter_monitor.detection.buffer`): if not, the two
are analysed as one stream (``late_chunks``).

QoS (chosen on purpose): BEST_EFFORT, VOLATILE, KEEP_LAST 100.  A best-effort
reader matches both SensorDataQoS DAQ drivers and reliable publishers (bag
replay), never slows a DAQ's writer with retransmissions of data that is stale
anyway, and every loss is seen as a gap; 100 chunks are 5 s at 20 Hz, so a
busy Python callback loses nothing.

Outputs
-------
- the stability status (``/diagnostics``, ``~/status``) becomes
  ``chatter_detected`` (ERROR) while the signal shows chatter, with the keys
  ``model_verdict``, ``model_mismatch``, ``mismatch``, ``measured_chatter_frequency_hz``,
  ``chatter_indicator_db`` after the node's own; ``~/warning`` says what was
  measured, at which frequency, what the model said, what to do;
- the status ``<node>: vibration`` on ``/diagnostics`` (every
  ``diagnostics_period_s`` and on every change): detector state, indicator,
  threshold, frequencies, the data a decision needs, gaps;
- ``~/observed_boundary`` (``std_msgs/Float64MultiArray``, reliable,
  transient local): ``[speed rad/s, depth m, chatter frequency Hz, indicator
  dB]`` at every measured onset, also appended to the observed-points file
  next to the map (:mod:`chatter_monitor.monitor.observed`); the depth is the
  newest depth input published at or before the decision (source timestamps);
- MCAP: the raw chunks as received, the vibration status, the observed points;
  Rerun: :mod:`chatter_monitor.recording.rerun_vibration`.
"""

from __future__ import annotations

import collections
import math
import queue
import threading
import time
from pathlib import Path

import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float32MultiArray, Float64MultiArray, MultiArrayDimension
from chatter_monitor.ros.publish import quiet_publisher_events

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.detection.detector import (CHATTER, PERIOD_DOUBLING, WAITING, ChatterDetector,
                                                DetectorSettings)
from chatter_monitor.detection.listening import ChatterFrequencies
from chatter_monitor.monitor import outputs as O
from chatter_monitor.monitor.evaluation import ERROR, INVALID_INPUT, OK, STALE_INPUT, WARN, Evaluation
from chatter_monitor.monitor.fusion import Fusion
from chatter_monitor.monitor.inputs import DEPTH
from chatter_monitor.monitor.overload import sequence_gap
from chatter_monitor.monitor.correction import Observation, corrected_map, observations_from_file
from chatter_monitor.monitor.observed import ObservedPoint, append_point, default_path
from chatter_monitor.recording.mcap_log import qos_profile_yaml
from chatter_monitor.ros.node_time import source_time_s
from chatter_monitor.recording.multiarray import FLOAT32_MULTI_ARRAY, FLOAT64_MULTI_ARRAY

TOPIC = "vibration"
OBSERVED_TOPIC = "~/observed_boundary"
STATUS_TASK = "vibration"
VIBRATION_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                           durability=DurabilityPolicy.VOLATILE,
                           history=HistoryPolicy.KEEP_LAST, depth=100)
OBSERVED_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL,
                          history=HistoryPolicy.KEEP_LAST, depth=100)
TYPES = {"float32": (Float32MultiArray, FLOAT32_MULTI_ARRAY, "<f4"),
         "float64": (Float64MultiArray, FLOAT64_MULTI_ARRAY, "<f8")}
EXTRA_KEYS = ("model_verdict", "model_mismatch", "mismatch", "measured_chatter_frequency_hz",
              "chatter_indicator_db")
GAP_WARN_S = 10.0          # the vibration status stays WARN this long after a gap
SPEED_DATING_MAX_S = 2.0   # a speed reading this far from the chunks' source clock is not dated
HELD_FLUSH_S = 0.5         # a late chunk held this long with no chunk after it is analysed


def _event_text(e) -> str:
    """One line for the Rerun event log: an onset (line or period doubling) or a clear."""
    if e.kind != "onset":
        return "chatter cleared"
    if e.heard == PERIOD_DOUBLING:
        return (f"chatter onset at {e.chatter_frequency_hz:.0f} Hz: a period doubling on a "
                f"spindle harmonic")
    return f"chatter onset at {e.chatter_frequency_hz:.0f} Hz, {e.indicator_db:.0f} dB"


def settings_of(node) -> DetectorSettings:
    """The detector settings from the node's parameters (ConfigError names the parameter)."""
    s = node.settings
    teeth = _teeth(node.stability_map)
    try:
        return DetectorSettings(sample_rate_hz=s["vibration_sample_rate_hz"], teeth=teeth,
                                threshold_db=s["vibration_threshold_db"],
                                release_db=s["vibration_release_db"],
                                min_duration_s=s["vibration_min_duration_s"],
                                gap_tolerance_s=s["vibration_gap_tolerance_s"])
    except ConfigError as exc:
        text = str(exc)
        if text.startswith("sample_rate_hz:"):       # (0 is the parameter's "off")
            text = text.replace("must be a number in", "must be 0 (off) or a number in", 1)
        raise ConfigError(f"vibration_{text}") from None


def layout_problem(layout, samples: int) -> str | None:
    """Why a chunk's ``std_msgs/MultiArrayLayout`` is not one channel of ``samples``
    consecutive samples (what a DAQ driver publishes: ``dim`` empty or one dimension of
    that size, ``data_offset`` 0), or None."""
    dims = list(layout.dim)
    if layout.data_offset != 0:
        return f"a chunk with data_offset {layout.data_offset} (expected 0)"
    if len(dims) > 1:
        shape = " x ".join(f"{d.label or '?'}:{d.size}" for d in dims[:4])
        return f"a chunk of {len(dims)} dimensions ({shape}): publish one channel"
    if dims and dims[0].size != samples:
        return f"a chunk whose layout says {dims[0].size} samples but holds {samples}"
    return None


def _teeth(stability_map) -> int:
    cut = (stability_map.config or {}).get("cutting") or {}
    try:
        return int(cut["teeth"])
    except (KeyError, TypeError, ValueError):
        raise ConfigError("vibration_sample_rate_hz: the stability map carries no cutting.teeth; "
                          "the harmonic comb needs the number of teeth") from None


class VibrationInput:
    """The vibration subscription of a :class:`~chatter_monitor.ros.monitor_node.MonitorCore`."""

    @classmethod
    def create(cls, node) -> "VibrationInput | None":
        """The input when ``vibration_sample_rate_hz > 0``, else None."""
        if not node.settings.get("vibration_sample_rate_hz"):
            return None
        return cls(node)

    def __init__(self, node):
        self.node = node
        s = node.settings
        self.settings = settings_of(node)
        self.msg_class, self.type_name, self.dtype = TYPES[s["vibration_message_type"]]
        self.detector = ChatterDetector(self.settings, ChatterFrequencies(node.stability_map))
        self._fusions: dict[int, Fusion] = {}
        self._map_id = id(node.stability_map)
        self.mismatch_time_s = s["vibration_mismatch_time_s"]
        self.chunks = 0
        self.samples = 0
        self.last_chunk_mono: float | None = None
        self.last_fused = None
        self.observed = 0
        self.observed_error: str | None = None
        self._events_seen = 0
        self._gaps_seen = 0
        self._last_gap_mono: float | None = None
        self._status_sig = None
        self._last_status_ns = 0
        self.observed_path = self._observed_path(s)
        # the map corrected by observed chatter (monitor/correction.py), off at width 0
        self.correction_width = float(s.get("observed_correction_width", 0.0))
        self.correction_text = "off" if self.correction_width <= 0 else "no observation applies"
        self._observations: dict = {}           # map key -> [Observation] (model maps' keys)
        self._model_maps: dict = {}             # map key -> the map as computed
        self._corrected: set[int] = set()       # ids of the corrected maps in use
        self._drawn: list = []                  # onsets on the Rerun map view (speed, depth, Hz)
        if self.correction_width > 0:
            self._corrections_from_file()
        self.processed = 0                      # chunks taken by the analysis thread
        self.max_backlog_s = float(s.get("vibration_max_backlog_s", 0.5))
        self.skipped = 0                        # chunks skipped to catch up (analysis thread)
        self.bad_layout_chunks = 0              # chunks whose layout is not one channel
        self.layout_problem: str | None = None  # ... the latest one's
        self._last_layout_mono: float | None = None
        self._skipping = 0                      # ... since the last chunk analysed
        self._waiting: collections.deque = collections.deque()   # arrival (monotonic s) of the
        #                                         chunks given to the analysis and not done
        self._last_skip_mono: float | None = None
        self._taken_mono = 0.0                  # when the analysis thread took the last chunk
        self._last_stamp = 0                    # ... and its node stamp (ns)
        self._first = True
        self._last_speed = None
        self._speed_t = 0.0                     # (analysis thread) the last reading's signal time
        self._queue: queue.Queue = queue.Queue()
        self._last_sequence: int | None = None  # the last chunk's publication sequence number
        self._notes: collections.deque = collections.deque()
        self._guard = node.create_guard_condition(self._on_notes)
        self._worker = threading.Thread(target=self._work, name="vibration-analysis", daemon=True)
        self._worker.start()
        self.sub = node.create_subscription(self.msg_class, TOPIC, self._on_chunk, VIBRATION_QOS)
        node._subs.append(self.sub)                    # destroyed with the node's inputs
        self.topic = self.sub.topic_name
        self.pub_observed = node.create_publisher(Float64MultiArray, OBSERVED_TOPIC, OBSERVED_QOS,
                                                 event_callbacks=quiet_publisher_events())
        self.observed_topic = self.pub_observed.topic_name
        from chatter_monitor.ros import naming
        self.status_name = naming.status_name(node._fqn, STATUS_TASK)
        rec = node.recorders
        rec.set_offered_qos(self.topic, qos_profile_yaml(reliability="best_effort",
                                                         durability="volatile",
                                                         history="keep_last", depth=100))
        rec.set_offered_qos(self.observed_topic, qos_profile_yaml(
            reliability="reliable", durability="transient_local", history="keep_last", depth=100))
        self.rerun = None
        if getattr(rec, "rerun", None) is not None:
            from chatter_monitor.recording.rerun_vibration import VibrationRerun
            self.rerun = VibrationRerun(rec.rerun)
            if id(node._maps.get(None)) in self._corrected:   # corrected from the file above
                stamp = node.get_clock().now().nanoseconds
                drawn = self._map_recorder(None)
                if drawn is not None:
                    drawn.log_corrected_map(node._maps[None], stamp)
                for o in self._observations.get(None, []):
                    self._draw_observed(None, o.speed_rad_s, o.depth_m, None, stamp)
        from rclpy.clock import Clock, ClockType
        self.timer = node.create_timer(0.25, self.heartbeat, clock=Clock(clock_type=ClockType.STEADY_TIME))
        node._log.info(
            f"vibration: {self.topic} [{self.type_name}] at {self.settings.sample_rate_hz:g} Hz, "
            f"{self.settings.teeth} teeth; chatter when the indicator stays >= "
            f"{self.settings.threshold_db:g} dB for the longer of "
            f"{self.settings.min_duration_s:g} s and {self.settings.min_duration_revolutions:g} "
            f"revolutions (clears below {self.settings.release_db:g} dB); observed boundary "
            f"points to {self.observed_path or '(none)'}")

    # ------------------------------------------------------------------ helpers
    def _observed_path(self, s) -> Path | None:
        name = s.get("observed_points_file", "")
        if name == "none":
            return None
        if name:
            return Path(name)
        map_name = s.get("stability_map") or ""
        if map_name:
            try:
                from chatter_monitor.ros import paths
                resolved = paths.resolve(map_name, paths.base_directory(s.get("base_dir", "")))
                return default_path(resolved)
            except Exception:
                return default_path(map_name)
        return None

    # ------------------------------------------------------------------ map correction
    def _corrections_from_file(self) -> None:
        """At start-up: the observed-points file's onsets correct the single map (with a
        tool library the file does not say which tool chattered: only this run's onsets,
        each on the tool that was active)."""
        node = self.node
        if self.observed_path is None or node._library is not None:
            return
        found = observations_from_file(self.observed_path)      # ConfigError names the file
        if found:
            self._observations[None] = found
            self._install_correction(*self._correct(None, node._maps[None], found),
                                     node.get_clock().now().nanoseconds)

    def _correct(self, key, model_map, observations):
        """(key, model map, corrected map, its evaluator, text) from the model map and
        the observations (on any thread: ~0.1 s for a 2000-speed map)."""
        smap, applied = corrected_map(model_map, observations, self.correction_width)
        used = [a for a in applied if a.scale < 1.0]
        text = (f"map corrected by {len(used)} of {len(applied)} observed chatter onset(s) "
                f"(width {self.correction_width:g}): " + "; ".join(
                    a.describe(self.node.evaluator.units) for a in applied[-3:]))
        return key, model_map, smap, self.node._make_evaluator(smap), text

    def _map_recorder(self, key):
        """The Rerun recorder when its map view draws tool ``key``'s computed map, else None
        (a tool library's other tools, a reloaded map: the view keeps the map it started with)."""
        rerun = getattr(self, "rerun", None)          # (None while the node starts)
        rec = None if rerun is None else rerun.recorder
        if rec is None or rec.stability_map is None:
            return None
        return rec if self._model_map(key) is rec.stability_map else None

    def _model_map(self, key):
        """Tool ``key``'s map as computed: the one in use, or what a correction started from."""
        current = self.node._maps.get(key)
        return self._model_maps.get(key, current) if id(current) in self._corrected else current

    def _draw_observed(self, key, speed, depth, freq, stamp: int) -> None:
        """A measured onset on the Rerun map view (``map/observed``), all of them so far."""
        rec = self._map_recorder(key)
        if rec is None or depth is None or not (math.isfinite(speed) and math.isfinite(depth)):
            return
        self._drawn.append((float(speed), float(depth), freq))
        rec.log_observed(list(self._drawn), stamp)

    def _install_correction(self, key, model_map, smap, evaluator, text, stamp: int) -> None:
        """On the executor: the corrected map in place of the key's (if still the same map)."""
        node = self.node
        current = node._maps.get(key)
        if current is not model_map and id(current) not in self._corrected:
            return                              # reloaded meanwhile: corrected on next use
        old = node._evaluators.get(key)
        if self._map_id == id(current):     # the map listened with: no tool change to see
            self._map_id = id(smap)
        self._model_maps[key] = model_map
        self._corrected.discard(id(current))
        self._corrected.add(id(smap))
        node.mapset.replace(key, smap, evaluator)
        fu = self._fusions.pop(id(old), None) if old is not None else None
        if fu is not None:
            fu.use(evaluator)
            self._fusions[id(evaluator)] = fu
        self.correction_text = text
        node._log.info(f"vibration: {text}")
        rec = self._map_recorder(key)
        if rec is not None:
            rec.log_corrected_map(smap, stamp)

    def _observe(self, speed: float, depth: float | None, stamp: int) -> None:
        """A new onset: correct the active map in the background, swap on the executor."""
        if self.correction_width <= 0 or depth is None or not math.isfinite(depth):
            return
        key = self.node.active_tool
        current = self.node._maps.get(key)
        if current is None:
            return
        model_map = self._model_map(key)
        self._model_maps[key] = model_map
        observations = self._observations.setdefault(key, [])
        observations.append(Observation(float(speed), float(depth)))
        observations = list(observations)

        def build():
            try:
                self._notes.append(("correction", (*self._correct(key, model_map, observations), stamp)))
            except Exception as exc:
                self._notes.append(("error", exc))
            self._trigger()
        threading.Thread(target=build, name="map-correction", daemon=True).start()

    def _fusion(self) -> Fusion:
        node = self.node
        key = node.active_tool
        current = node.stability_map
        if self._observations.get(key) and current is not self._model_maps.get(key) \
                and id(current) not in self._corrected:
            # a reloaded map: corrected by the same observations (at once: a reload is rare)
            self._model_maps[key] = current
            self._install_correction(*self._correct(key, current, list(self._observations[key])))
        ev = self.node.evaluator
        fu = self._fusions.get(id(ev))
        if fu is None:
            fu = self._fusions[id(ev)] = Fusion(ev, self.settings.teeth,
                                                mismatch_time_s=self.mismatch_time_s)
        if id(self.node.stability_map) != self._map_id:      # tool change: listen elsewhere
            self._map_id = id(self.node.stability_map)
            self.detector.frequencies = fu.frequencies
        return fu

    def _signal_stale(self, now: float) -> bool:
        timeout = self.node.settings["stale_timeout_s"]
        return self.last_chunk_mono is None or now - self.last_chunk_mono > timeout

    def _feed_speed(self, speed: float | None = None, source_s: float | None = None) -> None:
        """The spindle speed (rad/s, override applied) published at ``source_s`` (s, the
        publisher's clock; None: unknown); without an evaluated one, the node's latest speed
        input (no depth yet: it still steers the comb)."""
        if speed is None:
            raw = self.node.inputs.values.get("spindle_speed")
            if raw is None:
                return
            speed = raw * getattr(self.node, "_speed_factor", 1.0) * getattr(self.node, "_override", 1.0)
            source_s = self.node.inputs.source_s.get("spindle_speed")
        if math.isfinite(speed) and speed >= 0 and speed != self._last_speed:
            self._last_speed = speed
            self._queue.put(("speed", speed, source_s))

    def _set_speed(self, speed: float, source_s: float | None) -> None:
        """(analysis thread) A speed reading to the detector, dated on the signal clock by
        its source time against the last chunk's (the DAQ and the speed publisher sharing a
        clock, as for the observed point's depth): the detector then has each reading where
        the offline detector, fed the readings' times, has it -- not at the end of whichever
        chunk was last when the executor took it.  Undated (the signal's end so far) without
        a source time, before the first chunk, or more than ``SPEED_DATING_MAX_S`` from the
        chunks' clock (two clocks that disagree)."""
        t = self.detector.signal_end_s
        end_source_s = self.detector.end_stamp_s     # the signal's end, on the source clock
        if source_s is not None and end_source_s is not None \
                and abs(source_s - end_source_s) <= SPEED_DATING_MAX_S:
            t += source_s - end_source_s
        self._speed_t = t = max(t, self._speed_t)          # the readings stay in order
        self.detector.set_speed(speed, t)

    # ------------------------------------------------------------------ fusion hook
    def fuse(self, ev: Evaluation) -> Evaluation:
        """The published evaluation for the model's ``ev`` (called by the node for every one)."""
        now = time.monotonic()
        speed = ev.spindle_speed_rad_s if ev.verdict not in (STALE_INPUT, INVALID_INPUT) else None
        self._feed_speed(speed, getattr(self.node, "evaluated_speed_source_s", None))
        det = None if self._signal_stale(now) else self.detector.state
        if ev.verdict in (STALE_INPUT,):
            det = None          # no operating point: nothing to fuse with
        st = self._fusion().fuse(ev, det, now)
        previous = self.last_fused
        self.last_fused = st
        if st.mismatch is not None and (previous is None or previous.mismatch != st.mismatch) \
                and st.evaluation.verdict == (previous.evaluation.verdict if previous else None):
            # a mismatch without a change of verdict (a clean signal deep in a predicted lobe):
            # the node's outputs warn on verdict changes only, so warn here
            self._warn(st.evaluation)
        node = self.node
        f = None if det is None else det.chatter_frequency_hz
        node._last_extras = list(node._last_extras) + [
            ("model_verdict", st.model.verdict),
            ("model_mismatch", "true" if st.model_mismatch else "false"),
            ("mismatch", st.mismatch or "none"),
            ("measured_chatter_frequency_hz", O.format_value(f if det is not None and det.chatter else None)),
            ("chatter_indicator_db", O.format_value(None if det is None else det.indicator_db))]
        return st.evaluation

    def _warn(self, ev: Evaluation) -> None:
        node = self.node
        try:
            out = O.Output(node.outputs.names["warning"], O.STRING, O.string(ev.message))
            node.output_publishers.publish(out)
            node._record(*out, ev.stamp_ns)
            node.warning_count += 1
            node._log.warning(ev.message)
            node.recorders.log_warning(ev.message, ev.stamp_ns, WARN)
        except Exception as exc:
            node._callback_failed("vibration warning", exc)

    def depth_at(self, source_s: float) -> float | None:
        """The depth (m) of the newest depth input published at or before ``source_s``
        (s, the chunks' and inputs' source clock), from the node's input history
        (:class:`.monitor.inputs.InputState`, topic units); None when none that old is
        kept or the depth publisher gives no source time."""
        then = self.node.inputs.history[DEPTH].at(source_s)
        return None if then is None else then[1] * self.node._depth_factor

    # ------------------------------------------------------------------ chunks
    def _on_chunk(self, msg, info) -> None:
        """The subscription callback: record the chunk and hand it to the analysis thread.
        (Two parameters, neither with a default: rclpy passes the message info -- the DDS
        source timestamp and publication sequence number -- only to a callback that cannot
        be called with the message alone.)"""
        node = self.node
        if not node.active:
            return
        try:
            stamp = node._stamp_ns()
            data = np.array(msg.data, dtype=float) if len(msg.data) else np.zeros(0)
            odd = layout_problem(msg.layout, data.size)
            if odd is not None:
                # not one channel of consecutive samples: never analysed as if it were (two
                # interleaved channels would read as a line at half the sample rate); a hole
                # in the signal, like a NaN, and said so
                self.bad_layout_chunks += 1
                self.layout_problem = odd
                self._last_layout_mono = time.monotonic()
                node._log.warning(f"vibration: {odd}; the chunk is not analysed (a gap)",
                                  throttle_duration_sec=5.0)
            self.chunks += 1
            self.samples += data.size
            self.last_chunk_mono = time.monotonic()
            node._record(self.topic, self.type_name, {
                "layout": {"dim": [{"label": d.label, "size": d.size, "stride": d.stride}
                                   for d in msg.layout.dim],
                           "data_offset": msg.layout.data_offset},
                "data": np.frombuffer(msg.data, dtype=self.dtype) if len(msg.data) else data},
                stamp)
            src = source_time_s(info)
            self._feed_speed()
            arrived = time.monotonic()
            self._waiting.append(arrived)
            if odd is not None:
                data = np.full(data.size or 1, np.nan)
            self._queue.put(("chunk", arrived, data, src if src is not None else time.time(),
                             stamp, self._lost_before(info)))
        except Exception as exc:
            node._callback_failed("vibration", exc)

    def _lost_before(self, info) -> int:
        """Chunks lost just before this one, from the gap in the DDS publication sequence
        numbers (one publisher on the topic: several interleave theirs, and a restarted
        publisher starts again at 1; both give 0)."""
        number = info.get("publication_sequence_number") if isinstance(info, dict) else None
        if not number or number < 0:
            return 0
        last, self._last_sequence = self._last_sequence, number
        lost = sequence_gap(last, number)
        return lost if lost and self.sub.get_publisher_count() == 1 else 0

    # ------------------------------------------------------------------ analysis thread
    def _work(self) -> None:
        """The analysis, off the executor: a chunk's spectra take a few ms, and inputs
        queued behind a callback that long would be skipped by the node's keep-latest rule."""
        while True:
            try:    # (a late chunk held by the detector's clock waits for the next one)
                item = self._queue.get(timeout=HELD_FLUSH_S / 2 if self.detector.clock.held else None)
            except queue.Empty:
                item = ("idle",)
            if item is None:
                return
            try:
                if item[0] == "speed":
                    self._set_speed(item[1], item[2])
                elif item[0] == "chunk":
                    self._taken_mono = time.monotonic()
                    self._last_stamp = item[4]
                    try:
                        if not self._skip(item[1]):
                            self._analyse(*item[2:])
                    finally:
                        self._waiting.popleft()
                if self.detector.clock.held and time.monotonic() - self._taken_mono > HELD_FLUSH_S:
                    # no chunk came after it (the stream stopped or paused): nothing showed
                    # a loss, so it is analysed as it is (a bag's last chunk, late, would
                    # otherwise never be, nor the clearing it holds)
                    self._analyse(None, None, self._last_stamp, flush=True)
            except Exception as exc:        # reported on the executor
                self._notes.append(("error", exc))
                self._trigger()

    def _skip(self, received_mono: float) -> bool:
        """(analysis thread) Skip a chunk that has waited more than
        ``vibration_max_backlog_s`` since it arrived: an analysis that cannot keep up (each
        chunk analysed in more time than it lasts) would otherwise decide later and later
        -- seconds late within a minute of cutting.  The skipped chunks are a gap before the
        next chunk analysed (the analysis restarts on recent signal) and are counted."""
        if time.monotonic() - received_mono <= self.max_backlog_s:
            return False
        self.processed += 1
        self.skipped += 1
        self._skipping += 1
        return True

    def _trigger(self) -> None:
        try:
            self._guard.trigger()
        except Exception:
            pass

    def _analyse(self, data, stamp_s: float | None, stamp: int, lost_before: int = 0,
                 flush: bool = False) -> None:
        """(analysis thread) Chunk ``data`` to the detector (``flush``: instead, the late
        chunks its clock holds) and what it found to the executor as a note."""
        noted = [self.detector.state]       # the state the executor last heard of
        early: list = []

        def source_times(events) -> dict[float, float]:
            # a decision at signal time t_s lies (chunk end - t_s) before the stamp of the
            # chunk analysed (a late chunk held by the clock is analysed after the next came)
            # (handed to the executor with the note: no state shared between the threads)
            end, end_stamp = self.detector.signal_end_s, self.detector.end_stamp_s
            return {e.t_s: end_stamp - (end - e.t_s) for e in events}

        def on_event():
            # a decision inside the chunk: to the executor now, not after the chunk's
            # later analyses (up to ~20 ms more for a 1024-sample chunk at high speed)
            new = self.detector.events[self._events_seen:]
            self._events_seen = len(self.detector.events)
            early.extend(new)
            noted[0] = self.detector.state
            self._notes.append(("chunk", stamp, True, new, None, self._gaps_seen,
                                source_times(new), 0))
            self._trigger()
        if flush:
            skipped = 0
            st = self.detector.flush(on_event=on_event)
        else:
            skipped, self._skipping = self._skipping, 0
            st = self.detector.add_chunk(data, stamp_s=stamp_s, on_event=on_event,
                                         lost_before=lost_before + skipped)
            self.processed += 1
        before = noted[0]
        verdict_changed = st.chatter != before.chatter
        changed = verdict_changed or (st.status == WAITING) != (before.status == WAITING)
        new_events = self.detector.events[self._events_seen:]
        self._events_seen = len(self.detector.events)
        gaps = self.detector.clock.gaps
        gap = None
        if gaps > self._gaps_seen:
            gap = self.detector.gap_log[-1]
            self._last_gap_mono = time.monotonic()
            if skipped:
                self._last_skip_mono = self._last_gap_mono
            changed = True
        elif gaps < self._gaps_seen:             # it was only late: nothing lost
            self._last_gap_mono = None
            changed = True
        self._gaps_seen = gaps
        if self.rerun is not None:
            self.rerun.log(st, self.detector.spectrum, stamp)
            if gap is not None:
                self.rerun.log_event(f"gap of {gap.missing_s * 1e3:.0f} ms", stamp)
            for e in early + new_events:
                self.rerun.log_event(_event_text(e), stamp, "ERROR" if e.kind == "onset" else "INFO")
        first = self._first
        self._first = False
        if changed or new_events or first:
            self._notes.append(("chunk", stamp, verdict_changed or first or bool(new_events),
                                new_events, gap, gaps, source_times(new_events), skipped))
            self._trigger()

    def _on_notes(self) -> None:
        """On the executor: what the analysis thread found (re-evaluation, observed points,
        the vibration status, logs)."""
        node = self.node
        while self._notes:
            note = self._notes.popleft()
            try:
                if note[0] == "error":
                    node._callback_failed("vibration analysis", note[1])
                    continue
                if note[0] == "correction":
                    self._install_correction(*note[1])
                    continue
                _, stamp, reevaluate, new_events, gap, gaps, decided, skipped = note
                if not node.active:
                    continue
                if gap is not None and skipped:
                    node._log.warning(f"vibration: the analysis cannot keep up with the signal: "
                                      f"{skipped} chunk(s) skipped (~{gap.missing_s * 1e3:.0f} ms) "
                                      f"to stay within vibration_max_backlog_s "
                                      f"{self.max_backlog_s:g} s; the analysis restarts (skipped "
                                      f"so far: {self.skipped})", throttle_duration_sec=2.0)
                elif gap is not None and gap.lost_chunks:
                    node._log.warning(f"vibration: {gap.lost_chunks} chunk(s) lost before this "
                                      f"one (DDS publication sequence), ~{gap.missing_samples} "
                                      f"samples; the analysis restarts (gaps so far: {gaps})",
                                      throttle_duration_sec=2.0)
                elif gap is not None:
                    node._log.warning(f"vibration: a chunk {gap.missing_s * 1e3:.0f} ms late "
                                      f"(~{gap.missing_samples} samples missing or delayed); the "
                                      f"analysis restarts (gaps so far: {gaps})",
                                      throttle_duration_sec=2.0)
                # only a chatter decision changes the fused verdict: re-evaluate then
                if reevaluate and node.inputs.complete:
                    node._emit(node._evaluate_now(None, stamp))
                for e in new_events:
                    if e.kind == "onset":
                        self._observed_point(stamp, e, decided.get(e.t_s))
                self._publish_status(stamp, force=True)
            except Exception as exc:
                node._callback_failed("vibration", exc)

    def _observed_point(self, stamp: int, e, decided_s: float | None = None) -> None:
        """Publish, record and save the observed boundary point of onset ``e``, decided at
        source time ``decided_s`` (s; None: unknown)."""
        node = self.node
        model = self.last_fused.model if self.last_fused is not None else None
        speed = e.spindle_speed_rad_s
        # the depth when the chatter was decided, not the executor's latest: in a depth ramp
        # the next input may arrive between the decision and the executor hearing of it (the
        # demo's bag ramps by 0.0094 mm per input at 10 Hz, 25 % of the map's limit).  The
        # model's depth when no input that old is kept
        depth = None if decided_s is None else self.depth_at(decided_s)
        if depth is None:
            depth = None if model is None else model.depth_of_cut_m
        point = ObservedPoint(stamp_ns=time.time_ns(), spindle_speed_rad_s=speed,
                              depth_of_cut_m=depth, chatter_frequency_hz=e.chatter_frequency_hz,
                              indicator_db=e.indicator_db,
                              model_verdict="none" if model is None else model.verdict,
                              map_limit_depth_m=None if model is None else model.limit_depth_m,
                              model_mismatch=bool(self.last_fused and self.last_fused.model_mismatch))
        self.observed += 1
        values = [float(speed), math.nan if depth is None else float(depth),
                  float(e.chatter_frequency_hz or math.nan), float(e.indicator_db or math.nan)]
        msg = Float64MultiArray(data=values)
        msg.layout.dim = [MultiArrayDimension(label="speed_rad_s,depth_m,frequency_hz,indicator_db",
                                              size=4, stride=4)]
        self.pub_observed.publish(msg)
        node._record(self.observed_topic, FLOAT64_MULTI_ARRAY, {
            "layout": {"dim": [{"label": msg.layout.dim[0].label, "size": 4, "stride": 4}],
                       "data_offset": 0}, "data": values}, stamp)
        if self.observed_path is not None:
            try:
                append_point(self.observed_path, point)
                self.observed_error = None
            except OSError as exc:
                self.observed_error = f"cannot append to {self.observed_path}: {exc.strerror}"
                node._log.error(f"vibration: observed boundary point not saved: {self.observed_error}")
        self._draw_observed(self.node.active_tool, speed, depth, e.chatter_frequency_hz, stamp)
        self._observe(speed, depth, stamp)

    # ------------------------------------------------------------------ status
    def status(self) -> tuple[int, str, list[tuple[str, str]]]:
        """(level, message, key-values) of the vibration status."""
        det = self.detector.state
        s = self.settings
        now = time.monotonic()
        fmt = O.format_value
        speed = self.detector.latest_speed()
        pred = self.detector.frequencies.at(speed) if speed else np.zeros(0)
        need_s = s.needed_s(speed) if speed else None
        fused = self.last_fused
        if self._signal_stale(now):
            level = WARN
            msg = (f"vibration: no signal on {self.topic} for "
                   f"{'ever' if self.last_chunk_mono is None else f'{now - self.last_chunk_mono:.1f} s'}"
                   f"; chatter is judged from the model alone")
            wrong = getattr(self.node, "_type_problems", {}).get("vibration")
            if wrong:                  # (DDS never matches a publisher of another type)
                msg += f"; {wrong}"
            state = "stale"
        elif det.speed_slip_factor is not None:
            level = ERROR
            msg = (f"vibration: no decision: {det.reason} (check speed_unit; the stability "
                   f"status is invalid_input meanwhile)")
            state = "speed_unit_suspect"
        elif det.signal_flat:
            level = WARN
            msg = f"vibration: no decision: {det.reason}; chatter is judged from the model alone"
            state = "flat"
        elif det.chatter:
            level = ERROR
            if det.kind == PERIOD_DOUBLING and det.flip_rise_db is not None:
                ind = (f"period doubling on a spindle harmonic, {det.flip_rise_db:.1f} dB over the "
                       f"stable cut's level (threshold {s.flip_rise_db:g} dB)")
            elif det.indicator_db is None:
                ind = f"held: {det.reason}"
            else:
                ind = f"indicator {det.indicator_db:.1f} dB (threshold {s.threshold_db:g} dB)"
            msg = f"vibration: CHATTER at {det.chatter_frequency_hz or 0:.0f} Hz, {ind}"
            state = CHATTER
        elif det.status == WAITING:
            level = OK
            msg = f"vibration: no decision yet: {det.reason}"
            state = WAITING
        else:
            level = OK
            msg = (f"vibration: clean, indicator {det.indicator_db:.1f} dB (threshold "
                   f"{s.threshold_db:g} dB)")
            state = det.status
        if self._last_gap_mono is not None and now - self._last_gap_mono < GAP_WARN_S:
            level = max(level, WARN)
            msg += f"; {self._gaps_seen} gap(s) in the signal, the last {now - self._last_gap_mono:.0f} s ago"
        if self._last_skip_mono is not None and now - self._last_skip_mono < GAP_WARN_S:
            level = max(level, WARN)
            msg += (f"; the analysis cannot keep up: {self.skipped} chunk(s) skipped so far, "
                    f"the last {now - self._last_skip_mono:.0f} s ago")
        if fused is not None and fused.model_mismatch:
            msg += f"; model mismatch ({fused.mismatch})"
        if self.observed_error:
            level = max(level, WARN)
            msg += f"; {self.observed_error}"
        if self._last_layout_mono is not None and now - self._last_layout_mono < GAP_WARN_S:
            level = max(level, WARN)
            msg += f"; {self.bad_layout_chunks} chunk(s) not analysed: {self.layout_problem}"
        gap = self.detector.gap_log[-1] if self.detector.gap_log else None
        values = [
            ("state", state), ("chatter", fmt(bool(det.chatter))),
            ("indicator_db", fmt(det.indicator_db)), ("threshold_db", fmt(s.threshold_db)),
            ("release_db", fmt(s.release_db)),
            ("chatter_frequency_hz", fmt(det.chatter_frequency_hz)),
            ("heard", det.kind),
            ("half_tooth_rise_db", fmt(det.flip_rise_db)),
            ("predicted_chatter_frequencies_hz", " ".join(f"{p:.0f}" for p in pred) or "none"),
            ("tooth_passing_frequency_hz", fmt(None if not speed else s.teeth * speed / (2 * math.pi))),
            ("spindle_speed_rad_s", fmt(speed)),
            ("speed_slip_factor", fmt(det.speed_slip_factor)),
            ("needed_s", fmt(need_s)),
            ("sample_rate_hz", fmt(s.sample_rate_hz)),
            ("chunks", str(self.chunks)), ("samples", str(self.samples)),
            ("gaps", str(self.detector.clock.gaps)),
            ("late_chunks", str(self.detector.clock.late)),
            ("held_chunks", str(self.detector.clock.held)),
            ("missing_s", fmt(self.detector.clock.missing_s)),
            ("skipped_chunks", str(self.skipped)),
            ("bad_layout_chunks", str(self.bad_layout_chunks)),
            ("analysis_behind_s", fmt(self.analysis_behind_s(now))),
            ("last_gap_s", fmt(None if gap is None else gap.missing_s)),
            ("model_verdict", "none" if fused is None else fused.model.verdict),
            ("model_mismatch", "true" if fused is not None and fused.model_mismatch else "false"),
            ("mismatch", "none" if fused is None or fused.mismatch is None else fused.mismatch),
            ("observed_points", str(self.observed)),
            ("observed_points_file", str(self.observed_path) if self.observed_path else "none"),
            ("map_correction", self.correction_text),
        ]
        if self.detector.clock.rate_warning:
            level = max(level, WARN)
            msg += "; " + self.detector.clock.rate_warning
        return level, msg, values

    def analysis_behind_s(self, now: float) -> float:
        """How long (s) the oldest chunk not yet analysed has waited (0: none waits): so a
        status published while the analysis is stuck says so, not how long the chunk
        taken before it had waited."""
        try:
            return max(0.0, now - self._waiting[0])
        except IndexError:
            return 0.0

    def _publish_status(self, stamp: int, force: bool = False) -> None:
        node = self.node
        level, msg, values = self.status()
        sig = (level, values[0][1], dict(values)["mismatch"])
        period = node.settings["diagnostics_period_s"] * 1e9
        steady = time.monotonic_ns()
        if not force and sig == self._status_sig and steady - self._last_status_ns < period:
            return
        self._status_sig = sig
        self._last_status_ns = steady
        out = O.Output(node.outputs.names["diagnostics"], O.DIAGNOSTIC_ARRAY, O.status_array(
            level=level, name=self.status_name, message=msg, hardware_id=node._hardware_id,
            values=values, stamp_ns=stamp))
        node.output_publishers.publish(out)
        node._record(*out, stamp)

    def heartbeat(self) -> None:
        """Publish the status if its period elapsed (the signal may have stopped)."""
        if not self.node.active:
            return
        try:
            self._publish_status(self.node._stamp_ns())
        except Exception as exc:
            self.node._callback_failed("vibration status", exc)

    def destroy(self) -> None:
        self._queue.put(None)
        self._worker.join(2.0)
        for kill, handle in ((self.node.destroy_timer, self.timer),
                             (self.node.destroy_publisher, self.pub_observed),
                             (self.node.destroy_guard_condition, self._guard)):
            try:
                kill(handle)
            except Exception:
                pass


__all__ = ["VibrationInput", "VIBRATION_QOS", "TOPIC", "OBSERVED_TOPIC", "EXTRA_KEYS",
           "settings_of", "TYPES"]
