"""Rerun logging of the vibration analysis (issue 9), beside the map view.

Entities (timeline ``receipt_time``, integer ns, as :mod:`.rerun_log`):

- ``vibration/spectrum/psd``: the last spectrum (Welch, comb-free bins) as a line,
  x = frequency in kHz, y = dB above the noise floor (so the threshold is a
  horizontal line at ``threshold_db``); ``vibration/spectrum/floor`` (0 dB)
  and ``vibration/spectrum/threshold`` lines; ``vibration/spectrum/tooth_passing``
  vertical markers at the tooth-passing harmonics, ``vibration/spectrum/predicted``
  at the map's predicted chatter frequencies, ``vibration/spectrum/peak`` the
  measured line (red when chatter is decided);
- scalar series ``vibration/indicator/value_db`` and ``vibration/indicator/threshold_db``
  (and ``release_db``), ``vibration/indicator/chatter`` (0/1);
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
Y_MIN_DB, Y_MAX_DB = -10.0, 80.0


def views():
    """The blueprint panel for ``vibration/``: spectrum on top of the indicator."""
    import rerun.blueprint as rrb
    return rrb.Vertical(
        rrb.Spatial2DView(origin=SPECTRUM, name="Vibration spectrum: kHz vs dB over the floor "
                                                "(tooth passing grey, predicted chatter blue)"),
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
        self.rows = 0

    @property
    def enabled(self) -> bool:
        r = self.recorder
        return r is not None and getattr(r, "rec", None) is not None and r.enabled \
            and getattr(r, "_connected", False)

    def _static(self, rr) -> None:
        rec = self.recorder.rec
        for key, name, color in (("value_db", "indicator (dB over the floor)", (30, 110, 220, 255)),
                                 ("threshold_db", "threshold", (220, 30, 30, 255)),
                                 ("release_db", "release", (245, 130, 0, 255)),
                                 ("chatter", "chatter decided (0/1)", (120, 120, 120, 255))):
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

    @staticmethod
    def _log_spectrum(rr, rec, sp, det) -> None:
        f_khz = sp.freqs_hz / 1e3
        with np.errstate(divide="ignore", invalid="ignore"):
            db = 10 * np.log10(np.maximum(sp.psd, 1e-300) / sp.floor)
        db = np.clip(np.where(np.isfinite(db), db, Y_MIN_DB), Y_MIN_DB, Y_MAX_DB)
        free = ~sp.comb
        # the comb bins drawn faint (what the detector ignores), the free bins strong
        rec.log(f"{SPECTRUM}/psd", rr.LineStrips2D(
            [np.column_stack([f_khz, np.where(free, db, np.nan)])], colors=[(30, 110, 220, 255)],
            radii=[0.004]))
        rec.log(f"{SPECTRUM}/synchronous", rr.LineStrips2D(
            [np.column_stack([f_khz, np.where(sp.comb, db, np.nan)])], colors=[(170, 170, 170, 255)],
            radii=[0.003]))
        top = float(f_khz[-1])
        rec.log(f"{SPECTRUM}/floor", rr.LineStrips2D([[[0.0, 0.0], [top, 0.0]]],
                                                       colors=[(90, 90, 90, 255)]))
        rec.log(f"{SPECTRUM}/threshold", rr.LineStrips2D(
            [[[0.0, det.threshold_db], [top, det.threshold_db]]], colors=[(220, 30, 30, 255)],
            labels=[f"threshold {det.threshold_db:g} dB"]))
        th = [h / 1e3 for h in sp.tooth_harmonics_hz]
        rec.log(f"{SPECTRUM}/tooth_passing", rr.LineStrips2D(
            [[[x, Y_MIN_DB], [x, Y_MAX_DB]] for x in th] or [[[0.0, 0.0], [0.0, 0.0]]],
            colors=[(120, 120, 120, 255)], radii=[0.002]))
        pred = [p / 1e3 for p in sp.predicted_hz]
        rec.log(f"{SPECTRUM}/predicted", rr.LineStrips2D(
            [[[x, Y_MIN_DB], [x, Y_MAX_DB]] for x in pred] or [[[0.0, 0.0], [0.0, 0.0]]],
            colors=[(40, 90, 240, 255)], radii=[0.004],
            labels=[f"predicted {p * 1e3:.0f} Hz" for p in pred] or None))
        if sp.peak_hz is not None and sp.indicator_db is not None and math.isfinite(sp.indicator_db):
            rec.log(f"{SPECTRUM}/peak", rr.Points2D(
                [[sp.peak_hz / 1e3, min(sp.indicator_db, Y_MAX_DB)]],
                colors=[(220, 30, 30, 255) if det.chatter else (245, 130, 0, 255)], radii=[0.05],
                labels=[f"{sp.peak_hz:.0f} Hz, {sp.indicator_db:.0f} dB"]))


__all__ = ["VibrationRerun", "views", "SPECTRUM", "INDICATOR", "EVENTS"]
