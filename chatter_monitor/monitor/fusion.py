"""Fusion of the measured signal with the model's verdict (no ROS).

The :class:`~chatter_monitor.monitor.evaluator.Evaluator` says what the map
predicts at the commanded speed and depth; the
:class:`~chatter_monitor.detection.detector.ChatterDetector` says what the
vibration signal shows.  :class:`Fusion` combines them:

``chatter_detected`` (ERROR)
    the signal shows chatter -- whatever the model says.  The published
    evaluation becomes this verdict, with a one-sentence message: what was
    measured, at which frequency, what the model said, what to do.
``invalid_input`` (ERROR)
    the signal's lines are the harmonics of 9.55 times the speed reading or of a
    9.55th of it, not of the reading (``Detection.speed_slip_factor``): the speed
    topic is in the other unit than ``speed_unit`` says, so the map's verdict at
    that speed means nothing; the message names the setting
    (:meth:`~chatter_monitor.monitor.plausibility.UnitCheck.signal_slip`).
``model_mismatch`` (a flag, with its kind)
    ``chatter_measured_where_map_stable``: measured chatter where the map
    says stable (``stable`` / ``near_limit`` / ``near_threshold``), at once
    and for the whole chatter episode (judged when the episode is decided: a
    chatter ringing down after the depth was reduced is no mismatch);
    ``clean_signal_inside_predicted_lobe``: a clean signal (a decision, not a
    wait for data) while the map says ``chatter`` with the depth at least
    ``deep_margin`` past the limit, for ``mismatch_time_s`` without a break.

Speed recommendation under measured chatter (the classical rule, e.g.
Smith & Tlusty): a spindle speed that puts a tooth-passing harmonic on the
measured chatter frequency, Omega_j = 2 pi f_c / (S j), j = 1, 2, ...,
combined with the map: the candidate nearest the current speed that lies
inside the spindle's range and the map's speed range, below the threshold
warning band and where the map calls this depth stable with the warning
margin; if no candidate qualifies, the map's own recommendation (its nearest
stable pocket); if none, reduce the depth.

Units: SI (rad/s, m, s, Hz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from chatter_monitor.detection.detector import CHATTER as DET_CHATTER
from chatter_monitor.detection.detector import CLEAN as DET_CLEAN
from chatter_monitor.detection.detector import PERIOD_DOUBLING, Detection
from chatter_monitor.detection.listening import ChatterFrequencies
from chatter_monitor.monitor.evaluation import (ABOVE_THRESHOLD, CHATTER, CHATTER_DETECTED, ERROR,
                                                INVALID_INPUT, MISMATCH_NOT_MEASURED,
                                                MISMATCH_UNPREDICTED, NEAR_LIMIT, NEAR_THRESHOLD,
                                                STABLE, STALE_INPUT, Evaluation)
from chatter_monitor.monitor.evaluator import Evaluator

MODEL_STABLE = (STABLE, NEAR_LIMIT, NEAR_THRESHOLD)


@dataclass(frozen=True)
class FusedStatus:
    """What the monitor publishes after fusion.

    ``evaluation``: the published one (``chatter_detected`` when measured);
    ``model``: the model's own; ``mismatch``: the kind, or None.
    """

    evaluation: Evaluation
    model: Evaluation
    detection: Detection | None
    mismatch: str | None
    recommended_by: str          # 'chatter_frequency', 'map', 'none' or 'model'

    @property
    def model_mismatch(self) -> bool:
        return self.mismatch is not None


class Fusion:
    """Combines the evaluator's verdicts with the detector's decisions.

    ``teeth``: the cutter's number of teeth; ``mismatch_time_s`` how long a
    clean signal must last deep inside a predicted lobe before it is a
    mismatch; ``deep_margin`` how far past the limit counts as deep (fraction).
    """

    def __init__(self, evaluator: Evaluator, teeth: int, *, mismatch_time_s: float = 2.0,
                 deep_margin: float = 0.1, frequencies: ChatterFrequencies | None = None):
        self.evaluator = evaluator
        self.map = evaluator.map
        self.teeth = int(teeth)
        self.mismatch_time_s = float(mismatch_time_s)
        self.deep_margin = float(deep_margin)
        self.frequencies = frequencies or ChatterFrequencies(self.map)
        self._clean_in_lobe_since: float | None = None
        self._episode: float | None = None
        self._episode_unpredicted = False
        self.last: FusedStatus | None = None

    def use(self, evaluator: Evaluator) -> None:
        """Go on with ``evaluator`` (the same tool's map, corrected): the episode and the
        mismatch timer carry over, the listening frequencies too (same lobes)."""
        self.evaluator = evaluator
        self.map = evaluator.map

    # ------------------------------------------------------------------ speeds
    def _speed_bounds(self) -> tuple[float, float]:
        lo, hi = self.map.speed_range
        ev = self.evaluator
        if ev.spindle_min_rad_s is not None:
            lo = max(lo, ev.spindle_min_rad_s)
        if ev.spindle_max_rad_s is not None:
            hi = min(hi, ev.spindle_max_rad_s)
        th = ev.threshold
        if th is not None:
            hi = min(hi, (ev.threshold_warn_fraction - ev.hysteresis) * th)
        return lo, hi

    def safe_on_map(self, speed: float, depth: float) -> bool:
        """The map calls ``depth`` stable at ``speed`` with the warning margin (and band)."""
        lo, hi = self._speed_bounds()
        if not (lo <= speed <= hi):
            return False
        iv = self.map.intervals_at(speed)
        first = float(iv[:, 0].min()) if iv.size else self.map.depth_max
        ev = self.evaluator
        return depth <= (1.0 - ev.warn_margin - ev.hysteresis) * first

    def harmonic_speeds(self, chatter_hz: float, around: float, count: int = 200) -> list[float]:
        """Omega_j = 2 pi f_c / (S j) inside the allowed speed range, nearest ``around`` first."""
        lo, hi = self._speed_bounds()
        out = []
        for j in range(1, count + 1):
            w = 2 * math.pi * chatter_hz / (self.teeth * j)
            if w < lo:
                break
            if w <= hi:
                out.append(w)
        return sorted(out, key=lambda w: abs(w - around))

    def recommend(self, speed: float, depth: float | None, chatter_hz: float) -> tuple[float | None, str]:
        """(speed rad/s or None, 'chatter_frequency' | 'map' | 'none') under measured chatter."""
        cands = self.harmonic_speeds(chatter_hz, speed)
        if depth is not None and math.isfinite(depth):
            for w in cands:
                if abs(w - speed) > 1e-9 * speed and self.safe_on_map(w, depth):
                    return w, "chatter_frequency"
            rec = self.evaluator.recommended_speed(speed, depth)
            if rec is not None and abs(rec - speed) > 1e-9 * speed:
                return rec, "map"
        return None, "none"

    # ------------------------------------------------------------------ fusion
    def fuse(self, model: Evaluation, det: Detection | None, now_s: float) -> FusedStatus:
        """The published evaluation for the model's ``model`` and the detector's ``det``
        (None: no vibration input) at time ``now_s`` (s, any monotonic clock)."""
        mismatch = None
        if det is None:
            self._clean_in_lobe_since = None
            st = FusedStatus(model, model, None, None, "model")
            self.last = st
            return st
        if det.speed_slip_factor is not None and model.verdict not in (STALE_INPUT, INVALID_INPUT) \
                and model.spindle_speed_rad_s is not None:
            # the signal's lines say the speed reading is in the wrong unit: neither the map's
            # verdict at that speed nor the detector's comb can be believed
            self._clean_in_lobe_since = None
            why = self.evaluator.plausibility.signal_slip(model.spindle_speed_rad_s,
                                                          det.speed_slip_factor)
            ev = self.evaluator.invalid(model.spindle_speed_rad_s, model.depth_of_cut_m,
                                        model.stamp_ns, why, recommend=False)
            st = FusedStatus(ev, model, det, None, "none")
            self.last = st
            return st
        deep = (model.verdict == CHATTER and model.depth_margin is not None
                and model.depth_margin <= -self.deep_margin)
        if det.chatter and det.onset_s != self._episode:
            # a new chatter episode: judged by what the map said when it was decided (so a
            # chatter that rings down after the depth was reduced is not a mismatch)
            self._episode = det.onset_s
            self._episode_unpredicted = model.verdict in MODEL_STABLE
        if det.chatter and self._episode_unpredicted:
            mismatch = MISMATCH_UNPREDICTED
        if deep and det.status == DET_CLEAN and not det.chatter:
            if self._clean_in_lobe_since is None:
                self._clean_in_lobe_since = now_s
            if now_s - self._clean_in_lobe_since >= self.mismatch_time_s:
                mismatch = MISMATCH_NOT_MEASURED
        elif not (deep and det.status != DET_CHATTER and not det.chatter):
            self._clean_in_lobe_since = None   # (a wait for data keeps the timer)
        if det.chatter:
            ev, by = self._chatter_evaluation(model, det, mismatch)
        else:
            ev, by = model, "model"
            if mismatch == MISMATCH_NOT_MEASURED:
                dur = now_s - self._clean_in_lobe_since
                ev = replace(model, message=(
                    f"{model.message}; model mismatch: the vibration signal has been clean for "
                    f"{dur:.1f} s (indicator {det.indicator_db:.0f} dB, threshold "
                    f"{det.threshold_db:g} dB) although the map predicts chatter here: the map "
                    f"is conservative at this point, keep cutting only if the surface is good "
                    f"and record it for the process engineer"))
        st = FusedStatus(ev, model, det, mismatch, by)
        self.last = st
        return st

    def _chatter_evaluation(self, model: Evaluation, det: Detection, mismatch: str | None):
        units = self.evaluator.units
        f = det.chatter_frequency_hz
        speed = model.spindle_speed_rad_s if model.spindle_speed_rad_s is not None \
            else det.spindle_speed_rad_s
        depth = model.depth_of_cut_m
        rec, by = (None, "none")
        if f is not None and speed is not None:
            rec, by = self.recommend(speed, depth, f)
        if f is None:
            measured = "chatter measured in the vibration signal"
        elif det.kind == PERIOD_DOUBLING:
            rise = (f", {det.flip_rise_db:.0f} dB over the level the stable cut gives there"
                    if det.flip_rise_db is not None else f" (held: {det.reason})")
            measured = (f"chatter measured: a period doubling at {f:.0f} Hz (an odd multiple of "
                        f"half the tooth-passing frequency, on a spindle harmonic){rise}")
        elif det.indicator_db is None:      # held while the detector waits (a gap, a step)
            measured = (f"chatter measured: a vibration line at {f:.0f} Hz, not locked to the "
                        f"tooth-passing harmonics (held: {det.reason})")
        else:
            measured = (f"chatter measured: a vibration line at {f:.0f} Hz, {det.indicator_db:.0f} dB "
                        f"over the noise in 25 Hz (threshold {det.threshold_db:g} dB), not locked "
                        f"to the tooth-passing harmonics")
        said = {STABLE: "the model predicted a stable cut here",
                NEAR_LIMIT: "the model predicted a stable cut close to its limit",
                NEAR_THRESHOLD: "the model predicted a stable cut near the instability threshold",
                CHATTER: "the model predicted chatter here too",
                ABOVE_THRESHOLD: "the model says the speed is above the instability threshold"}
        model_text = said.get(model.verdict, f"the model's verdict is {model.verdict}")
        if mismatch == MISMATCH_UNPREDICTED:
            model_text += " (model mismatch: recorded as an observed boundary point)"
        if rec is not None and by == "chatter_frequency":
            j = max(1, round(2 * math.pi * f / (self.teeth * rec)))
            action = (f"move the spindle to {units.speed_text(rec)}, which puts tooth-passing "
                      f"harmonic {j} on {f:.0f} Hz and is stable on the map at this depth")
        elif rec is not None:
            action = f"move the spindle to {units.speed_text(rec)}, the map's nearest stable pocket"
        else:
            action = "no spindle speed is stable on the map at this depth"
        if depth is not None and model.limit_depth_m is not None and model.limit_depth_m > 0:
            safe = (1.0 - self.evaluator.warn_margin - self.evaluator.hysteresis) * \
                min(model.limit_depth_m, depth)
            action += f", or reduce the depth below {units.depth_text(safe)}"
        else:
            action += ", or reduce the depth of cut"
        message = f"{measured}; {model_text}; {action}"
        ev = replace(model, verdict=CHATTER_DETECTED, level=ERROR, message=message,
                     recommended_spindle_speed_rad_s=rec)
        return ev, by


__all__ = ["Fusion", "FusedStatus", "MODEL_STABLE"]
