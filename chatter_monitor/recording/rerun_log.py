"""Rerun logging of the stability map, the operating point and the margins.

The map view (:mod:`chatter_monitor.recording.rerun_map`) draws the picture's
range (:func:`~chatter_monitor.recording.map_view.default_view`) on a fixed plot
frame, so speed and depth have independent scales despite the 2-D view's 1:1
aspect; every number a person reads is in the display units (``units``: rpm
and mm by default).

Entities (timeline ``receipt_time``: the message receipt time, integer ns):

- static ``map/...`` (see :mod:`~chatter_monitor.recording.rerun_map`);
- temporal ``map/operating_point`` (coloured by verdict), ``map/trail``,
  ``map/readout``; scalar series in display units with the unit in the path,
  e.g. ``cell/spindle/speed_rpm``, ``cell/spindle/recommended_speed_rpm``,
  ``cell/cut/depth_mm``, ``cell/cut/limit_depth_mm``, and
  ``cell/stability/depth_margin``, ``cell/stability/threshold_margin``,
  ``cell/stability/level``; the text log ``cell/warnings`` (only timed rows: a
  static row on the same entity would hide every timed one in the viewer).

Cost: :meth:`RerunRecorder.log_evaluation` only appends to buffers; :meth:`flush`
(the node's 10-20 Hz timer) sends them with ``send_columns``.  The map point
and trail are decimated to one row per ``point_period_s`` (plus every verdict
change); scalar series keep every sample.

An unreachable viewer never blocks nor raises: ``connect``/``spawn`` run in a
background thread after a TCP probe, temporal data is dropped (counted) until
a viewer is reachable, and ``status`` says what is going on.  No rclpy here.
"""

from __future__ import annotations

import math
import os
import shutil
import socket
import sys
import threading
import uuid
from collections import deque
from pathlib import Path
from urllib.parse import urlparse

import numpy as np

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.core.units import SHOP, DisplayUnits
from chatter_monitor.recording import rerun_map, rerun_vibration
from chatter_monitor.recording.map_view import MapView, default_view
from chatter_monitor.recording.palette import VERDICT_COLORS
from chatter_monitor.monitor.evaluation import (ABOVE_THRESHOLD, CHATTER, ERROR, INVALID_INPUT, NEAR_LIMIT, NEAR_THRESHOLD, OK,
                          STABLE, STALE, STALE_INPUT, WARN)

MODES = ("off", "spawn", "connect", "save")
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
TIMELINE = "receipt_time"

TRAIL_COLOR = (70, 70, 70, 255)   # the operating point's recent path (under the point)
_TEXT_LEVEL = {OK: "INFO", WARN: "WARN", ERROR: "ERROR", STALE: "WARN"}

#: scalar series: (path stem, Evaluation field, kind: 'speed' | 'depth' | '' , legend name, colour);
#: speed and depth series are plotted in the display unit, whose name ends the path
SERIES_SPEC = (
    ("cell/spindle/speed", "spindle_speed_rad_s", "speed", "spindle speed", (30, 110, 220, 255)),
    ("cell/spindle/recommended_speed", "recommended_spindle_speed_rad_s", "speed", "recommended speed",
     (40, 170, 60, 255)),
    ("cell/cut/depth", "depth_of_cut_m", "depth", "depth of cut", (30, 110, 220, 255)),
    ("cell/cut/limit_depth", "limit_depth_m", "depth", "limit depth", (220, 30, 30, 255)),
    ("cell/stability/depth_margin", "depth_margin", "", "depth margin (fraction)", (30, 110, 220, 255)),
    ("cell/stability/threshold_margin", "threshold_margin", "", "threshold margin (fraction)",
     (245, 130, 0, 255)),
    ("cell/stability/level", "level", "", "diagnostic level (0 OK, 1 WARN, 2 ERROR, 3 STALE)",
     (120, 120, 120, 255)),
)


def series_table(units: DisplayUnits) -> dict[str, tuple[str, float, str, tuple]]:
    """entity path -> (Evaluation field, SI-to-display factor, legend name, colour)."""
    out = {}
    for stem, fieldname, kind, name, color in SERIES_SPEC:
        if kind == "speed":
            out[f"{stem}_{units.speed_unit}"] = (fieldname, 1.0 / units.speed_scale,
                                                 f"{name} ({units.speed_symbol})", color)
        elif kind == "depth":
            out[f"{stem}_{units.depth_unit}"] = (fieldname, 1.0 / units.depth_scale,
                                                 f"{name} ({units.depth_symbol})", color)
        else:
            out[stem] = (fieldname, 1.0, name, color)
    return out


