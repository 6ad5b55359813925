"""The ``chatter_monitor`` node: an rclpy adapter over :class:`~chatter_monitor.monitor.evaluator.Evaluator`.

Topics (relative names, remappable with ``--ros-args -r``)
-----------------------------------------------------------
in   ``spindle_speed``  std_msgs/Float64, ``speed_unit`` rad_s | rpm
in   ``depth_of_cut``   std_msgs/Float64, ``depth_unit`` m | mm
out  ``/diagnostics``   diagnostic_msgs/DiagnosticArray
         status ``chatter_monitor: cutting stability`` on every input update and
         at 1 Hz while idle (OK / WARN / ERROR / STALE, key-values in
         :data:`~chatter_monitor.monitor.outputs.DIAGNOSTIC_KEYS`);
         status ``chatter_monitor: recording`` at 1 Hz and on every change:
         OK (recording, or recording off), ERROR when MCAP recording failed
         (unwritable directory, full disk), WARN when the Rerun sink is
         unhealthy (viewer unreachable).  Monitoring goes on either way.
out  ``~/warning``      std_msgs/String: the verdict's message (with the
         recommended action) on every change of verdict into a WARN or ERROR
         verdict (e.g. stable -> near_limit, near_limit -> chatter).
out  ``~/stability_margin``  std_msgs/Float64: min(depth_margin,
         threshold_margin) -- the fractional distance to the nearest
         instability, <= 0 inside a lobe or above the threshold; NaN for
         stale or invalid input.
out  ``~/recommended_spindle_speed``  std_msgs/Float64, rad/s; NaN when there
         is no recommendation.

Unit conversion happens here, on receipt, and nowhere else; everything
downstream (evaluator, diagnostics, recordings) is SI.  The MCAP records the
inputs as received (in the topic's own unit) and every output as published.

QoS (chosen on purpose)
-----------------------
Inputs: RELIABLE (parameter ``input_reliability``), VOLATILE, KEEP_LAST 1000.
    Reliable, because these are low-rate, safety-relevant samples and a
    best-effort reader loses the samples that race discovery (seen: the
    first ``depth_of_cut`` of a replayed bag, so the monitor ran without a
    depth); a reliable writer re-sends them once the reader has matched.
    It matches default-QoS publishers, ``ros2 bag play`` and our replay.  A
    reliable reader does not match a best-effort (SensorDataQoS) publisher:
    the node sees that through the incompatible-QoS event, logs it and names
    ``input_reliability:=best_effort`` in the STALE message.  The queue holds
    one second of a 1 kHz stream while Python is held up (garbage
    collection, an MCAP chunk being compressed, a busy machine): with 100 the
    benchmark lost ~0.7 % of a 1 kHz stream on a loaded 2-CPU host, with 1000
    none.  Every queued sample is still evaluated and recorded.  Old data is
    never wanted, hence volatile.
``/diagnostics``: RELIABLE, VOLATILE, KEEP_LAST 100 -- compatible with every
    diagnostics consumer (the aggregator and ``ros2 topic echo`` use the
    default reliable profile); the depth lets a reliable reader keep up with
    one status per input at 1 kHz.
``~/warning``: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 10 -- warnings are rare
    and must not be missed; an HMI that starts late still receives the last
    ten (a transient-local publisher also serves volatile readers).
``~/stability_margin``, ``~/recommended_spindle_speed``: RELIABLE, VOLATILE,
    KEEP_LAST 10 (the default profile: compatible with any reader).
The recorder stores these profiles as ``offered_qos_profiles`` (inputs as
reliable, KEEP_LAST 1000: what a replay should offer, whatever
``input_reliability`` is), so a replay republishes with them.

MCAP chunks are 64 KiB (the recorder's default is 256 KiB): a chunk is
compressed and written inside the input callback, so smaller chunks mean
shorter stalls (~1 ms instead of several) and less data at risk after a
SIGKILL, for a slightly lower compression ratio.

Threads: every callback runs in the node's default (mutually exclusive)
callback group, so the evaluator's hysteresis state needs no lock.  No
callback raises: an unexpected exception is logged (throttled), counted on
the recording status and the node goes on.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from typing import Any, Callable

from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from std_msgs.msg import Float64

from chatter_monitor.monitor import mapcache
from chatter_monitor.monitor import outputs as O
from chatter_monitor.core.errors import ConfigError
from chatter_monitor.monitor.evaluation import ERROR, STALE, WARN, Evaluation, stability_margin
from chatter_monitor.monitor.evaluator import Evaluator
from chatter_monitor.monitor.inputs import DEPTH, SPEED, InputState
from chatter_monitor.recording.mcap_log import qos_profile_yaml
from chatter_monitor.ros import params as P
from chatter_monitor.ros.publish import OutputPublishers, qos_profile
from chatter_monitor.ros.recorders import Recorders

NODE_NAME = "chatter_monitor"
STABILITY_STATUS = O.STATUS_NAME                  # "chatter_monitor: cutting stability"
RECORDING_STATUS = O.RECORDING_STATUS_NAME        # "chatter_monitor: recording"
HEARTBEAT_PERIOD_S = 1.0                          # idle diagnostics rate (1 Hz)
HOUSEKEEPING_PERIOD_S = 0.05                      # stale check, Rerun flush (20 Hz)
MCAP_CHUNK_BYTES = 64 * 1024                      # see the module docstring

def input_qos(reliability: str = "reliable") -> QoSProfile:
    """QoS of the two input subscriptions (see the module docstring)."""
    return qos_profile(O.INPUT_QOS, reliability)


# the profiles of monitor.outputs.TOPICS, as rclpy QoSProfiles
INPUT_QOS = input_qos()
DIAGNOSTICS_QOS = qos_profile(O.BY_ROLE["diagnostics"].qos)
WARNING_QOS = qos_profile(O.BY_ROLE["warning"].qos)
VALUE_QOS = qos_profile(O.BY_ROLE["stability_margin"].qos)


class MonitorNode(Node):
    """Evaluates every spindle-speed / depth-of-cut update against the stability map.

    ``node_kwargs`` go to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``,
    ``context``, ``cli_args``).  Construction raises
    :class:`~chatter_monitor.core.errors.ConfigError` for an invalid parameter and
    :class:`~chatter_monitor.core.errors.MapFileError` when there is no usable map.
    """

    def __init__(self, *, progress: Callable[[float, str], None] | None = None, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        self.recorders: Recorders | None = None
        try:
            self._setup(progress)
        except BaseException:
            try:                       # no half-built node left in the context
                self.close(quiet=True)
                super().destroy_node()
            except Exception:
                pass
            raise

    def _setup(self, progress) -> None:
        self._log = self.get_logger()
        self.settings = self._declare_parameters()

        self.stability_map = mapcache.load_or_compute(
            self.settings["stability_map"] or None, self.settings["cutter_config"] or None,
            progress=progress or self._log_progress, log=self._log.info)
        m = self.stability_map
        self._log.info(
            f"stability map: {m.speeds.size} speeds {m.speed_range[0]:.0f}-{m.speed_range[1]:.0f} rad/s, "
            f"depth up to {m.depth_max * 1e3:.2f} mm, system threshold "
            + (f"{m.system_threshold:.0f} rad/s" if m.system_threshold else "none"))
        self.evaluator = self._make_evaluator(self.settings)
        self._speed_factor = P.SPEED_UNITS[self.settings["speed_unit"]]
        self._depth_factor = P.DEPTH_UNITS[self.settings["depth_unit"]]
        self._hardware_id = self.settings["hardware_id"]
        self.inputs = InputState(self.settings["stale_timeout_s"])   # monotonic receipt times

        # ---- state (touched only from this node's callbacks: one callback group)
        self._last_stability_pub_ns = 0          # monotonic
        self.evaluation: Evaluation = self.evaluator.stale(
            self._stamp_ns(), detail="waiting for spindle_speed and depth_of_cut")
        self.callback_errors = 0
        self.input_count = 0
        self.warning_count = 0
        self._recording_signature: tuple | None = None

        # ---- publishers and subscriptions (names, types, QoS: monitor.outputs.TOPICS)
        self.output_publishers = OutputPublishers(self)
        qos_in = input_qos(self.settings["input_reliability"])
        self._qos_problems: dict[str, str] = {}
        self._sub_speed = self.create_subscription(
            Float64, "spindle_speed", self._on_speed, qos_in,
            event_callbacks=self._input_events("spindle_speed"))
        self._sub_depth = self.create_subscription(
            Float64, "depth_of_cut", self._on_depth, qos_in,
            event_callbacks=self._input_events("depth_of_cut"))
        self.outputs = O.Outputs(self._hardware_id, names={
            **self.output_publishers.names, SPEED: self._sub_speed.topic_name,
            DEPTH: self._sub_depth.topic_name})

        # ---- recorders (never fatal after start-up: failures are reported on /diagnostics)
        self.recorders = Recorders(
            self.settings, self.stability_map, chunk_size=MCAP_CHUNK_BYTES, say=self._say,
            qos_profiles={topic: qos_profile_yaml(**q.as_dict())
                          for topic, q in self.outputs.qos_profiles().items()})
        self._record = self.recorders.record

        # ---- parameter callbacks (after the declarations: start-up is validated above)
        self.add_pre_set_parameters_callback(self._pre_set_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)

        # ---- timers
        self._housekeeping = self.create_timer(HOUSEKEEPING_PERIOD_S, self._on_housekeeping)
        self._heartbeat = self.create_timer(HEARTBEAT_PERIOD_S, self._on_heartbeat)
        self._publish_stability(self.evaluation)
        self._publish_recording_status()
        self._log.info(
            f"monitoring {self.outputs.names[SPEED]} [{self.settings['speed_unit']}] and "
            f"{self.outputs.names[DEPTH]} [{self.settings['depth_unit']}]; warn_margin "
            f"{self.settings['warn_margin']:g}, threshold_warn_fraction "
            f"{self.settings['threshold_warn_fraction']:g}, stale after "
            f"{self.settings['stale_timeout_s']:g} s")

    # ================================================================ parameters
    def _declare_parameters(self) -> dict[str, Any]:
        overrides = getattr(self, "_parameter_overrides", {}) or {}
        values = {}
        for spec in P.PARAMETERS:
            desc = P.descriptor(spec)
            try:
                param = self.declare_parameter(spec.name, spec.default, desc)
            except InvalidParameterTypeException:
                given = overrides.get(spec.name)
                given_value = getattr(given, "value", None)
                if spec.kind == "double" and isinstance(given_value, int) \
                        and not isinstance(given_value, bool):
                    # YAML '2' for a float parameter: take it as 2.0 (if in range)
                    value = P.validate_value(spec.name, given_value)
                    param = self.declare_parameter(spec.name, value, desc, ignore_override=True)
                else:
                    raise ConfigError(f"{spec.name}: expected a {spec.kind}, got "
                                      f"{given_value!r}") from None
            except InvalidParameterValueException as exc:  # outside the descriptor's range
                given = getattr(overrides.get(spec.name), "value", None)
                P.validate_value(spec.name, given)        # raises with our wording
                raise ConfigError(f"{spec.name}: {exc}") from None
            values[spec.name] = param.value
        known = {s.name for s in P.PARAMETERS} | {"use_sim_time", "start_type_description_service"}
        for name in sorted(set(overrides) - known):
            self.get_logger().warning(f"unknown parameter {name!r} ignored "
                                      f"(known: {', '.join(s.name for s in P.PARAMETERS)})")
        return P.validate_all(values)

    @staticmethod
    def _make_evaluator_for(stability_map, settings) -> Evaluator:
        return Evaluator(stability_map, warn_margin=settings["warn_margin"],
                         threshold_warn_fraction=settings["threshold_warn_fraction"],
                         hysteresis=settings["hysteresis"])

    def _make_evaluator(self, settings) -> Evaluator:
        return self._make_evaluator_for(self.stability_map, settings)

    def _pre_set_parameters(self, parameters: list[Parameter]) -> list[Parameter]:
        """Integers for floating-point parameters become floats (``ros2 param set ... 2``)."""
        out = []
        for p in parameters:
            spec = P.BY_NAME.get(p.name)
            if spec is not None and spec.kind == "double" and p.type_ == Parameter.Type.INTEGER:
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            out.append(p)
        return out

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate a run-time change; reject it with the reason."""
        try:
            new = dict(self.settings)
            for p in parameters:
                if p.name not in P.BY_NAME:
                    continue          # use_sim_time etc.: rclpy's business
                new[p.name] = P.validate_value(p.name, p.value)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:  # never let a bad value crash the parameter service
            return SetParametersResult(successful=False, reason=f"{type(exc).__name__}: {exc}")
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, parameters: list[Parameter]) -> None:
        """Apply an accepted change (hysteresis state restarts with a new evaluator)."""
        try:
            changed = {p.name: P.validate_value(p.name, p.value)
                       for p in parameters if p.name in P.BY_NAME}
            if not changed:
                return
            self.settings.update(changed)
            if {"warn_margin", "threshold_warn_fraction", "hysteresis"} & set(changed):
                self.evaluator = self._make_evaluator(self.settings)
            self._hardware_id = self.outputs.hardware_id = self.settings["hardware_id"]
            self.inputs.set_timeout(self.settings["stale_timeout_s"])
            self._log.info("parameters changed: " + ", ".join(f"{k}={v!r}" for k, v in changed.items()))
        except Exception as exc:  # pragma: no cover - validated in _on_set_parameters
            self._callback_failed("parameter update", exc)

    def _log_verdict(self, ev: Evaluation) -> None:
        # (rclpy fixes the severity per call site: one call per severity)
        if ev.level == ERROR:
            self._log.error(ev.message)
        elif ev.level == WARN:
            self._log.warning(ev.message)
        else:
            self._log.info(ev.message)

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
        """Finalise the recordings (idempotent); call before destroying the node."""
        if not getattr(self, "_closed", False) and not quiet:
            self._closed = True
            self._say(f"stopping: {self.input_count} inputs received, {self.warning_count} "
                      f"warnings published, {self.callback_errors} callback errors")
        if self.recorders is not None:
            self.recorders.close()

    def destroy_node(self):
        self.close()
        return super().destroy_node()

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
                if self._qos_problems.get(name) != text:
                    self._qos_problems[name] = text
                    self._log.warning(text)
            except Exception as exc:
                self._callback_failed(f"{name} QoS event", exc)
        return SubscriptionEventCallbacks(incompatible_qos=incompatible)

    def _on_speed(self, msg: Float64) -> None:
        try:
            self.inputs.update(SPEED, msg.data, time.monotonic_ns())
            self._on_input(SPEED, msg)
        except Exception as exc:
            self._callback_failed("spindle_speed", exc)

    def _on_depth(self, msg: Float64) -> None:
        try:
            self.inputs.update(DEPTH, msg.data, time.monotonic_ns())
            self._on_input(DEPTH, msg)
        except Exception as exc:
            self._callback_failed("depth_of_cut", exc)

    def _on_input(self, role: str, msg: Float64) -> None:
        stamp = self._stamp_ns()
        self.input_count += 1
        ev = self._evaluate_now(stamp, time.monotonic_ns())
        self._emit(ev)
        self._record(*self.outputs.input(role, msg.data), stamp)

    def _evaluate_now(self, stamp_ns: int, now_mono_ns: int) -> Evaluation:
        why = self._staleness(now_mono_ns)
        if why is not None:
            return self.evaluator.stale(stamp_ns, detail=why)
        v = self.inputs.values
        return self.evaluator.evaluate(v[SPEED] * self._speed_factor,
                                       v[DEPTH] * self._depth_factor, stamp_ns)

    def _staleness(self, now_mono_ns: int) -> str | None:
        """Why the inputs are stale (missing or older than stale_timeout_s), or None."""
        return self.inputs.staleness(now_mono_ns, self._qos_problems)

    def _emit(self, ev: Evaluation) -> None:
        """Publish, then record, every output of one evaluation (monitor.outputs)."""
        self.evaluation = ev
        step = self.outputs.evaluation(ev)
        for out in step.messages:
            self.output_publishers.publish(out)
        self._last_stability_pub_ns = time.monotonic_ns()
        if step.changed:
            self._log_verdict(ev)
        if step.warning is not None:
            self.warning_count += 1
        for out in step.messages:      # recordings, after everything is on the wire
            self._record(*out, ev.stamp_ns)
        self.recorders.log_evaluation(ev, ev.stamp_ns)
        if step.warning is not None:
            self.recorders.log_warning(step.warning, ev.stamp_ns, ev.level)

    def _on_housekeeping(self) -> None:
        try:
            now = time.monotonic_ns()
            if self.evaluation.level != STALE and self._staleness(now) is not None:
                self._emit(self._evaluate_now(self._stamp_ns(), now))
            self.recorders.flush()
            if self.recorders.state() != self._recording_signature:
                self._publish_recording_status()
        except Exception as exc:
            self._callback_failed("housekeeping timer", exc)

    def _on_heartbeat(self) -> None:
        try:
            now = time.monotonic_ns()
            if now - self._last_stability_pub_ns >= 0.9 * HEARTBEAT_PERIOD_S * 1e9:
                ev = self.evaluation
                if ev.level == STALE:  # refresh the age in the message
                    ev = self._evaluate_now(self._stamp_ns(), now)
                    self.evaluation = ev
                else:
                    ev = dataclasses.replace(ev, stamp_ns=self._stamp_ns())
                self._publish_stability(ev)
            self._publish_recording_status()
        except Exception as exc:
            self._callback_failed("heartbeat timer", exc)

    def _callback_failed(self, where: str, exc: BaseException) -> None:
        self.callback_errors += 1
        try:
            self._log.error(f"{where}: unexpected {type(exc).__name__}: {exc} "
                            f"(monitoring continues)", throttle_duration_sec=5.0)
        except Exception:
            pass

    # ================================================================ diagnostics
    def _stamp_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _publish_stability(self, ev: Evaluation) -> None:
        out = self.outputs.stability_status(ev)
        self.output_publishers.publish(out)
        self._last_stability_pub_ns = time.monotonic_ns()
        self._record(*out, ev.stamp_ns)

    def recording_status(self) -> dict:
        """The ``chatter_monitor: recording`` status as a dict (level, message, values)."""
        return self.recorders.status({"inputs_received": str(self.input_count),
                                      "warnings_published": str(self.warning_count),
                                      "callback_errors": str(self.callback_errors)})

    def _publish_recording_status(self) -> None:
        self._recording_signature = self.recorders.state()
        stamp_ns = self._stamp_ns()
        out = self.outputs.recording_status(self.recording_status(), stamp_ns)
        self.output_publishers.publish(out)
        self._record(*out, stamp_ns)

    # ================================================================ progress
    def _log_progress(self, fraction: float, text: str) -> None:
        now = time.monotonic()
        last = getattr(self, "_progress_last", (-1.0, 0.0))
        if fraction >= 1.0 or fraction - last[0] >= 0.1 or now - last[1] >= 2.0:
            self._progress_last = (fraction, now)
            self._log.info(f"stability map: {100.0 * fraction:3.0f}% {text}")


__all__ = ["MonitorNode", "NODE_NAME", "STABILITY_STATUS", "RECORDING_STATUS", "INPUT_QOS", "input_qos",
           "DIAGNOSTICS_QOS", "WARNING_QOS", "VALUE_QOS", "stability_margin"]
