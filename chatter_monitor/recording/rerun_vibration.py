"""Rerun logging of the vibration analysis (issue 9), beside the map view.

Entities (timeline ``receipt_time``, integer ns, as :mod:`.rerun_log`):

- ``vibration/spectrum/...``: the last spectrum drawn in a fixed plot frame of
  ``SPECTRUM_WIDTH`` x ``SPECTRUM_HEIGHT`` units (Rerun's 2-D view keeps a 1:1
  aspect and draws y down, so 0-9 kHz by -10-70 dB in their own units would be
  a thin, upside-down strip -- the map view has the same frame, see
  :mod:`.rerun_map`): x = frequency (kHz tick labels), y = power over the noise
  in the detector's reference bandwidth (25 Hz), dB, up -- the indicator's
  unit, so the threshold is a horizontal line at ``threshold_db``.  ``psd``
  (blue: what the indicator reads, the spectrum with the spindle harmonics removed,
  where no harmonic's leftover claims the bin) and ``synchronous`` (grey: the
  spectrum as measured in the comb's bins, the forced lines), ``floor`` (the
  noise per bin, at -10 log10(T x 25 Hz)), ``threshold`` (red),
  ``tooth_passing`` (grey verticals), ``predicted`` (the map's chatter
  frequencies, blue verticals, labelled), ``peak`` (the measured line, red when
  chatter is decided); static ``frame``, ``ticks``, ``tick_labels`` and
  ``axis_titles`` outside the frame;
- scalar series ``vibration/indicator/value_db`` and ``vibration/indicator/threshold_db``
  (and ``release_db``), ``vibration/indicator/chatter`` (0/1) and, for an even number
  of teeth, ``vibration/indicator/half_tooth_rise_db`` (the period-doubling watch);
- text log ``vibration/events`` (onsets, clears, gaps).

The spectrum is decimated to ``spectrum_period_s`` (5 Hz by default); the
scalars follow every analysis.  Everything goes through the
:class:`~chatter_monitor.recording.rerun_log.RerunRecorder`'s own stream and
is dropped while it has no sink, like its other data.  No rclpy here.
"""

from __future__ import annotations

import math

import numpy as np

SPECTRUM = "vibration/spectrum"
INDICATOR = "vibration/indicator"
EVENTS = "vibration/events"
TIMELINE = "receipt_time"
Y_MIN_DB, Y_MAX_DB = -10.0, 70.0
#: the spectrum's plot frame (Rerun units, y down) and the visible margins around it
SPECTRUM_WIDTH, SPECTRUM_HEIGHT = 1000.0, 620.0
MARGIN_LEFT, MARGIN_RIGHT, MARGIN_TOP, MARGIN_BOTTOM = 110.0, 40.0, 70.0, 120.0
FRAME_COLOR = (60, 60, 60, 255)
PSD_COLOR = (30, 110, 220, 255)
COMB_COLOR = (170, 170, 170, 255)
THRESHOLD_COLOR = (220, 30, 30, 255)
PREDICTED_COLOR = (40, 90, 240, 255)


def spectrum_bounds() -> tuple[list[float], list[float]]:
    """x and y ranges of the spectrum view's visual bounds (frame plus label margins)."""
    return ([-MARGIN_LEFT, SPECTRUM_WIDTH + MARGIN_RIGHT],
            [-MARGIN_TOP, SPECTRUM_HEIGHT + MARGIN_BOTTOM])


def y_of_db(db):
    """Plot y (down) of a level in dB, clipped to the frame."""
    d = np.clip(np.asarray(db, dtype=float), Y_MIN_DB, Y_MAX_DB)
    return SPECTRUM_HEIGHT * (Y_MAX_DB - d) / (Y_MAX_DB - Y_MIN_DB)


def x_of_hz(f_hz, f_top_hz: float):
    """Plot x of a frequency, 0 .. ``f_top_hz`` across the frame."""
    return SPECTRUM_WIDTH * np.asarray(f_hz, dtype=float) / f_top_hz


def views():
    """The blueprint panel for ``vibration/``: spectrum on top of the indicator."""
    import rerun.blueprint as rrb
    xr, yr = spectrum_bounds()
    return rrb.Vertical(
        rrb.Spatial2DView(origin=SPECTRUM, name="Vibration spectrum: frequency (kHz) x dB over the "
                                                "noise in 25 Hz (tooth passing grey, predicted chatter blue)",
                          visual_bounds=rrb.VisualBounds2D(x_range=xr, y_range=yr)),
        rrb.TimeSeriesView(origin=INDICATOR, name="Chatter indicator and threshold (dB)"),
        rrb.TextLogView(origin=EVENTS, name="Vibration events"),
        row_shares=[3, 2, 1])