#: the default (rpm, mm) series table
SERIES = series_table(SHOP)


def normalise_mode(mode) -> str:
    """``rerun_mode`` parameter -> one of MODES; ``False``/``None`` (ROS parses ``off`` as a bool) -> 'off'."""
    if mode is None or mode is False:
        return "off"
    if isinstance(mode, str) and mode.strip().lower() in MODES:
        return mode.strip().lower()
    raise ConfigError(f"rerun_mode: {mode!r} is not one of {', '.join(MODES)}")


def _probe(url: str, timeout_s: float) -> str | None:
    """None if something accepts TCP connections at the URL's host:port, else the reason."""
    parsed = urlparse(url)
    host = parsed.hostname or "127.0.0.1"
    port = parsed.port or 9876
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return None
    except OSError as exc:
        return exc.strerror or type(exc).__name__


def _find_viewer() -> str | None:
    found = shutil.which("rerun")
    if found:
        return found
    beside = Path(sys.executable).with_name("rerun")  # a venv's bin/ that is not on PATH
    return str(beside) if beside.exists() else None


#: how long the connection watch waits for a flush to reach the viewer, s
FLUSH_PROBE_S = 3.0


class RerunRecorder:
    """Log evaluations to Rerun through a dedicated ``rr.RecordingStream`` (never the global one).

    ``mode``: 'off' (no-op), 'spawn' (start a local viewer), 'connect' (stream to
    ``url``, default :data:`DEFAULT_URL`), 'save' (write ``path`` .rrd).
    """

    def __init__(self, mode, *, url: str | None = None, path: str | os.PathLike | None = None,
                 application_id: str = "chatter_monitor", recording_id: str | None = None,
                 stability_map=None, trail_points: int = 40, point_period_s: float = 0.05,
                 time_window_s: float = 30.0, spawn_port: int = 9876, close_timeout_s: float = 2.0,
                 max_buffer_rows: int = 2000, units: DisplayUnits = SHOP, view: MapView | None = None,
                 vibration: bool = False):
        self.mode = normalise_mode(mode)
        #: a vibration input (issue 9): its panel (recording/rerun_vibration.py) in the blueprint
        self.vibration = bool(vibration)
        self.url = url or (f"rerun+http://127.0.0.1:{spawn_port}/proxy" if self.mode == "spawn" else DEFAULT_URL)
        if self.mode == "connect" and urlparse(self.url).scheme not in ("rerun", "rerun+http", "rerun+https"):
            raise ConfigError(f"rerun_url: {self.url!r} must start with rerun+http://, rerun+https:// or rerun://")
        if self.mode == "save" and not path:
            raise ConfigError("rerun_path: required when rerun_mode is save")
        self.path = Path(path) if path else None
        self.stability_map = stability_map
        self.units = units
        self.series = series_table(units)
        self.frame = None
        if stability_map is not None:
            self.frame = rerun_map.MapFrame(view or default_view(stability_map), units)
        self._started_logged = False
        self.trail_points = int(trail_points)
        self.point_period_ns = int(point_period_s * 1e9)
        self.time_window_s = float(time_window_s)
        self.spawn_port = int(spawn_port)
        self.close_timeout_s = float(close_timeout_s)
        self.max_buffer_rows = int(max_buffer_rows)
        self.dropped_rows = 0
        self._healthy = True
        self._status = "off" if self.mode == "off" else "starting"
        self._error: str | None = None
        self._closed = False
        self._lock = threading.Lock()
        self._connected = self.mode == "save"   # temporal data flows only when True
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._reset_buffers()
        self._trail: deque = deque(maxlen=max(self.trail_points, 2))
        self._last_point_ns: int | None = None
        self._last_verdict: str | None = None
        self.rec = None
        if self.mode == "off":
            return
        import rerun as rr  # imported only when used
        self._rr = rr
        self.rec = rr.RecordingStream(application_id, recording_id=recording_id or uuid.uuid4().hex)
        try:
            if self.mode == "save":
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self.rec.save(self.path)
                self._status = f"rerun: saving to {self.path}"
            self.rec.send_blueprint(self.blueprint(), make_active=True, make_default=True)
            self._log_static()
        except (RuntimeError, OSError, ValueError) as exc:
            self._connected = False   # nothing would take the data: drop it instead of buffering it
            self._set_error(f"rerun: cannot {'save to ' + str(self.path) if self.mode == 'save' else 'start'}: "
                            f"{str(exc).splitlines()[0]}")
            return
        if self.mode in ("connect", "spawn"):
            self._thread = threading.Thread(target=self._connect_loop, name="rerun-connect", daemon=True)
            self._thread.start()

    # ------------------------------------------------------------------ status
    @property
    def healthy(self) -> bool:
        """False when data cannot reach its destination (no viewer, file error)."""
        return self._healthy

    @property
    def error(self) -> str | None:
        """The problem, one line (worth a WARN diagnostic), else None."""
        return self._error

    @property
    def status(self) -> str:
        """One line describing where the data goes (or why it does not)."""
        return self._status

    @property
    def enabled(self) -> bool:
        return self.rec is not None and not self._closed

    # ------------------------------------------------------------------ logging
    def log_evaluation(self, evaluation, receipt_ns: int) -> None:
        """Buffer one evaluation (cheap); :meth:`flush` sends the buffers."""
        if self.rec is None or self._closed:
            return
        if not self._connected:
            self.dropped_rows += 1
            return
        t = int(receipt_ns)
        speed, depth = evaluation.spindle_speed_rad_s, evaluation.depth_of_cut_m
        verdict = evaluation.verdict
        with self._lock:  # the node may flush from a timer thread
            self._times.append(t)
            for key, values in self._values.items():
                values.append(getattr(evaluation, self.series[key][0]))
            if (speed is not None and depth is not None and math.isfinite(speed) and math.isfinite(depth)
                    and (self._last_point_ns is None or verdict != self._last_verdict
                         or t - self._last_point_ns >= self.point_period_ns)):
                self._last_point_ns = t
                xy = self.frame.xy(speed, depth) if self.frame is not None else (speed, depth)
                self._trail.append(xy)
                self._points.append((t, xy, verdict, tuple(self._trail), speed, depth))
            self._last_verdict = verdict
            full = len(self._times) >= self.max_buffer_rows
        if full:
            self.flush()

    def log_warning(self, text: str, receipt_ns: int, level=WARN) -> None:
        """A warning sentence on ``cell/warnings``; level is a diagnostic level (int) or a Rerun level name."""
        if self.rec is None or self._closed:
            return
        if not self._connected:
            self.dropped_rows += 1
            return
        name = _TEXT_LEVEL.get(level, "WARN") if isinstance(level, int) else str(level).upper()
        with self._lock:
            self._texts.append((int(receipt_ns), str(text), name))

    def log_observed(self, points, receipt_ns: int) -> None:
        """The measured chatter onsets so far ((speed rad/s, depth m, frequency Hz), ...)
        on the map view (``map/observed``); never raises."""
        self._log_on_map(receipt_ns, lambda: rerun_map.log_observed(self.rec, self._rr, self.frame,
                                                                    points))

    def log_corrected_map(self, corrected, receipt_ns: int) -> None:
        """What the map correction made unstable beyond the drawn map (``map/corrected``,
        orange over it); never raises."""
        self._log_on_map(receipt_ns, lambda: self.rec.log(
            "map/corrected", self._rr.Image(rerun_map.corrected_overlay(self.stability_map, corrected,
                                                                        self.frame), draw_order=-4.0)))

    def _log_on_map(self, receipt_ns: int, log) -> None:
        if self.rec is None or self._closed or self.frame is None or not self._connected:
            return
        try:
            self.rec.set_time(TIMELINE, timestamp=np.datetime64(int(receipt_ns), "ns"))
            log()
        except Exception as exc:           # never let the viewer take the node down
            self._set_error(f"Rerun logging failed: {type(exc).__name__}: {exc}")

    def flush(self) -> None:
        """Send buffered rows with ``send_columns``; never raises."""
        if self.rec is None:
            return
        with self._lock:
            times, values, points, texts = self._times, self._values, self._points, self._texts
            self._reset_buffers()
        if not (times or points or texts):
            return
        rr = self._rr
        try:
            if not self._started_logged:
                # the start row is timed (at the first data): a static row would hide the others
                first = min([x[0] for x in texts] + times[:1] + [p[0] for p in points[:1]])
                texts = [(first, "chatter_monitor Rerun log started", "INFO")] + list(texts)
                self._started_logged = True
            if times:
                t = np.asarray(times, dtype=np.int64)
                for key, vals in values.items():
                    scale = self.series[key][1]
                    arr = np.array([np.nan if v is None else float(v) * scale for v in vals], dtype=float)
                    keep = np.isfinite(arr)
                    if not keep.any():
                        continue
                    self.rec.send_columns(
                        key, indexes=[rr.TimeColumn(TIMELINE, timestamp=t[keep].astype("datetime64[ns]"))],
                        columns=rr.Scalars.columns(scalars=arr[keep]))
            if points:
                pt = np.array([p[0] for p in points], dtype=np.int64).astype("datetime64[ns]")
                index = [rr.TimeColumn(TIMELINE, timestamp=pt)]
                self.rec.send_columns(
                    "map/operating_point", indexes=index,
                    columns=rr.Points2D.columns(
                        positions=np.array([p[1] for p in points], dtype=float),
                        colors=np.array([VERDICT_COLORS.get(p[2], (0, 0, 0, 255)) for p in points], dtype=np.uint8),
                        radii=np.full(len(points), -6.0, dtype=np.float32),
                        draw_order=np.full(len(points), 10.0, dtype=np.float32)))
                self.rec.send_columns(
                    "map/trail", indexes=index,
                    columns=rr.LineStrips2D.columns(
                        strips=[np.array(p[3], dtype=float) for p in points],
                        colors=np.tile(np.array(TRAIL_COLOR, dtype=np.uint8), (len(points), 1)),
                        radii=np.full(len(points), -1.5, dtype=np.float32),
                        draw_order=np.full(len(points), 9.0, dtype=np.float32)))
                u = self.units
                self.rec.send_columns(
                    "map/readout", indexes=index,
                    columns=rr.Points2D.columns(
                        positions=np.array([rerun_map.READOUT_POSITION] * len(points), dtype=float),
                        colors=np.array([VERDICT_COLORS.get(p[2], (0, 0, 0, 255)) for p in points], dtype=np.uint8),
                        labels=[f"now: {p[2]}, {u.speed_text(p[4])}, {u.depth_text(p[5])}" for p in points],
                        radii=np.zeros(len(points), dtype=np.float32)))
            if texts:
                self.rec.send_columns(
                    "cell/warnings",
                    indexes=[rr.TimeColumn(TIMELINE, timestamp=np.array([x[0] for x in texts], dtype=np.int64)
                                           .astype("datetime64[ns]"))],
                    columns=rr.TextLog.columns(text=[x[1] for x in texts], level=[x[2] for x in texts]))
        except Exception as exc:  # the SDK raises RuntimeError/ValueError on sink or data problems
            if self.mode == "save":
                self._connected = False   # a file sink does not recover: stop buffering
            self._set_error(f"rerun: logging failed: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}")

    def close(self) -> None:
        """Flush and disconnect; idempotent; returns within about ``close_timeout_s`` even with no viewer.

        In save mode the .rrd is complete (footer written) afterwards.
        """
        if self._closed or self.rec is None:
            self._closed = True
            return
        self.flush()
        self._closed = True
        self._stop.set()
        rec = self.rec

        def finish():
            try:
                rec.flush(timeout_sec=self.close_timeout_s)
            except Exception:
                pass
            try:
                rec.disconnect()
            except Exception:
                pass

        worker = threading.Thread(target=finish, name="rerun-close", daemon=True)
        worker.start()
        worker.join(self.close_timeout_s * 2 + 0.5)
        if worker.is_alive():
            self._set_error(f"rerun: viewer at {self.url} did not take the last data within "
                            f"{self.close_timeout_s * 2:.0f} s; it was dropped")
            # rerun's own atexit handler would flush again, without a timeout: a peer that
            # accepts the connection and never reads (a hung viewer, a wrong port behind a
            # proxy) then held the process after SIGINT until the peer went away (a
            # blackhole peer: killed 90 s later); the data is dropped already
            try:
                import rerun as rr
                rr.unregister_shutdown()
            except Exception:
                pass
        if self._thread is not None:
            self._thread.join(0.5)

    def __enter__(self) -> "RerunRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ layout
    def blueprint(self):
        """Map view on the left (zoomed on the picture's range); speed, depth and margin
        plots and the warning log on the right."""
        import rerun.blueprint as rrb
        u = self.units
        map_kw = {}
        if self.frame is not None:
            xr, yr = self.frame.bounds()
            map_kw["visual_bounds"] = rrb.VisualBounds2D(x_range=xr, y_range=yr)
        window = rrb.VisibleTimeRange(TIMELINE,
                                      start=rrb.TimeRangeBoundary.cursor_relative(seconds=-self.time_window_s),
                                      end=rrb.TimeRangeBoundary.cursor_relative())
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial2DView(origin="map", name=f"Stability map: spindle speed ({u.speed_symbol}) "
                                                     f"x depth of cut ({u.depth_symbol})", **map_kw),
                rrb.Vertical(
                    rrb.TimeSeriesView(origin="cell/spindle", name=f"Spindle speed ({u.speed_symbol})",
                                       time_ranges=window),
                    rrb.TimeSeriesView(origin="cell/cut", name=f"Depth of cut and limit depth ({u.depth_symbol})",
                                       time_ranges=window),
                    rrb.TimeSeriesView(origin="cell/stability", name="Margins (fraction) and level",
                                       time_ranges=window),
                    rrb.TextLogView(origin="cell/warnings", name="Warnings"),
                    row_shares=[2, 2, 2, 3],
                ),
                *([rerun_vibration.views()] if self.vibration else []),
                column_shares=[3, 2, 2] if self.vibration else [3, 2],
            ),
            # room for the views: side panels collapsed (one click opens them), time controls kept
            rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
            rrb.TimePanel(state="collapsed"),
        )

    def _log_static(self) -> None:
        rr = self._rr
        for key, (_, _, name, color) in self.series.items():
            self.rec.log(key, rr.SeriesLines(names=name, colors=[color]), static=True)
        if self.stability_map is not None:
            rerun_map.log_static_map(self.rec, rr, self.stability_map, self.frame)

    # ------------------------------------------------------------------ internals
    def _reset_buffers(self) -> None:
        self._times: list[int] = []
        self._values: dict[str, list] = {key: [] for key in self.series}
        self._points: list = []
        self._texts: list = []

    def _set_error(self, text: str) -> None:
        self._healthy = False
        self._error = text
        self._status = text

    def _set_ok(self, text: str) -> None:
        self._healthy = True
        self._error = None
        self._status = text

    def _connect_loop(self) -> None:
        """Background: spawn/probe/connect, then keep probing so ``status`` stays true."""
        rr = self._rr
        if self.mode == "spawn":
            viewer = _find_viewer()
            if viewer is None:
                self._set_error("rerun: cannot spawn a viewer: no 'rerun' executable on PATH "
                                "(use rerun_mode save or connect)")
                return
            if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                         or os.environ.get("WAYLAND_DISPLAY")):
                self._set_error("rerun: cannot spawn a viewer: no display (DISPLAY/WAYLAND_DISPLAY unset); "
                                "use rerun_mode save or connect")
                return
            try:
                rr.spawn(port=self.spawn_port, connect=False, executable_path=viewer)
            except Exception as exc:
                self._set_error(f"rerun: cannot spawn a viewer: {str(exc).splitlines()[0]}")
                return
        reported = False
        while not self._stop.is_set():
            reason = _probe(self.url, timeout_s=1.0)
            if reason is None and not self._connected:
                try:
                    self.rec.connect_grpc(self.url)
                except Exception as exc:
                    self._set_error(f"rerun: cannot connect to {self.url}: {str(exc).splitlines()[0]}")
                else:
                    self._connected = True
                    self._set_ok(f"rerun: streaming to {self.url}")
            elif reason is None:
                # the port answers, but does the viewer take the data?  A peer that accepts
                # the connection and never reads (a hung viewer) passes the probe
                try:
                    self.rec.flush(timeout_sec=FLUSH_PROBE_S)
                except Exception:
                    self._set_error(f"rerun: viewer at {self.url} accepts the connection but does "
                                    f"not take the data (a flush waited {FLUSH_PROBE_S:g} s); data "
                                    f"may be dropped")
                else:
                    if not self._healthy:
                        self._set_ok(f"rerun: streaming to {self.url}")
            elif not self._connected:
                self._set_error(f"rerun: no viewer at {self.url} ({reason}); dropping data until one is reachable")
            elif not reported or self._healthy:
                self._set_error(f"rerun: viewer at {self.url} unreachable ({reason}); data may be dropped")
            reported = True
            self._stop.wait(2.0)


_nice_ticks = rerun_map.nice_ticks   # (kept for callers of the old name)
