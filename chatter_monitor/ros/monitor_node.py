"""The ``chatter_monitor`` node: an rclpy adapter over :class:`~chatter_monitor.monitor.evaluator.Evaluator`.

Two node classes share everything here (:class:`MonitorCore`):
:class:`MonitorNode` (a plain node: configured and active from construction)
and :class:`~chatter_monitor.ros.lifecycle_node.ManagedMonitorNode` (a
managed node: configure loads the maps, activate starts evaluating and
publishing, deactivate stops publishing and keeps recording files open,
cleanup and shutdown finalise them).

Topics (relative names, remappable with ``--ros-args -r``; types and QoS in
:data:`chatter_monitor.monitor.outputs.TOPICS`)
----------------------------------------------------------------------------
in   ``spindle_speed``    ``speed_message_type``: std_msgs/Float64 | Float32 | Int32
                          (``speed_unit``) or sensor_msgs/JointState (velocity of
                          ``speed_joint_name``, rad/s) -- :mod:`.input_types`
in   ``depth_of_cut``     std_msgs/Float64, ``depth_unit``
in   ``operating_point``  geometry_msgs/Vector3Stamped: x = speed (``speed_unit``),
                          y = depth (``depth_unit``), sampled together (optional)
in   ``spindle_speed_override``  std_msgs/Float64, fraction (1.0 = 100 %) that scales
                          the commanded speed (optional; 1.0 until received)
in   ``tool_number``      std_msgs/Int32 (MTConnect ToolNumber): selects the tool's map
                          (only with ``tools_file``)
out  ``/diagnostics``     diagnostic_msgs/DiagnosticArray, as diagnostic_updater does:
                          every ``diagnostics_period_s`` (1 s) and at once on every
                          change of level or verdict.  Statuses
                          ``<node>: cutting stability`` and ``<node>: recording``,
                          ``<node>`` the fully qualified node name without its leading
                          '/' (:mod:`.naming`); ``hardware_id`` default: the same name.
out  ``~/status``         the stability status of EVERY evaluation (per-input data)
out  ``~/warning``        std_msgs/String on every change of verdict into WARN or ERROR
out  ``~/stability_margin``  std_msgs/Float64 per evaluation
out  ``~/recommended_spindle_speed``  std_msgs/Float64 (rad/s) on change, transient-local
srv  ``~/query_operating_point``, ``~/reload_map``  (:mod:`.services`)

Every stability status carries, after the evaluation's keys: ``active_tool``
(tool number or ``none``; with ``tools_file``), ``speed_override`` (once one was
received), ``input`` (``separate`` or ``operating_point``),
``other_input_age_s`` -- for the two plain topics, how far apart the two
inputs were published (their publishers' source timestamps; by reception
when a publisher gives none or the two clocks disagree by more than
``stale_timeout_s``), 0 for the combined input -- and ``paired`` (``true``
when that age is within ``pairing_window_s``).  A transition published on the
two plain topics is first evaluated with the new value of one and the held
value of the other; ``paired: false`` says so, and ``operating_point``
avoids it.  An input taken late -- the executor takes the topics in turn, so
a backlog on one topic arrives beside the other's fresh inputs -- is
evaluated with the other input as it was published then
(:meth:`.monitor.inputs.InputState.pairing`), not with one published later;
and before a fresh input is handed on, the other topic's reader is emptied of
what the middleware received before it (:mod:`.monitor.merge`: the two topics
merged in their reception order), so a fresh input beside a backlog is
evaluated after that backlog, with the other input as it was when it was
published.

Time.  Stamps (statuses, recordings) come from the node's ROS clock, so with
``use_sim_time:=true`` they follow ``/clock`` (``replay --clock``).  Input
ages and the diagnostics period are measured on the ROS clock under sim time
and on the steady clock otherwise; the timers run on the steady clock, so a
node on sim time without a clock reports STALE ("no /clock") instead of
falling silent, and so does one whose clock stopped for ``stale_timeout_s``.

Unit conversion happens here, on receipt, and nowhere else; everything
downstream (evaluator, diagnostics, recordings) is SI.  The MCAP records the
inputs as received and every output as published; the recorded
``offered_qos_profiles`` of an input are those its publishers offer, as the
ROS graph reports them (``get_publishers_info_by_topic``) at its first message.

QoS (chosen on purpose)
-----------------------
Inputs: RELIABLE (parameter ``input_reliability``), VOLATILE, KEEP_LAST 1000.
    Reliable, because these are safety-relevant samples and a best-effort
    reader loses the samples that race discovery; it matches default-QoS
    publishers, ``ros2 bag play`` and our replay.  A reliable reader does not
    match a best-effort (SensorDataQoS) publisher: the incompatible-QoS event
    names ``input_reliability:=best_effort`` in the STALE message.  The queue
    holds one second of a 1 kHz stream while Python is held up.  A publisher
    of another message type on an input topic never matches either; the node
    looks it up in the graph and names it (node and type) on the STALE status.
    ``tool_number`` and ``spindle_speed_override`` are reliable, volatile, depth 10
    (compatible with volatile and transient-local publishers).
``/diagnostics``: RELIABLE, VOLATILE, KEEP_LAST 100 (the aggregator's profile).
``~/status``: RELIABLE, VOLATILE, KEEP_LAST 100 (one status per input at 1 kHz).
``~/warning``: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 10 (a late HMI still gets them).
Margins: RELIABLE, VOLATILE, KEEP_LAST 10.

MCAP chunks are 64 KiB: a chunk is compressed inside the input callback, so
smaller chunks mean shorter stalls.  Threads: every callback runs in the
node's default (mutually exclusive) callback group, so no state needs a lock.
No callback raises: an unexpected exception is logged (throttled), counted on
the recording status and the node goes on.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from typing import Any, Callable

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile

from chatter_monitor.core.errors import ChatterMonitorError
from chatter_monitor.monitor import outputs as O
from chatter_monitor.monitor.evaluation import (ERROR, INVALID_INPUT, STALE, WARN, Evaluation,
                                                stability_margin)
from chatter_monitor.monitor.evaluator import Evaluator
from chatter_monitor.monitor.merge import ReceptionOrder
from chatter_monitor.monitor.overload import KeepLatest
from chatter_monitor.monitor.inputs import DEPTH, SPEED, InputState
from chatter_monitor.monitor.settings import evaluator_options
from chatter_monitor.monitor.mapset import MapSet, load as load_mapset
from chatter_monitor.recording.mcap_log import qos_profile_yaml
from chatter_monitor.ros import input_types as IT
from chatter_monitor.ros import naming
from chatter_monitor.ros import params as P
from chatter_monitor.ros import paths
from chatter_monitor.ros.node_time import DiagnosticsSchedule, NodeTime, received_ns, source_time_s
from chatter_monitor.ros.publish import OutputPublishers, qos_profile
from chatter_monitor.recording.sinks import Recorders

NODE_NAME = "chatter_monitor"
STABILITY_STATUS = O.STATUS_NAME                  # name of a node /chatter_monitor
RECORDING_STATUS = O.RECORDING_STATUS_NAME
HOUSEKEEPING_PERIOD_S = 0.05                      # stale check, diagnostics period, flush (20 Hz)
GRAPH_CHECK_PERIOD_S = 1.0                        # wrong-type publishers on the inputs
MCAP_CHUNK_BYTES = 64 * 1024                      # see the module docstring
EXTRA_KEYS = ("active_tool", "speed_override", "input", "other_input_age_s", "paired")


def extra_keys(tools: bool = False, override: bool = False) -> tuple[str, ...]:
    """The node's keys after the evaluation's: ``active_tool`` with a tool library,
    ``speed_override`` once an override was received, the pairing keys always."""
    return (("active_tool",) if tools else ()) + (("speed_override",) if override else ()) \
        + EXTRA_KEYS[2:]
OPERATING_POINT, TOOL_NUMBER, OVERRIDE = "operating_point", "tool_number", "spindle_speed_override"
_STEADY = Clock(clock_type=ClockType.STEADY_TIME)


def _with_info(callback):
    """A two-argument subscription callback, so that rclpy passes the MessageInfo (the
    middleware's reception time, which keep-latest under overload needs)."""
    return lambda msg, info: callback(msg, info)


def _take(subscription) -> tuple[Any, Any] | None:
    """The next (message, info) in a subscription's reader, or None (never blocks): what the
    executor does before a callback (rclpy.executors.Executor._take_subscription)."""
    try:
        with subscription.handle:
            return subscription.handle.take_message(subscription.msg_type, subscription.raw)
    except InvalidHandle:                 # destroyed (clean-up, shutdown)
        return None


def input_qos(reliability: str = "reliable") -> QoSProfile:
    """QoS of the two input subscriptions (see the module docstring)."""
    return qos_profile(O.INPUT_QOS, reliability)


# the profiles of monitor.outputs.TOPICS, as rclpy QoSProfiles
INPUT_QOS = input_qos()
DIAGNOSTICS_QOS = qos_profile(O.BY_ROLE["diagnostics"].qos)
WARNING_QOS = qos_profile(O.BY_ROLE["warning"].qos)
VALUE_QOS = qos_profile(O.BY_ROLE["stability_margin"].qos)
STATE_QOS = qos_profile(O.Qos(depth=10))          # tool_number, spindle_speed_override


def invalid(why: str, stamp_ns: int, threshold: float | None) -> Evaluation:
    """An ``invalid_input`` evaluation for a reason the evaluator does not see
    (unknown tool, unusable override or JointState)."""
    return Evaluation(verdict=INVALID_INPUT, level=ERROR, message=f"invalid input: {why}",
                      spindle_speed_rad_s=None, depth_of_cut_m=None, limit_depth_m=None,
                      depth_margin=None, instability_threshold_rad_s=threshold,
                      threshold_margin=None, recommended_spindle_speed_rad_s=None,
                      stamp_ns=int(stamp_ns))


class MonitorCore:
    """The monitor's behaviour, for a :class:`rclpy.node.Node` or a lifecycle node.

    Call :meth:`_declare` in the constructor, then :meth:`_configure`,
    :meth:`_activate`, :meth:`_deactivate` and :meth:`_cleanup` as the node's
    life goes.  Nothing is published before :meth:`_activate`.
    """

    recorders: Recorders | None = None
    mapset: MapSet | None = None             # the map(s), evaluators, active tool
    vibration = None          # ros/vibration.py (issue 9): None unless vibration_sample_rate_hz > 0
    active = False
    configured = False

    # ================================================================ parameters
    def _declare(self) -> None:
        self._log = self.get_logger()
        self.callback_errors = 0
        self.input_count = 0
        self.warning_count = 0
        self.settings = self._declare_parameters()
        self.add_pre_set_parameters_callback(self._pre_set_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)

    def _declare_parameters(self) -> dict[str, Any]:
        return P.declare_all(self)

    def _pre_set_parameters(self, parameters: list[Parameter]) -> list[Parameter]:
        return P.integers_as_floats(parameters)

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        return P.check_changes(parameters)

    def _post_set_parameters(self, parameters: list[Parameter]) -> None:
        """Apply an accepted change (hysteresis state restarts with new evaluators)."""
        try:
            changed = {p.name: P.validate_value(p.name, p.value)
                       for p in parameters if p.name in P.BY_NAME}
            if not changed:
                return
            self.settings.update(changed)
            if self.configured:
                if {"warn_margin", "threshold_warn_fraction", "hysteresis"} & set(changed):
                    self.mapset.rebuild(self._make_evaluator)
                self._apply_settings()
            self._log.info("parameters changed: " + ", ".join(f"{k}={v!r}" for k, v in changed.items()))
        except Exception as exc:  # pragma: no cover - validated in _on_set_parameters
            self._callback_failed("parameter update", exc)

    def _apply_settings(self) -> None:
        s = self.settings
        self._hardware_id = s["hardware_id"] or naming.default_hardware_id(self._fqn)
        self.outputs.hardware_id = self._hardware_id
        self.inputs.set_timeout(s["stale_timeout_s"])
        self.schedule.set(s["diagnostics_period_s"], s["stale_timeout_s"])
        self.recording_schedule.set(s["diagnostics_period_s"], s["stale_timeout_s"])
        self._pairing_ns = int(s["pairing_window_s"] * 1e9)
        if getattr(self, "_merge", None) is not None:   # two clocks that disagree: as received
            self._merge.max_skew_s = s["stale_timeout_s"]

    def _make_evaluator(self, stability_map) -> Evaluator:
        s = self.settings
        return Evaluator(stability_map, **evaluator_options(s))   # margins, display units, spindle limits

    # ================================================================ maps
    def load_maps(self, progress=None, *, compute: bool = True) -> tuple[dict, Any]:
        """The maps the current parameters name (:func:`chatter_monitor.monitor.mapset.load`,
        relative paths resolved against ``base_dir``)."""
        s = self.settings
        base = paths.base_directory(s["base_dir"])
        found = load_mapset(paths.resolve(s["stability_map"], base),
                            paths.resolve(s["cutter_config"], base),
                            paths.resolve(s["tools_file"], base), compute=compute,
                            progress=progress or self._log_progress, log=self._log.info)
        if found[1] is None:
            self._log.info(f"stability map {paths.resolve(s['stability_map'], base) or '(not cached)'}"
                           f", cutter configuration {paths.resolve(s['cutter_config'], base) or '(none)'}"
                           f" (relative paths from {base})")
        return found

    def _install_maps(self, maps: dict, library) -> None:
        """Make these maps the node's (evaluators built now: a tool change is a lookup)."""
        previous = self.mapset.active_tool if self.mapset is not None else None
        self.mapset = MapSet(maps, library, self._make_evaluator, previous)
        for line in self.mapset.describe():
            self._log.info(line)

    # the active map and its evaluator (views of self.mapset)
    evaluator = property(lambda self: self.mapset.evaluator)
    stability_map = property(lambda self: self.mapset.stability_map)
    active_tool = property(lambda self: self.mapset.active_tool)
    _maps = property(lambda self: self.mapset.maps)
    _library = property(lambda self: self.mapset.library)
    _evaluators = property(lambda self: self.mapset.evaluators)
    _tool_error = property(lambda self: self.mapset.tool_error)

    def switch_tool(self, number: int) -> None:
        """Make ``number`` the active tool (unknown: invalid_input until a known one comes)."""
        self.mapset.switch(number)

    # ================================================================ configure
    def _configure(self, progress=None) -> None:
        """Load the maps, create subscriptions, publishers, services, timers and recorders.
        Nothing is published yet."""
        self._fqn = self.get_fully_qualified_name()
        self.time = NodeTime(self)
        maps, library = self.load_maps(progress)
        self.mapset = None
        self._install_maps(maps, library)
        s = self.settings
        self._speed_type = IT.SPEED_TYPES[s["speed_message_type"]]
        self._speed_value = IT.speed_extractor(self._speed_type, s["speed_joint_name"])
        self._speed_factor = 1.0 if self._speed_type.si else P.SPEED_UNITS[s["speed_unit"]]
        self._op_speed_factor = P.SPEED_UNITS[s["speed_unit"]]
        self._depth_factor = P.DEPTH_UNITS[s["depth_unit"]]
        self.inputs = InputState(s["stale_timeout_s"])
        self.evaluated_speed_source_s: float | None = None
        self._override = 1.0
        self._override_seen = False                  # speed_override on the status once received
        self._override_error: str | None = None
        self._input_error: str | None = None
        self._source = "separate"
        self._problems: dict[str, str] = {}          # per input: incompatible QoS
        self._type_problems: dict[str, str] = {}     # per input: publishers of another type
        self._offered_recorded: set[str] = set()
        self._last_extras: list[tuple[str, str]] = []
        self._extras_key = None
        self._extras_head: list[tuple[str, str]] = []
        self.schedule = DiagnosticsSchedule(self.time, s["diagnostics_period_s"],
                                            s["stale_timeout_s"])
        # the recording status's own period: the stability status goes out with every
        # evaluation while inputs flow, so the heartbeat that also sends this one never came
        # (an aggregator's 5 s timeout called the recorder STALE, a full disk said it twice)
        self.recording_schedule = DiagnosticsSchedule(self.time, s["diagnostics_period_s"],
                                                      s["stale_timeout_s"])
        self._recording_signature: tuple | None = None
        self._next_graph_check_ns = 0

        # ---- publishers and subscriptions (names, types, QoS: monitor.outputs.TOPICS)
        self.output_publishers = OutputPublishers(self)
        qos_in = input_qos(s["input_reliability"])
        self.keep_latest = KeepLatest()       # overload: evaluate the newest, count the skipped
        self._pending_trigger: str | None = None  # the topic of the newest skipped input
        self.name_conflict: str | None = None  # another node of our name in the graph
        self._single_publisher: dict[str, bool] = {}   # per input: one publisher (graph check)
        self._subs = []
        # the inputs' resolved names (remaps applied); their subscriptions are created last,
        # once everything an input needs exists (recorders, services, timer): a publisher
        # that sees them matched may publish at once
        resolve = self.resolve_topic_name
        self._input_topics = {SPEED: (resolve("spindle_speed"), self._speed_type.type_name),
                              DEPTH: (resolve("depth_of_cut"), O.FLOAT64),
                              OPERATING_POINT: (resolve(OPERATING_POINT), IT.OPERATING_POINT_TYPE),
                              OVERRIDE: (resolve(OVERRIDE), IT.OVERRIDE_TYPE)}
        if library is not None:
            self._input_topics[TOOL_NUMBER] = (resolve(TOOL_NUMBER), IT.TOOL_NUMBER_TYPE)
        self.outputs = O.Outputs(
            "", names={**self.output_publishers.names, SPEED: self._input_topics[SPEED][0],
                       DEPTH: self._input_topics[DEPTH][0]},
            stability_name=naming.status_name(self._fqn, naming.STABILITY_TASK),
            recording_name=naming.status_name(self._fqn, naming.RECORDING_TASK),
            units=evaluator_options(self.settings)["units"])   # unit-named keys: spindle_speed_rpm ...
        self._diag_topic = self.outputs.names["diagnostics"]
        self._status_topic = self.outputs.names["status"]
        self._apply_settings()

        # ---- recorders (never fatal after start-up: failures are reported on /diagnostics)
        qos = {topic: qos_profile_yaml(**q.as_dict()) for topic, q in self.outputs.qos_profiles().items()}
        for topic, _ in self._input_topics.values():
            qos.setdefault(topic, qos_profile_yaml(**O.INPUT_QOS.as_dict()))
        self.recorders = Recorders(s, self.stability_map, chunk_size=MCAP_CHUNK_BYTES,
                                   say=self._say, qos_profiles=qos)
        self._record = self.recorders.record
        from chatter_monitor.ros.vibration import VibrationInput      # issue 9
        self.vibration = VibrationInput.create(self)
        if self.vibration is not None:      # (its publishers' types are checked with the others')
            self._input_topics["vibration"] = (self.vibration.topic, self.vibration.type_name)

        from chatter_monitor.ros.services import MonitorServices
        self.monitor_services = MonitorServices(self)
        # the two separate inputs in the order they were received (monitor/merge.py; the
        # housekeeping timer hands on what its budget left)
        self._merge = ReceptionOrder(
            {SPEED: lambda: _take(self._sub_speed), DEPTH: lambda: _take(self._sub_depth)},
            lambda name, msg, info: (self._on_speed if name == SPEED else self._on_depth)(msg, info),
            received_ns, source_time_s, max_skew_s=s["stale_timeout_s"])
        self._housekeeping = self.create_timer(HOUSEKEEPING_PERIOD_S, self._on_housekeeping,
                                               clock=_STEADY)
        self.evaluation = self.evaluator.stale(self._stamp_ns(), detail=self._waiting_text())

        def sub(msg_class, topic, callback, qos, name):
            handle = self.create_subscription(msg_class, topic, callback, qos,
                                              event_callbacks=self._input_events(name))
            self._subs.append(handle)
            return handle
        self._sub_speed = sub(self._speed_type.msg_class, "spindle_speed",
                              lambda msg, info: self._on_input(SPEED, msg, info), qos_in, SPEED)
        self._sub_depth = sub(IT.Float64, "depth_of_cut",
                              lambda msg, info: self._on_input(DEPTH, msg, info), qos_in, DEPTH)
        self._sub_op = sub(IT.Vector3Stamped, OPERATING_POINT, _with_info(self._on_operating_point),
                           qos_in, OPERATING_POINT)
        self._sub_override = sub(IT.Float64, OVERRIDE, self._on_override, STATE_QOS, OVERRIDE)
        self._sub_tool = (sub(IT.Int32, TOOL_NUMBER, self._on_tool, STATE_QOS, TOOL_NUMBER)
                          if library is not None else None)
        self.configured = True
        self._log.info(
            f"monitoring {self._sub_speed.topic_name} [{self._speed_type.type_name}, "
            f"{'rad/s' if self._speed_type.si else s['speed_unit']}] and "
            f"{self._sub_depth.topic_name} [{s['depth_unit']}] (or {self._sub_op.topic_name}); "
            f"/diagnostics every {s['diagnostics_period_s']:g} s and on change; stale after "
            f"{s['stale_timeout_s']:g} s" + (f"; tools {', '.join(map(str, sorted(maps)))}, "
                                            f"active {self.active_tool}" if library else ""))

    def _activate(self) -> None:
        self.active = True
        self.evaluation = self._evaluate_now(None)
        self._emit(self.evaluation, force_diagnostics=True)
        self._publish_recording_status()

    def _deactivate(self) -> None:
        self.active = False
        if getattr(self, "_merge", None) is not None:
            # received while active, never evaluated now: counted with the skipped inputs
            self.keep_latest.skipped += self._merge.clear()

    def _cleanup(self) -> None:
        """Finalise the recordings and remove every entity created by :meth:`_configure`."""
        self.active = False
        self.close()
        if not self.configured:
            return
        self.configured = False
        for handle in getattr(self, "_subs", []):
            self.destroy_subscription(handle)
        self._subs = []
        if getattr(self, "_housekeeping", None) is not None:
            self.destroy_timer(self._housekeeping)
            self._housekeeping = None
        if getattr(self, "monitor_services", None) is not None:
            self.monitor_services.destroy()
            self.monitor_services = None
        if self.vibration is not None:        # issue 9 (its subscription is in _subs)
            self.vibration.destroy()
            self.vibration = None
        if getattr(self, "output_publishers", None) is not None:
            for pub in self.output_publishers.by_role.values():
                self.destroy_publisher(pub)
            self.output_publishers = None

    # ================================================================ shutdown
    def _say(self, text: str, level: str = "info") -> None:
        """Log, also after the context is shut down (then rosout is gone: stderr only)."""
        if not self.context.ok():
            print(f"[{level.upper()}] [{self.get_name()}]: {text}", file=sys.stderr, flush=True)
        elif level == "error":
            self._log.error(text)
        elif level == "warning":
            self._log.warning(text)
        else:
            self._log.info(text)

    def close(self, quiet: bool = False) -> None:
        """Finalise the recordings (idempotent; MCAP footer and metadata.yaml)."""
        if self.recorders is not None and not getattr(self, "_closed", False):
            self._closed = True
            if not quiet:
                self._say(f"stopping: {self.input_count} inputs received, {self.warning_count} "
                          f"warnings published, {self.callback_errors} callback errors")
        if self.recorders is not None:
            self.recorders.close()

    # ================================================================ time (ros/node_time.py)
    def _stamp_ns(self) -> int:
        """ROS time (sim time under use_sim_time): stamps of statuses and recordings."""
        return self.time.stamp_ns()

    def _sim(self) -> bool:
        return self.time.sim()

    def _age_now_ns(self) -> int:
        return self.time.age_now_ns()

    def _clock_problem(self) -> str | None:
        return self.time.problem(self.settings["stale_timeout_s"])

    # ================================================================ callbacks
    def _input_events(self, name: str) -> SubscriptionEventCallbacks:
        def incompatible(event) -> None:
            try:
                policy = str(getattr(event.last_policy_kind, "name", event.last_policy_kind))
                policy = policy.replace("RMW_QOS_POLICY_", "").lower()
                ours = self.settings["input_reliability"]
                hint = ("set input_reliability:=best_effort" if policy == "reliability"
                        and ours == "reliable" else "check the publisher's QoS")
                text = (f"a publisher on {name} offers QoS incompatible with ours "
                        f"({policy}; input_reliability {ours}): {hint}")
                if self._problems.get(name) != text:
                    self._problems[name] = text
                    self._log.warning(text)
            except Exception as exc:
                self._callback_failed(f"{name} QoS event", exc)
        # only this handler: wrong types are the graph check's (ros/publish.py docstring)
        return SubscriptionEventCallbacks(incompatible_qos=incompatible, use_default_callbacks=False)

    def _received(self, name: str, msg, type_name: str, record_value: dict | None = None) -> int:
        """Book-keeping of one input message: count, offered QoS, recording. Its stamp."""
        stamp = self._stamp_ns()
        self.input_count += 1
        topic = self._input_topics[name][0]
        if topic not in self._offered_recorded:
            self._offered_recorded.add(topic)
            offered = IT.offered_qos_yaml(self, topic, type_name)
            if offered:
                self.recorders.set_offered_qos(topic, offered)
        self._record(topic, type_name, msg if record_value is None else record_value, stamp)
        return stamp

    def _evaluate_latest(self, trigger: str, stamp: int, info) -> None:
        """Evaluate this input now, or -- when it was queued behind the last evaluation
        (overload) -- skip it, counted, and leave the newest to the housekeeping timer
        (monitor/overload.py: never a stale backlog)."""
        received = info.get("received_timestamp") if isinstance(info, dict) else None
        if isinstance(info, dict):       # inputs lost before they reached us (sequence gaps)
            self.keep_latest.sequence(trigger, info.get("publication_sequence_number"),
                                      self._single_publisher.get(trigger, True))
        if self.keep_latest.on_input(received or None, time.time_ns()):
            self._emit(self._evaluate_now(trigger, stamp))
            self.keep_latest.evaluated(time.time_ns())
        else:
            self._pending_trigger = trigger      # the housekeeping timer evaluates it, paired

    def _on_input(self, name: str, msg, info) -> None:
        """The two separate inputs' subscription callback: into the merge, which hands them
        on (to :meth:`_on_speed`, :meth:`_on_depth`) in the order they were received."""
        try:
            self._merge.arrived(name, msg, info)
        except Exception as exc:                      # a take that failed
            self._callback_failed(name, exc)

    def _on_speed(self, msg, info=None) -> None:
        if not self.active:
            return
        try:
            raw = msg.data if self._speed_type.key == "float64" else None
            stamp = self._received(SPEED, msg, self._speed_type.type_name,
                                   {"data": raw} if raw is not None else None)
            try:
                value = self._speed_value(msg)
                self._input_error = None
            except IT.InputError as exc:
                value, self._input_error = float("nan"), str(exc)
            self.inputs.update(SPEED, value, self._age_now_ns(), source_time_s(info))
            self._source = "separate"
            self._evaluate_latest(SPEED, stamp, info)
        except Exception as exc:
            self._callback_failed("spindle_speed", exc)

    def _on_depth(self, msg, info=None) -> None:
        if not self.active:
            return
        try:
            stamp = self._received(DEPTH, msg, O.FLOAT64, {"data": msg.data})
            self.inputs.update(DEPTH, msg.data, self._age_now_ns(), source_time_s(info))
            self._source = "separate"
            self._evaluate_latest(DEPTH, stamp, info)
        except Exception as exc:
            self._callback_failed("depth_of_cut", exc)

    def _on_operating_point(self, msg, info=None) -> None:
        if not self.active:
            return
        try:
            stamp = self._received(OPERATING_POINT, msg, IT.OPERATING_POINT_TYPE)
            now = self._age_now_ns()
            # x in speed_unit even when spindle_speed is a JointState (documented)
            speed = msg.vector.x * self._op_speed_factor / self._speed_factor
            src = source_time_s(info)
            self.inputs.update(SPEED, speed, now, src)
            self.inputs.update(DEPTH, msg.vector.y, now, src)
            self._input_error = None
            self._source = "operating_point"
            self._evaluate_latest(OPERATING_POINT, stamp, info)
        except Exception as exc:
            self._callback_failed("operating_point", exc)

    def _on_override(self, msg) -> None:
        if not self.active:
            return
        try:
            stamp = self._received(OVERRIDE, msg, IT.OVERRIDE_TYPE, {"data": msg.data})
            self._override = float(msg.data)
            self._override_seen = True
            self._override_error = IT.override_fraction(self._override)
            if self.inputs.complete:
                self._emit(self._evaluate_now(OVERRIDE, stamp))
        except Exception as exc:
            self._callback_failed("spindle_speed_override", exc)

    def _on_tool(self, msg) -> None:
        """Tool change: a dictionary lookup (evaluators are built at configure)."""
        if not self.active:
            return
        try:
            stamp = self._received(TOOL_NUMBER, msg, IT.TOOL_NUMBER_TYPE)
            self.switch_tool(int(msg.data))
            self._emit(self._evaluate_now(TOOL_NUMBER, stamp))
        except Exception as exc:
            self._callback_failed("tool_number", exc)

    # ================================================================ evaluation
    def _waiting_text(self) -> str:
        return "waiting for spindle_speed and depth_of_cut (or operating_point)"

    def _stale_reason(self, now_age_ns: int) -> str | None:
        clock = self._clock_problem() if self._sim() else None
        problems = ({**self._problems, **self._type_problems}
                    if self._problems or self._type_problems else None)
        why = self.inputs.staleness(now_age_ns, problems)
        if why is None and clock is None and (self._library is None or self.active_tool is not None):
            return None                                     # the 1 kHz path
        problems = problems or {}
        if why is not None and not self.inputs.complete and OPERATING_POINT in problems:
            why += "; " + problems[OPERATING_POINT]
        if why is not None and why.startswith("waiting for spindle_speed and depth_of_cut"):
            why = why.replace("waiting for spindle_speed and depth_of_cut", self._waiting_text(), 1)
        if self._library is not None and self.active_tool is None:
            tool = f"waiting for {TOOL_NUMBER} (the tool library has no default_tool)"
            why = tool if why is None else f"{why}; {tool}"
        if clock is not None:
            why = clock if why is None else f"{clock}; {why}"
        return why

    def _evaluate_now(self, trigger: str | None, stamp_ns: int | None = None) -> Evaluation:
        stamp = self._stamp_ns() if stamp_ns is None else stamp_ns
        now = self._age_now_ns()
        if trigger in (SPEED, DEPTH):
            # a late input (its topic's backlog) with the other input as it was then
            v, apart_s, sources = self.inputs.pairing(trigger, self._pairing_ns / 1e9)
        else:
            v, apart_s, sources = self.inputs.values, None, self.inputs.source_s
        self.evaluated_speed_source_s = sources[SPEED]     # dates it for the vibration input
        self._last_extras = self._extras(trigger, now, apart_s)
        why = self._stale_reason(now)
        if why is not None:
            return self.evaluator.stale(stamp, detail=why)
        if self._tool_error is not None:
            return invalid(self._tool_error, stamp, None)
        if self._input_error is not None or self._override_error is not None:
            return invalid(self._input_error or self._override_error, stamp,
                           self.evaluator.threshold)
        ev = self.evaluator.evaluate(v[SPEED] * self._speed_factor * self._override,
                                     v[DEPTH] * self._depth_factor, stamp)
        return ev if self.vibration is None else self.vibration.fuse(ev)   # issue 9

    def _extras(self, trigger: str | None, now_ns: int,
                apart_s: float | None = None) -> list[tuple[str, str]]:
        seen = self.inputs.seen_ns
        if self._source == "operating_point" or trigger == OPERATING_POINT:
            age = 0.0
        elif apart_s is not None:          # by the publishers' source times
            age = apart_s
        elif None in seen.values():
            age = None
        elif trigger == SPEED:
            age = (now_ns - seen[DEPTH]) / 1e9
        elif trigger == DEPTH:
            age = (now_ns - seen[SPEED]) / 1e9
        else:
            age = abs(seen[SPEED] - seen[DEPTH]) / 1e9
        paired = "none" if age is None else ("true" if age * 1e9 <= self._pairing_ns else "false")
        key = (self.active_tool, self._override, self._override_seen, self._source)
        if key != self._extras_key:                        # changes rarely: format once
            self._extras_key = key
            head = []
            if self._library is not None:
                head.append(("active_tool", "none" if self.active_tool is None
                             else str(self.active_tool)))
            if self._override_seen:
                head.append(("speed_override", O.format_value(self._override)))
            self._extras_head = head + [("input", self._source)]
        return [*self._extras_head, ("other_input_age_s", "none" if age is None else repr(age)),
                ("paired", paired)]

    def _emit(self, ev: Evaluation, *, force_diagnostics: bool = False) -> None:
        """Publish, then record, every output of one evaluation (monitor.outputs);
        the stability status goes to ~/status always and to /diagnostics when due."""
        if not self.active:
            return
        self.evaluation = ev
        step = self.outputs.evaluation(ev, self._last_extras)
        pubs = self.output_publishers
        wire = []                          # (output, the bytes published)
        diag = None
        for out in step.messages:
            if out.topic == self._diag_topic:       # ~/status always, /diagnostics when due
                out = O.Output(self._status_topic, out.type_name, out.message)
                data = pubs.publish(out)
                if force_diagnostics or self._diagnostics_due(ev):
                    pubs.publish_bytes(self._diag_topic, data)
                    self._diagnostics_published(ev)
                    diag = data
            else:
                data = pubs.publish(out)
            wire.append((out, data))
        if step.changed:
            self._log_verdict(ev)
        if step.warning is not None:
            self.warning_count += 1
        record = self._record
        for out, data in wire:             # recordings, after everything is on the wire
            record(out.topic, out.type_name, data, ev.stamp_ns)
        if diag is not None:
            record(self._diag_topic, O.DIAGNOSTIC_ARRAY, diag, ev.stamp_ns)
        self.recorders.log_evaluation(ev, ev.stamp_ns)
        if step.warning is not None:
            self.recorders.log_warning(step.warning, ev.stamp_ns, ev.level)

    def _diagnostics_due(self, ev: Evaluation) -> bool:
        return self.schedule.due(ev.level, ev.verdict)

    def _period_elapsed(self) -> bool:
        return self.schedule.period_elapsed()

    def _diagnostics_published(self, ev: Evaluation) -> None:
        self.schedule.published(ev.level, ev.verdict)

    def _log_verdict(self, ev: Evaluation) -> None:
        # (rclpy fixes the severity per call site: one call per severity)
        if ev.level == ERROR:
            self._log.error(ev.message)
        elif ev.level == WARN:
            self._log.warning(ev.message)
        else:
            self._log.info(ev.message)

    def _on_housekeeping(self) -> None:
        if not self.active:
            return
        try:
            self.time.refresh()                         # use_sim_time may have changed
            self._merge.drain()                         # inputs left over by its budget
            if self.keep_latest.due():                  # the newest input after a skipped backlog
                # as the input it is (InputState.pairing): the backlog can be one topic's
                self._emit(self._evaluate_now(self._pending_trigger))
                self.keep_latest.evaluated(time.time_ns())
            steady = time.monotonic_ns()
            if steady >= self._next_graph_check_ns:
                self._next_graph_check_ns = steady + int(GRAPH_CHECK_PERIOD_S * 1e9)
                self._check_graph()
            why = self._stale_reason(self._age_now_ns())
            if why is not None and self.evaluation.level != STALE:
                self._emit(self._evaluate_now(None))           # went stale: at once
            elif self._period_elapsed():
                self._heartbeat()
            self.recorders.flush()
            if self.recorders.state() != self._recording_signature:
                status = self.recorders.status()
                # (a disk filled mid-run: said now, not at stop; one call per severity)
                if status["level"] == ERROR:
                    self._log.error(f"recording: {status['message']}")
                elif status["level"] == WARN:
                    self._log.warning(f"recording: {status['message']}")
                self._publish_recording_status()
            elif self.recording_schedule.period_elapsed():
                self._publish_recording_status()
        except Exception as exc:
            self._callback_failed("housekeeping timer", exc)

    def _heartbeat(self) -> None:
        """The periodic /diagnostics: the current status with a fresh stamp (a STALE one
        re-evaluated, so its text says how long), and the recording status."""
        ev = self.evaluation
        if ev.level == STALE:
            ev = self.evaluation = self._evaluate_now(None)
        else:
            ev = dataclasses.replace(ev, stamp_ns=self._stamp_ns())
        out = self.outputs.stability_status(ev, extra_values=self._last_extras)
        self.output_publishers.publish(out)
        self._diagnostics_published(ev)
        self._record(*out, ev.stamp_ns)
        self._publish_recording_status()

    def _check_graph(self) -> None:
        """Publishers of another type on an input topic (DDS never matches them), and
        another node of our name (its diagnostics and topics would mix with ours)."""
        if self.name_conflict is None:
            same = sum(1 for name, ns in self.get_node_names_and_namespaces()
                       if name == self.get_name() and ns == self.get_namespace())
            if same > 1:
                self.name_conflict = (
                    f"{same} nodes named {self._fqn} are in the graph: another monitor is already "
                    f"running under this name, so their /diagnostics, topics and services mix; "
                    f"give each its own name or namespace (--ros-args -r __node:=NAME or -r __ns:=/NS)")
                self._log.warning(self.name_conflict)
                self._publish_recording_status()
        self._single_publisher = {name: self.count_publishers(topic) <= 1
                                  for name, (topic, _) in self._input_topics.items()}
        found = {}
        for name, (topic, type_name) in self._input_topics.items():
            others = IT.foreign_publishers(self, topic, type_name)
            if others:
                hint = (f" (speed_message_type {self.settings['speed_message_type']})"
                        if name == SPEED else "")
                found[name] = (f"publisher {', '.join(others)} on {topic}: wrong type, expected "
                               f"{type_name}{hint}")
        for name, text in found.items():
            if self._type_problems.get(name) != text:
                self._log.warning(text)
        self._type_problems = found

    def _callback_failed(self, where: str, exc: BaseException) -> None:
        self.callback_errors += 1
        try:
            self._log.error(f"{where}: unexpected {type(exc).__name__}: {exc} "
                            f"(monitoring continues)", throttle_duration_sec=5.0)
        except Exception:
            pass

    # ================================================================ recording status
    def recording_status(self) -> dict:
        """The ``<node>: recording`` status as a dict (level, message, values)."""
        extra = {"inputs_received": str(self.input_count),
                 "inputs_skipped": str(getattr(getattr(self, "keep_latest", None), "skipped", 0)),
                 "inputs_lost": str(getattr(getattr(self, "keep_latest", None), "lost", 0))}
        if getattr(self, "name_conflict", None):
            extra["node_name_conflict"] = self.name_conflict
        return self.recorders.status({**extra,
                                      "warnings_published": str(self.warning_count),
                                      "callback_errors": str(self.callback_errors)})

    def _publish_recording_status(self) -> None:
        if not self.active:
            return
        self._recording_signature = self.recorders.state()
        stamp_ns = self._stamp_ns()
        out = self.outputs.recording_status(self.recording_status(), stamp_ns)
        self.output_publishers.publish(out)
        self.recording_schedule.published(0, "")
        self._record(*out, stamp_ns)

    # ================================================================ progress
    def _log_progress(self, fraction: float, text: str) -> None:
        if getattr(self, "_progress", None) is None:
            from chatter_monitor.core.progress import ProgressPrinter
            self._progress = ProgressPrinter(prefix="stability map", log=self._log.info,
                                             quiet_s=2.0)
        self._progress(fraction, text)


class MonitorNode(MonitorCore, Node):
    """The monitor as a plain node: configured and active once constructed.

    ``node_kwargs`` go to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``,
    ``context``, ``cli_args``; the node name ``chatter_monitor`` can be remapped).
    Construction raises :class:`~chatter_monitor.core.errors.ConfigError` for an
    invalid parameter and :class:`~chatter_monitor.core.errors.MapFileError`
    when there is no usable map; no half-built node is left in the context.
    """

    def __init__(self, *, progress: Callable[[float, str], None] | None = None, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        try:
            self._declare()
            self._configure(progress)
            self._activate()
        except BaseException:
            try:
                self.close(quiet=True)
                Node.destroy_node(self)
            except Exception:
                pass
            raise

    def destroy_node(self):
        self.close()
        return super().destroy_node()


__all__ = ["MonitorCore", "MonitorNode", "NODE_NAME", "STABILITY_STATUS", "RECORDING_STATUS",
           "INPUT_QOS", "input_qos", "DIAGNOSTICS_QOS", "WARNING_QOS", "VALUE_QOS", "EXTRA_KEYS", "extra_keys",
           "stability_margin", "invalid", "ChatterMonitorError"]
