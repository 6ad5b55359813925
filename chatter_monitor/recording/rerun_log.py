"""Rerun logging of the stability map, the operating point and the margins.

Plot frame of the map view (Rerun 2-D views have y pointing down and no axis
ticks of their own): x = spindle speed in krad/s, y = -(depth of cut in mm),
so deeper cuts are drawn higher.  The axes, tick labels and units are drawn
as static entities; the operating point's label carries its real values.

Entities (timeline ``receipt_time``: the message receipt time, integer ns):

- static ``map/unstable`` (filled unstable intervals: one thick vertical line
  per grid speed and interval), ``map/lobes/<kind>_<j>``, ``map/threshold``,
  ``map/axes``, ``map/ticks``, ``map/title``;
- temporal ``map/operating_point`` (coloured by verdict), ``map/trail``,
  scalar series ``cell/spindle/speed_rad_s``,
  ``cell/spindle/recommended_speed_rad_s``, ``cell/cut/depth_m``,
  ``cell/cut/limit_depth_m``, ``cell/stability/depth_margin``,
  ``cell/stability/threshold_margin``, ``cell/stability/level``, and the text
  log ``cell/warnings``.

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
from chatter_monitor.monitor.evaluation import (ABOVE_THRESHOLD, CHATTER, ERROR, INVALID_INPUT, NEAR_LIMIT, NEAR_THRESHOLD, OK,
                          STABLE, STALE, STALE_INPUT, WARN)

MODES = ("off", "spawn", "connect", "save")
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
TIMELINE = "receipt_time"

VERDICT_COLORS = {
    STABLE: (40, 170, 60, 255), NEAR_LIMIT: (230, 190, 0, 255), CHATTER: (220, 30, 30, 255),
    NEAR_THRESHOLD: (245, 130, 0, 255), ABOVE_THRESHOLD: (190, 0, 190, 255),
    STALE_INPUT: (140, 140, 140, 255), INVALID_INPUT: (60, 60, 60, 255),
}
_TEXT_LEVEL = {OK: "INFO", WARN: "WARN", ERROR: "ERROR", STALE: "WARN"}

#: scalar series: entity path -> (Evaluation field, scale to plotted unit, legend name)
SERIES = {
    "cell/spindle/speed_rad_s": ("spindle_speed_rad_s", 1.0, "spindle speed (rad/s)"),
    "cell/spindle/recommended_speed_rad_s": ("recommended_spindle_speed_rad_s", 1.0,
                                             "recommended speed (rad/s)"),
    "cell/cut/depth_m": ("depth_of_cut_m", 1.0, "depth of cut (m)"),
    "cell/cut/limit_depth_m": ("limit_depth_m", 1.0, "limit depth (m)"),
    "cell/stability/depth_margin": ("depth_margin", 1.0, "depth margin (fraction)"),
    "cell/stability/threshold_margin": ("threshold_margin", 1.0, "threshold margin (fraction)"),
    "cell/stability/level": ("level", 1.0, "diagnostic level (0 OK, 1 WARN, 2 ERROR, 3 STALE)"),
}
_SERIES_COLORS = {
    "cell/spindle/speed_rad_s": (30, 110, 220, 255), "cell/spindle/recommended_speed_rad_s": (40, 170, 60, 255),
    "cell/cut/depth_m": (30, 110, 220, 255), "cell/cut/limit_depth_m": (220, 30, 30, 255),
    "cell/stability/depth_margin": (30, 110, 220, 255), "cell/stability/threshold_margin": (245, 130, 0, 255),
    "cell/stability/level": (120, 120, 120, 255),
}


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


class RerunRecorder:
    """Log evaluations to Rerun through a dedicated ``rr.RecordingStream`` (never the global one).

    ``mode``: 'off' (no-op), 'spawn' (start a local viewer), 'connect' (stream to
    ``url``, default :data:`DEFAULT_URL`), 'save' (write ``path`` .rrd).
    """

    def __init__(self, mode, *, url: str | None = None, path: str | os.PathLike | None = None,
                 application_id: str = "chatter_monitor", recording_id: str | None = None,
                 stability_map=None, trail_points: int = 40, point_period_s: float = 0.05,
                 time_window_s: float = 30.0, spawn_port: int = 9876, close_timeout_s: float = 2.0,
                 max_buffer_rows: int = 2000):
        self.mode = normalise_mode(mode)
        self.url = url or (f"rerun+http://127.0.0.1:{spawn_port}/proxy" if self.mode == "spawn" else DEFAULT_URL)
        if self.mode == "connect" and urlparse(self.url).scheme not in ("rerun", "rerun+http", "rerun+https"):
            raise ConfigError(f"rerun_url: {self.url!r} must start with rerun+http://, rerun+https:// or rerun://")
        if self.mode == "save" and not path:
            raise ConfigError("rerun_path: required when rerun_mode is save")
        self.path = Path(path) if path else None
        self.stability_map = stability_map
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
                values.append(getattr(evaluation, SERIES[key][0]))
            if (speed is not None and depth is not None and math.isfinite(speed) and math.isfinite(depth)
                    and (self._last_point_ns is None or verdict != self._last_verdict
                         or t - self._last_point_ns >= self.point_period_ns)):
                self._last_point_ns = t
                xy = (speed / 1000.0, -depth * 1000.0)
                self._trail.append(xy)
                self._points.append((t, xy, verdict, tuple(self._trail)))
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
            if times:
                t = np.asarray(times, dtype=np.int64)
                for key, vals in values.items():
                    arr = np.array([np.nan if v is None else float(v) for v in vals], dtype=float)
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
                        labels=[f"{p[2]}: {p[1][0]:.3f} krad/s, {-p[1][1]:.3f} mm" for p in points]))
                self.rec.send_columns(
                    "map/trail", indexes=index,
                    columns=rr.LineStrips2D.columns(strips=[np.array(p[3], dtype=float) for p in points]))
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
        if self._thread is not None:
            self._thread.join(0.5)

    def __enter__(self) -> "RerunRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ layout
    def blueprint(self):
        """Map view on the left; speed, depth and margin plots and the warning log on the right."""
        import rerun.blueprint as rrb
        window = rrb.VisibleTimeRange(TIMELINE,
                                      start=rrb.TimeRangeBoundary.cursor_relative(seconds=-self.time_window_s),
                                      end=rrb.TimeRangeBoundary.cursor_relative())
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial2DView(origin="map", name="Stability map: x speed (krad/s), y depth (mm, up)"),
                rrb.Vertical(
                    rrb.TimeSeriesView(origin="cell/spindle", name="Spindle speed (rad/s)", time_ranges=window),
                    rrb.TimeSeriesView(origin="cell/cut", name="Depth of cut and limit depth (m)",
                                       time_ranges=window),
                    rrb.TimeSeriesView(origin="cell/stability", name="Margins (fraction) and level",
                                       time_ranges=window),
                    rrb.TextLogView(origin="cell/warnings", name="Warnings"),
                    row_shares=[2, 2, 2, 1],
                ),
                column_shares=[3, 2],
            ),
            collapse_panels=False,
        )

    def _log_static(self) -> None:
        rr = self._rr
        for key, (_, _, name) in SERIES.items():
            self.rec.log(key, rr.SeriesLines(names=name, colors=[_SERIES_COLORS[key]]), static=True)
        self.rec.log("cell/warnings", rr.TextLog("chatter_monitor Rerun log started", level="INFO"), static=True)
        m = self.stability_map
        if m is None:
            return
        s0, s1 = (v / 1000.0 for v in m.speed_range)
        dmax = m.depth_max * 1000.0
        # filled unstable regions: a vertical bar per grid speed and interval, as wide as the grid step
        speeds_k = m.speeds / 1000.0
        step = np.diff(speeds_k)
        width = np.concatenate([step[:1], np.minimum(step[:-1], step[1:]), step[-1:]]) if step.size > 1 else step
        strips, radii = [], []
        for i, iv in enumerate(m.intervals):
            for lo, hi in iv:
                strips.append([[speeds_k[i], -lo * 1000.0], [speeds_k[i], -hi * 1000.0]])
                radii.append(width[min(i, width.size - 1)] * 0.5)
        if strips:
            self.rec.log("map/unstable", rr.LineStrips2D(strips, radii=radii, colors=[(250, 170, 170, 255)],
                                                         draw_order=1.0), static=True)
        for c in m.lobes:
            pts = np.column_stack([np.asarray(c.speeds_rad_s, float) / 1000.0,
                                   -np.asarray(c.depths_m, float) * 1000.0])
            pts = pts[np.all(np.isfinite(pts), axis=1)]
            if len(pts) < 2:
                continue
            color = (160, 0, 0, 255) if c.kind == "lobe" else (120, 0, 160, 255)
            self.rec.log(f"map/lobes/{c.kind}_{c.index}",
                         rr.LineStrips2D([pts], colors=[color], radii=[-1.5], draw_order=2.0,
                                         labels=[f"{c.kind} {c.index}"], show_labels=False), static=True)
        if m.system_threshold is not None and math.isfinite(m.system_threshold):
            x = m.system_threshold / 1000.0
            self.rec.log("map/threshold", rr.LineStrips2D(
                [[[x, 0.0], [x, -dmax]]], colors=[(245, 130, 0, 255)], radii=[-2.0], draw_order=3.0,
                labels=[f"instability threshold {m.system_threshold:.0f} rad/s"], show_labels=True), static=True)
        # axes with ticks and unit labels (2-D views draw none)
        self.rec.log("map/axes", rr.LineStrips2D([[[s0, -dmax], [s0, 0.0], [s1, 0.0]]],
                                                 colors=[(90, 90, 90, 255)], radii=[-1.0], draw_order=0.5),
                     static=True)
        xt = _nice_ticks(s0, s1)
        yt = _nice_ticks(0.0, dmax)
        tick_pos = [[x, 0.0] for x in xt] + [[s0, -y] for y in yt]
        tick_lab = [f"{x:g}" for x in xt] + [f"{y:g}" for y in yt]
        self.rec.log("map/ticks", rr.Points2D(tick_pos, labels=tick_lab, show_labels=True, radii=[-2.0],
                                              colors=[(90, 90, 90, 255)]), static=True)
        self.rec.log("map/title", rr.Points2D(
            [[(s0 + s1) / 2, dmax * 0.06], [s0, -dmax * 1.04]],
            labels=["spindle speed (krad/s)", "depth of cut (mm)"], show_labels=True, radii=[0.0],
            colors=[(0, 0, 0, 0)]), static=True)

    # ------------------------------------------------------------------ internals
    def _reset_buffers(self) -> None:
        self._times: list[int] = []
        self._values: dict[str, list] = {key: [] for key in SERIES}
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
                if not self._healthy:
                    self._set_ok(f"rerun: streaming to {self.url}")
            elif not self._connected:
                self._set_error(f"rerun: no viewer at {self.url} ({reason}); dropping data until one is reachable")
            elif not reported or self._healthy:
                self._set_error(f"rerun: viewer at {self.url} unreachable ({reason}); data may be dropped")
            reported = True
            self._stop.wait(2.0)


def _nice_ticks(lo: float, hi: float, count: int = 6) -> list[float]:
    """About ``count`` round tick values covering [lo, hi]."""
    span = hi - lo
    if not (span > 0 and math.isfinite(span)):
        return [lo]
    raw = span / count
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step) * step
    return [round(first + k * step, 10) for k in range(int((hi - first) / step + 1e-9) + 1)]