class VibrationRerun:
    """Logs :class:`~chatter_monitor.detection.detector.Spectrum` and
    :class:`~chatter_monitor.detection.detector.Detection` to a RerunRecorder's stream."""

    def __init__(self, recorder, *, spectrum_period_s: float = 0.2):
        self.recorder = recorder
        self.period_ns = int(spectrum_period_s * 1e9)
        self._last_spectrum_ns: int | None = None
        self._static_done = False
        self._axes_for: float | None = None      # the top frequency the axes were drawn for
        self.rows = 0

    @property
    def enabled(self) -> bool:
        r = self.recorder
        return r is not None and getattr(r, "rec", None) is not None and r.enabled \
            and getattr(r, "_connected", False)

    def _static(self, rr) -> None:
        rec = self.recorder.rec
        for key, name, color in (("value_db", "indicator (dB over the noise in 25 Hz)", (30, 110, 220, 255)),
                                 ("threshold_db", "threshold", (220, 30, 30, 255)),
                                 ("release_db", "release", (245, 130, 0, 255)),
                                 ("chatter", "chatter decided (0/1)", (120, 120, 120, 255)),
                                 ("half_tooth_rise_db", "half-tooth rise (dB over the stable cut's "
                                  "level; period doubling from 10)", (150, 0, 170, 255))):
            rec.log(f"{INDICATOR}/{key}", rr.SeriesLines(names=name, colors=[color]), static=True)
        self._static_done = True

    def log(self, detection, spectrum, receipt_ns: int) -> None:
        """One analysis (``spectrum`` may be None); never raises."""
        if not self.enabled or detection is None:
            return
        try:
            import rerun as rr
            rec = self.recorder.rec
            if not self._static_done:
                self._static(rr)
            rec.set_time(TIMELINE, timestamp=np.datetime64(int(receipt_ns), "ns"))
            if detection.indicator_db is not None:
                rec.log(f"{INDICATOR}/value_db", rr.Scalars(detection.indicator_db))
            rec.log(f"{INDICATOR}/threshold_db", rr.Scalars(detection.threshold_db))
            rec.log(f"{INDICATOR}/release_db", rr.Scalars(detection.release_db))
            rec.log(f"{INDICATOR}/chatter", rr.Scalars(1.0 if detection.chatter else 0.0))
            if detection.flip_rise_db is not None:
                rec.log(f"{INDICATOR}/half_tooth_rise_db", rr.Scalars(detection.flip_rise_db))
            self.rows += 1
            if spectrum is not None and (self._last_spectrum_ns is None
                                         or receipt_ns - self._last_spectrum_ns >= self.period_ns):
                self._last_spectrum_ns = receipt_ns
                self._log_spectrum(rr, rec, spectrum, detection)
        except Exception:            # a viewer problem never reaches the monitor
            pass

    def log_event(self, text: str, receipt_ns: int, level: str = "WARN") -> None:
        if not self.enabled:
            return
        try:
            import rerun as rr
            rec = self.recorder.rec
            rec.set_time(TIMELINE, timestamp=np.datetime64(int(receipt_ns), "ns"))
            rec.log(EVENTS, rr.TextLog(text, level=level))
        except Exception:
            pass

    def _log_axes(self, rr, rec, f_top_hz: float) -> None:
        """Frame, ticks, tick labels and axis titles (static; again if the band changes)."""
        from chatter_monitor.recording import palette
        from chatter_monitor.recording.rerun_map import GRID_LABEL_REACH, LABEL_COLOR, nice_ticks
        w, h = SPECTRUM_WIDTH, SPECTRUM_HEIGHT
        rec.log(f"{SPECTRUM}/frame", rr.LineStrips2D([[[0, 0], [w, 0], [w, h], [0, h], [0, 0]]],
                                                     colors=[FRAME_COLOR], radii=[-1.5], draw_order=4.0),
                static=True)
        marks, pos, labels = [], [], []
        for t in nice_ticks(0.0, f_top_hz / 1e3, 8):
            x = float(x_of_hz(t * 1e3, f_top_hz))
            marks.append([[x, h], [x, h + 10]])
            pos.append([x, h + 26])
            labels.append(f"{t:g}")
        grid = []
        for t in nice_ticks(Y_MIN_DB, Y_MAX_DB, 8):
            y = float(y_of_db(t))
            # (the tick runs out under its label, and on across the frame as a gridline:
            # Rerun draws the label below its anchor, rerun_map.GRID_LABEL_REACH)
            marks.append([[0, y], [-GRID_LABEL_REACH, y]])
            pos.append([-50, y])
            labels.append(f"{t:g}")
            if 0 < y < h:
                grid.append([[0, y], [w, y]])
        rec.log(f"{SPECTRUM}/ticks", rr.LineStrips2D(marks, colors=[FRAME_COLOR], radii=[-1.0]), static=True)
        if grid:   # under the tooth-passing lines and the spectrum
            rec.log(f"{SPECTRUM}/grid", rr.LineStrips2D(grid, colors=[palette.GRID], radii=[-1.0],
                                                        draw_order=-2.0), static=True)
        rec.log(f"{SPECTRUM}/tick_labels", rr.Points2D(pos, labels=labels, show_labels=True, radii=[0.0],
                                                       colors=[LABEL_COLOR]), static=True)
        rec.log(f"{SPECTRUM}/axis_titles", rr.Points2D(
            [[w / 2, h + 70], [0.2 * w, -30]], radii=[0.0], show_labels=True,
            labels=["frequency (kHz)", "dB over the noise in 25 Hz (up)"], colors=[LABEL_COLOR]),
            static=True)
        self._axes_for = f_top_hz

    def _log_spectrum(self, rr, rec, sp, det) -> None:
        f_top = float(sp.freqs_hz[-1])
        if self._axes_for != f_top:
            self._log_axes(rr, rec, f_top)
        x = x_of_hz(sp.freqs_hz, f_top)
        def db_of(psd, floor):
            with np.errstate(divide="ignore", invalid="ignore"):
                db = 10 * np.log10(np.maximum(psd, 1e-300) / floor) - sp.reference_db
            return np.where(np.isfinite(db), db, Y_MIN_DB)
        y = y_of_db(db_of(sp.psd, sp.floor))
        # what the indicator reads: the spectrum with the harmonics removed, where free
        if sp.lines_psd is not None:
            y_lines, free = y_of_db(db_of(sp.lines_psd, sp.lines_floor)), sp.lines_free
        else:
            y_lines, free = y, ~sp.comb
        w, h = SPECTRUM_WIDTH, SPECTRUM_HEIGHT
        # the forced lines (the comb's bins of the spectrum as measured) faint, what the
        # detector listens to strong
        rec.log(f"{SPECTRUM}/psd", rr.LineStrips2D(
            [np.column_stack([x, np.where(free, y_lines, np.nan)])], colors=[PSD_COLOR], radii=[-1.2]))
        rec.log(f"{SPECTRUM}/synchronous", rr.LineStrips2D(
            [np.column_stack([x, np.where(sp.comb, y, np.nan)])], colors=[COMB_COLOR], radii=[-1.0]))
        floor_y = float(y_of_db(-sp.reference_db))
        rec.log(f"{SPECTRUM}/floor", rr.LineStrips2D([[[0.0, floor_y], [w, floor_y]]],
                                                       colors=[FRAME_COLOR], radii=[-1.0]))
        thr_y = float(y_of_db(det.threshold_db))
        rec.log(f"{SPECTRUM}/threshold", rr.LineStrips2D(
            [[[0.0, thr_y], [w, thr_y]]], colors=[THRESHOLD_COLOR], radii=[-1.5], draw_order=3.0,
            labels=[f"threshold {det.threshold_db:g} dB"], show_labels=True))
        th = [float(v) for v in x_of_hz(sp.tooth_harmonics_hz, f_top) if 0 <= v <= w]
        rec.log(f"{SPECTRUM}/tooth_passing", rr.LineStrips2D(
            [[[v, 0.0], [v, h]] for v in th] or [[[0.0, h], [0.0, h]]],
            colors=[COMB_COLOR], radii=[-1.0], draw_order=-1.0))
        pred = [(float(v), p) for v, p in zip(x_of_hz(sp.predicted_hz, f_top), sp.predicted_hz)
                if 0 <= v <= w]
        rec.log(f"{SPECTRUM}/predicted", rr.LineStrips2D(
            [[[v, 0.0], [v, h]] for v, _ in pred] or [[[0.0, h], [0.0, h]]],
            colors=[PREDICTED_COLOR], radii=[-1.2], draw_order=-0.5,
            labels=[f"predicted {p:.0f} Hz" for _, p in pred] or None))
        if sp.peak_hz is not None and sp.indicator_db is not None and math.isfinite(sp.indicator_db):
            rec.log(f"{SPECTRUM}/peak", rr.Points2D(
                [[float(x_of_hz(sp.peak_hz, f_top)), float(y_of_db(sp.indicator_db))]],
                colors=[THRESHOLD_COLOR if det.chatter else (245, 130, 0, 255)], radii=[-6.0],
                draw_order=5.0, labels=[f"{sp.peak_hz:.0f} Hz, {sp.indicator_db:.0f} dB"],
                show_labels=True))


__all__ = ["VibrationRerun", "views", "spectrum_bounds", "x_of_hz", "y_of_db", "SPECTRUM", "INDICATOR",
           "EVENTS"]
