"""The monitor node's recording sinks (MCAP and Rerun) and their health status.

No rclpy here: the node hands over plain dicts, evaluations and integer
nanosecond times.  Start-up configuration errors (a ``rerun_url`` that is not
a Rerun URL, ...) raise :class:`~chatter_monitor.core.errors.ConfigError`; every
later failure -- an unwritable directory, a full disk, an unreachable viewer,
even a bug in a recorder -- disables that sink, is reported by
:meth:`Recorders.status` (the node's ``chatter_monitor: recording``
diagnostic: ERROR for MCAP, WARN for Rerun) and never reaches the caller.
"""

from __future__ import annotations

import json
from typing import Any, Callable

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.monitor.evaluation import ERROR, OK, WARN
from chatter_monitor.monitor.settings import evaluator_options

Say = Callable[[str, str], None]        # (text, level 'info' | 'warning' | 'error')


class _FailedRecorder:
    """Stands in for a recorder that could not be created or crashed."""

    healthy = False
    current_path = None
    paths: list = []
    message_count = 0
    dropped_count = 0

    def __init__(self, error: str, dropped: int = 0):
        self.error = error
        self.dropped_count = dropped      # messages not recorded since the failure

    def write(self, *args, **kwargs) -> bool:
        self.dropped_count += 1
        return False

    def close(self) -> None:
        pass


def config_text(cutter_config: str, stability_map) -> str:
    """The text embedded in the MCAP: the cutter config file, else the map's own config."""
    if cutter_config:
        try:
            with open(cutter_config, encoding="utf-8") as f:
                return f.read()
        except OSError:
            pass
    return "# configuration embedded in the stability map\n" + json.dumps(
        stability_map.config, indent=2, sort_keys=True, default=str) + "\n"


class Recorders:
    """Open the sinks the settings ask for (``mcap_dir``, ``rerun_mode`` ...)."""

    def __init__(self, settings: dict[str, Any], stability_map, *, qos_profiles: dict[str, str],
                 chunk_size: int, say: Say):
        self.settings = settings
        self._say = say
        self.mcap = None
        self.rerun = None
        self.rerun_error: str | None = None
        try:
            self._open(settings, stability_map, qos_profiles, chunk_size, say)
        except BaseException:
            # a start-up error (bad rerun_url) or a Ctrl-C after the MCAP file was created:
            # finalise it, or it is left without a footer (the demo's Ctrl-C race)
            self.close()
            raise

    def _open(self, settings, stability_map, qos_profiles, chunk_size, say) -> None:
        directory = settings["mcap_dir"]
        if directory:
            self._index_previous_run(directory)
            try:
                from chatter_monitor.recording.mcap_log import McapRecorder
                self.mcap = McapRecorder(directory, stability_map=stability_map,
                                         chunk_size=chunk_size,
                                         config_text=config_text(settings["cutter_config"],
                                                                 stability_map),
                                         qos_profiles=qos_profiles)
            except ConfigError:
                raise
            except Exception as exc:
                self.mcap = _FailedRecorder(f"MCAP recording disabled: {type(exc).__name__}: {exc}")
            if self.mcap.healthy:
                say(f"recording MCAP to {getattr(self.mcap, 'current_path', directory)}", "info")
            else:
                say(self.mcap.error or "MCAP recording disabled", "error")
        mode = settings["rerun_mode"]
        if mode != "off":
            try:
                from chatter_monitor.recording.rerun_log import RerunRecorder
                self.rerun = RerunRecorder(mode, url=settings["rerun_url"] or None,
                                           path=settings["rerun_path"] or None,
                                           stability_map=stability_map,
                                           vibration=bool(settings.get("vibration_sample_rate_hz")),
                                           units=evaluator_options(settings)["units"])
            except ConfigError:      # e.g. a rerun_url that is not a Rerun URL: fatal at start-up
                raise
            except Exception as exc:
                self._rerun_failed(exc)

    # ------------------------------------------------------------------ MCAP
    def _index_previous_run(self, directory: str) -> None:
        """A run that ended without writing metadata.yaml (a crash): write it now."""
        try:
            from chatter_monitor.recording import bag_index
            if bag_index.needs_index(directory):
                files = bag_index.latest_run(directory)
                bag_index.index_run(directory, files, repair_files=True)
                self._say(f"{directory}: the previous run ({files[0].name}) ended without "
                          f"metadata.yaml (crash?): finalised and indexed now", "warning")
        except Exception as exc:       # never fatal: the new recording matters more
            self._say(f"{directory}: cannot index the previous run: {type(exc).__name__}: "
                      f"{exc}", "warning")

    def set_offered_qos(self, topic: str, profiles_yaml: str) -> None:
        """Record ``topic`` with these offered QoS profiles (before its first message)."""
        profiles = getattr(self.mcap, "qos_profiles", None)
        if profiles is not None:
            profiles[topic] = profiles_yaml

    def record(self, topic: str, type_name: str, message: Any, log_time_ns: int) -> None:
        """Write one message to the MCAP (if recording); never raises."""
        rec = self.mcap
        if rec is None:
            return
        if not rec.healthy:          # recording failed: what it misses is counted (mcap_dropped)
            rec.dropped_count = getattr(rec, "dropped_count", 0) + 1
            return
        try:
            rec.write(topic, type_name, message, log_time_ns)
        except Exception as exc:  # a recorder bug must not stop monitoring
            self.mcap = _FailedRecorder(f"MCAP recording disabled: {topic}: "
                                        f"{type(exc).__name__}: {str(exc)[:200]}",
                                        dropped=getattr(rec, "dropped_count", 0) + 1)
            try:
                rec.close()       # keep what was recorded so far
            except Exception:
                pass

    # ------------------------------------------------------------------ Rerun
    def _rerun_failed(self, exc: BaseException) -> None:
        self.rerun = None
        self.rerun_error = f"Rerun logging disabled: {type(exc).__name__}: {exc}"
        self._say(self.rerun_error, "warning")

    def _rerun(self, method: str, *args) -> None:
        rec = self.rerun
        if rec is None:
            return
        try:
            getattr(rec, method)(*args)
        except Exception as exc:
            self._rerun_failed(exc)

    def log_evaluation(self, evaluation, receipt_ns: int) -> None:
        if self.rerun is not None:
            self._rerun("log_evaluation", evaluation, receipt_ns)

    def log_warning(self, text: str, receipt_ns: int, level: int) -> None:
        if self.rerun is not None:
            self._rerun("log_warning", text, receipt_ns, level)

    def flush(self) -> None:
        """Send Rerun's buffered rows (call from a 10-20 Hz timer)."""
        if self.rerun is not None:
            self._rerun("flush")

    # ------------------------------------------------------------------ health
    def state(self) -> tuple:
        """Changes whenever the health of a sink changes (to publish the status at once)."""
        mcap, rerun = self.mcap, self.rerun
        rerun_ok = None if rerun is None else bool(getattr(rerun, "healthy", True))
        return (None if mcap is None else mcap.healthy, rerun_ok, self.rerun_error)

    def status(self, extra_values: dict[str, str] | None = None) -> dict:
        """The ``chatter_monitor: recording`` status: level, message, values (strings)."""
        mcap, rerun, settings = self.mcap, self.rerun, self.settings
        level, parts = OK, []
        values = {"mcap_dir": settings["mcap_dir"] or "off", "rerun_mode": settings["rerun_mode"]}
        if mcap is None:
            parts.append("MCAP off" if not settings["mcap_dir"] else "MCAP closed")
        elif mcap.healthy:
            path = getattr(mcap, "current_path", None)
            parts.append(f"MCAP recording to {path}")
            values["mcap_file"] = str(path)
            values["mcap_messages"] = str(getattr(mcap, "message_count", ""))
        else:
            level = ERROR
            parts.append(mcap.error or "MCAP recording disabled")
            values["mcap_error"] = mcap.error or ""
            values["mcap_dropped"] = str(getattr(mcap, "dropped_count", ""))
        if settings["rerun_mode"] == "off":
            parts.append("Rerun off")
        elif rerun is None:
            level = max(level, WARN)
            parts.append(self.rerun_error or "Rerun logging disabled")
            values["rerun_status"] = self.rerun_error or "disabled"
        else:
            text = str(getattr(rerun, "status", ""))
            values["rerun_status"] = text
            if not getattr(rerun, "healthy", True):
                level = max(level, WARN)
                parts.append(f"Rerun: {text or 'unhealthy'}")
            else:
                parts.append(f"Rerun {settings['rerun_mode']}: {text or 'ok'}")
        values.update(extra_values or {})
        return {"level": level, "message": "; ".join(parts), "values": values}

    # ------------------------------------------------------------------ close
    def _index(self, rec) -> None:
        """metadata.yaml for this run: the directory is a rosbag2 bag after a clean stop."""
        try:
            from chatter_monitor.recording import bag_index
            paths = [p for p in rec.paths if p.exists()]
            if paths:
                path = bag_index.index_run(paths[0].parent, paths)
                self._say(f"rosbag2 metadata written: {path}", "info")
        except Exception as exc:
            self._say(f"MCAP recording: cannot write metadata.yaml: {type(exc).__name__}: {exc}",
                      "error")

    def close(self) -> None:
        """Finalise the MCAP (summary, footer) and the Rerun stream; idempotent."""
        rec, self.mcap = self.mcap, None
        if rec is not None:
            try:
                rec.close()
                if rec.healthy and getattr(rec, "paths", None):
                    self._say(f"MCAP finalised: {', '.join(map(str, rec.paths))} "
                              f"({getattr(rec, 'message_count', '?')} messages)", "info")
                if getattr(rec, "paths", None):
                    self._index(rec)
                elif rec.error:
                    self._say(f"MCAP: {rec.error}", "error")
            except Exception as exc:
                self._say(f"MCAP recording: close failed: {type(exc).__name__}: {exc}", "error")
        rr, self.rerun = self.rerun, None
        if rr is not None:
            try:
                rr.close()          # flushes first
                if rr.error:
                    self._say(rr.error, "warning")
            except Exception as exc:
                self._say(f"Rerun logging: close failed: {type(exc).__name__}: {exc}", "warning")


__all__ = ["Recorders", "config_text"]
