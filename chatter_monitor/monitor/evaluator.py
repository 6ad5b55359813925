"""Live evaluation of an operating point against a stability map (no ROS).

:class:`Evaluator` turns one (spindle speed, depth of cut) pair into an
:class:`~chatter_monitor.monitor.evaluation.Evaluation`: a verdict, its diagnostic
level, a one-line message and the numbers behind it.  The ROS node and the
offline bag tools share it, so a bag evaluated offline and the same bag
replayed through the live node give the same verdicts.

Everything here is SI: rad/s and m.  Unit conversion happens at the edges
(the node's ``speed_unit`` / ``depth_unit`` parameters), never here.

Verdicts, highest priority first
--------------------------------
``invalid_input``   ERROR  speed or depth NaN, infinite or negative, speed
                           outside the map's speed range, depth above the
                           map's ``depth_max``, or implausible (a sub-micrometre
                           cut, a speed far outside the spindle's range: the
                           message names the unit setting that is probably
                           wrong, :mod:`chatter_monitor.monitor.plausibility`).
``above_threshold`` ERROR  speed >= the system instability threshold, whatever
                           the depth (model-notes section 7: out of the cut the
                           bar whirls unstably).
``chatter``         ERROR  depth inside an unstable interval at this speed.
``near_threshold``  WARN   speed > ``threshold_warn_fraction`` x threshold.
``near_limit``      WARN   stable, but ``depth_margin < warn_margin``.
``stable``          OK     none of the above.

Numbers
-------
``limit_depth_m``   where the current stable band ends: the lower edge of the
                    next unstable interval above the depth, or the map's
                    ``depth_max`` when there is none up to it (the map says
                    nothing beyond ``depth_max``, so it is treated as a limit).
                    Inside an unstable interval: its lower edge, i.e. the top
                    of the stable band below.
``depth_margin``    ``(limit - depth) / limit``: 1 at zero depth, 0 at the
                    limit, negative inside a lobe (how far past the top of the
                    stable band below).  An unstable interval that starts at
                    zero depth (only above the threshold in this model) has no
                    stable band below: the margin is reported as -1.
``threshold_margin`` ``(threshold - speed) / threshold`` (None without a threshold).
``recommended_spindle_speed_rad_s``  the grid speed nearest to the current
                    speed where this depth is stable with the configured margin
                    (``depth <= (1 - warn_margin - hysteresis) x`` the first
                    unstable depth at that grid speed, i.e. stable from zero
                    depth up) and clear of the threshold warning (``speed <=
                    (threshold_warn_fraction - hysteresis) x threshold``); None
                    if no grid speed qualifies or the depth itself is invalid.
                    The hysteresis band is included so that moving to the
                    recommended speed clears a latched warning; the "reduce
                    depth below" advice uses the same fraction of the limit.

Stability between grid speeds uses the union of both neighbours' unstable
intervals (:meth:`StabilityMap.intervals_at`), so interpolation never invents
stability.

Hysteresis
----------
Each warning condition is a latch.  The depth latch sets when
``depth_margin < warn_margin`` and clears only when ``depth_margin >=
warn_margin + hysteresis``; the threshold latch sets when ``speed >
threshold_warn_fraction x threshold`` and clears only when ``threshold_margin
>= 1 - threshold_warn_fraction + hysteresis`` (speed at or below
``(threshold_warn_fraction - hysteresis) x threshold``).  A latch can only
turn an OK into a WARN -- so leaving a WARN (or an ERROR) for OK needs the
band -- and never delays or masks an ERROR.  Invalid and stale inputs leave
the latches as they were.

Cost
----
All geometry is precomputed at construction (merged intervals for every grid
speed and every gap between two grid speeds, the first unstable depth per
grid speed, the safe depth per grid speed for the recommendation), so an
evaluation is two bisections and one vectorised masked ``argmin``: a few
microseconds (``test/benchmarks/bench_evaluator.py``).
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right

import numpy as np

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.monitor.evaluation import (ABOVE_THRESHOLD, CHATTER, ERROR, INVALID_INPUT, NEAR_LIMIT,
                         NEAR_THRESHOLD, OK, STABLE, STALE, STALE_INPUT, WARN, Evaluation)
from chatter_monitor.core.units import DisplayUnits
from chatter_monitor.monitor.plausibility import UnitCheck
from chatter_monitor.monitor.pockets import Pocket, PocketFinder
from chatter_monitor.monitor.settings import DEFAULTS, check_evaluator
from chatter_monitor.stability.stability_map import StabilityMap, merge_intervals

#: message units when none are given (rad/s and mm, as before display units existed);
#: the node and the CLI pass the ``display_speed_unit`` / ``display_depth_unit`` setting
LEGACY_UNITS = DisplayUnits("rad_s", "mm")

#: default hysteresis band (fraction, same units as the margins)
DEFAULT_HYSTERESIS = DEFAULTS["hysteresis"]


def _mm(depth_m: float) -> str:
    """Depth in mm with three significant digits (composite bars chatter at hundredths of a mm)."""
    return f"{depth_m * 1e3:#.3g}".rstrip(".")


def _rad_s(speed: float) -> str:
    return f"{speed:.0f}"


def percent(fraction: float) -> str:
    """A margin for a person: whole percent, but "<1%" for a positive margin that rounds
    to 0 (a depth 0.3 % under the limit is not "0% below" it)."""
    text = f"{100.0 * fraction:.0f}"
    return "<1%" if fraction > 0.0 and text == "0" else f"{text}%"


class Evaluator:
    """Evaluate operating points against one :class:`StabilityMap` (SI units).

    Stateful only through the two hysteresis latches; call :meth:`reset` to
    forget them (e.g. between bag files).
    """

    def __init__(self, stability_map: StabilityMap, *, warn_margin: float = DEFAULTS["warn_margin"],
                 threshold_warn_fraction: float = DEFAULTS["threshold_warn_fraction"],
                 hysteresis: float = DEFAULT_HYSTERESIS, units: DisplayUnits = LEGACY_UNITS,
                 spindle_min_rad_s: float | None = None, spindle_max_rad_s: float | None = None,
                 input_units: tuple[str | None, str | None] = (None, None)):
        check_settings(warn_margin=warn_margin, threshold_warn_fraction=threshold_warn_fraction,
                       hysteresis=hysteresis)
        self.map = stability_map
        self.warn_margin = float(warn_margin)
        self.threshold_warn_fraction = float(threshold_warn_fraction)
        self.hysteresis = float(hysteresis)
        #: units of the messages (a person reads them); the numbers stay SI
        self.units = units
        # spindle limits (rad/s): arguments, else those the map records, else none
        recorded = stability_map.spindle_range or (None, None)
        self.spindle_min_rad_s = spindle_min_rad_s if spindle_min_rad_s is not None else recorded[0]
        self.spindle_max_rad_s = spindle_max_rad_s if spindle_max_rad_s is not None else recorded[1]
        if (self.spindle_min_rad_s is not None and self.spindle_max_rad_s is not None
                and not self.spindle_min_rad_s < self.spindle_max_rad_s):
            raise ConfigError(f"spindle_max_rpm: must be above spindle_min_rpm, got "
                              f"{units.speed_text(self.spindle_max_rad_s)} <= "
                              f"{units.speed_text(self.spindle_min_rad_s)}")

        #: plausibility of the inputs (monitor/plausibility.py); ``input_units`` are the
        #: (speed_unit, depth_unit) settings the values were converted with, for its messages
        self.plausibility = UnitCheck(input_units[0], input_units[1], self.spindle_min_rad_s,
                                      self.spindle_max_rad_s, float(stability_map.depth_max))

        speeds = np.asarray(stability_map.speeds, dtype=float)
        self._speeds_np = speeds
        self._speeds = speeds.tolist()
        self._n = len(self._speeds)
        self._speed_lo, self._speed_hi = self._speeds[0], self._speeds[-1]
        self._depth_max = float(stability_map.depth_max)
        th = stability_map.system_threshold
        self._threshold = None if th is None or not math.isfinite(th) or th <= 0 else float(th)

        # Slots: 2*i is grid speed i, 2*i+1 the open gap between grid speeds i and i+1
        # (union of both neighbours).  Each slot holds its merged intervals as
        # (lows, highs) Python lists for bisection.
        merged = [merge_intervals(iv) for iv in stability_map.intervals]
        self._slots: list[tuple[list[float], list[float]]] = []
        for i in range(self._n):
            self._slots.append((merged[i][:, 0].tolist(), merged[i][:, 1].tolist()))
            if i + 1 < self._n:
                both = merge_intervals(np.vstack([merged[i], merged[i + 1]]))
                self._slots.append((both[:, 0].tolist(), both[:, 1].tolist()))

        # Recommendation: the deepest depth each grid speed accepts with the margin.
        # The hysteresis band is included so that acting on a recommendation
        # clears the warning rather than leaving it latched.
        first = np.minimum(np.asarray(stability_map.first_unstable_depth, dtype=float),
                           self._depth_max)
        self._safe_fraction = 1.0 - self.warn_margin - self.hysteresis
        safe = self._safe_fraction * first
        self._speed_clear = None
        if self._threshold is not None:
            self._speed_clear = (self.threshold_warn_fraction - self.hysteresis) * self._threshold
            safe = np.where(speeds <= self._speed_clear, safe, -1.0)
        allowed = safe >= 0.0
        if self.spindle_min_rad_s is not None:
            allowed &= speeds >= self.spindle_min_rad_s
        if self.spindle_max_rad_s is not None:
            allowed &= speeds <= self.spindle_max_rad_s
        safe = np.where(allowed, safe, -1.0)
        self._safe_depth = safe
        self._pockets = PocketFinder(speeds, stability_map.first_unstable_depth, self._depth_max,
                                     allowed, self._safe_fraction)
        self._pocket_cache: tuple[float, Pocket | None, float] | None = None
        self._speed_warn = (None if self._threshold is None
                            else self.threshold_warn_fraction * self._threshold)
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget the hysteresis latches."""
        self._depth_latch = False
        self._threshold_latch = False

    def take_latches(self, other: "Evaluator") -> None:
        """Continue ``other``'s hysteresis latches (a corrected map of the same tool)."""
        self._depth_latch = other._depth_latch
        self._threshold_latch = other._threshold_latch

    @property
    def threshold(self) -> float | None:
        """System instability threshold of the map, rad/s (None if the map has none)."""
        return self._threshold

    # ------------------------------------------------------------ evaluation
    def recommended_speed(self, speed_rad_s: float, depth_m: float) -> float | None:
        """Centre (rad/s) of the stable pocket nearest to ``speed_rad_s`` in which
        ``depth_m`` is stable with the margin (plus the hysteresis band), inside the
        spindle's limits and below the threshold warning fraction; ``speed_rad_s``
        itself when it already lies in such a pocket; None if there is none.  The
        centre is the pocket's speed of largest margin
        (:mod:`chatter_monitor.monitor.pockets`), not its edge."""
        pocket = self.recommended_pocket(speed_rad_s, depth_m)
        if pocket is None:
            return None
        if pocket.distance_rad_s(speed_rad_s) == 0.0:
            return float(speed_rad_s)   # already inside a pocket with the margin: stay
        return pocket.centre_speed_rad_s

    def recommended_pocket(self, speed_rad_s: float, depth_m: float) -> Pocket | None:
        """The pocket behind :meth:`recommended_speed`.

        A measured depth is never the same twice, so the search runs for the depth
        rounded *up* to a step of 0.5 % (a pocket found for it also takes the actual
        depth, with at most 0.5 % more margin than asked) and is reused while the depth
        stays in that step and the speed within 0.5 % (or inside the pocket)."""
        if not (0.0 <= depth_m <= self._depth_max) or not math.isfinite(speed_rad_s):
            return None  # (the comparison also rejects a NaN depth)
        key = 0.0 if depth_m == 0.0 else min(self._depth_max,
                                             10.0 ** (math.ceil(math.log10(depth_m) * 460.0) / 460.0))
        cache = self._pocket_cache
        if cache is not None and cache[0] == key:
            pocket = cache[1]
            if (pocket is None or pocket.distance_rad_s(speed_rad_s) == 0.0
                    or abs(cache[2] - speed_rad_s) <= 0.005 * abs(cache[2])):
                return pocket
        pocket = self._pockets.nearest(speed_rad_s, max(key, depth_m))
        self._pocket_cache = (key, pocket, speed_rad_s)
        return pocket

    @property
    def safe_fraction(self) -> float:
        """Fraction of the limit depth a recommended cut may use: 1 - warn_margin - hysteresis."""
        return self._safe_fraction

    def best_pockets(self, depth_m: float, count: int = 3, near_rad_s: float | None = None) -> list[Pocket]:
        """The ``count`` pockets where ``depth_m`` is stable with the margin, deepest
        stable cut first (within the spindle's limits and below the threshold warning)."""
        if not (0.0 <= depth_m <= self._depth_max):
            return []
        return self._pockets.best(depth_m, count, near_rad_s)

    def _v(self, speed_rad_s: float) -> str:
        """A speed for a message, in the display unit: '9549 rpm'."""
        return self.units.speed_text(speed_rad_s)

    def _d(self, depth_m: float) -> str:
        """A depth for a message, in the display unit, 3 significant digits: '0.300 mm'."""
        return self.units.depth_text(depth_m)

    def _off_map(self, speed: float) -> str:
        """Why a cutting speed outside the map is not judged, and what to do about it."""
        lo, hi = self._speed_lo, self._speed_hi
        if speed < lo:
            return (f"spindle speed {self._v(speed)} is below the map's lowest speed {self._v(lo)}, "
                    f"so the map cannot judge this cut; recompute the map from this speed or lower "
                    f"(map.speed_min_rad_s, or spindle.min_rpm in the cutter configuration) or "
                    f"cut at {self._v(lo)} or faster")
        return (f"spindle speed {self._v(speed)} is above the map's highest speed {self._v(hi)}, "
                f"so the map cannot judge this cut; recompute the map up to this speed "
                f"(map.speed_max_rad_s) or cut at {self._v(hi)} or slower")

    def invalid(self, speed, depth, stamp_ns, why: str, recommend: bool = True) -> Evaluation:
        """The ``invalid_input`` (ERROR) evaluation of (speed rad/s, depth m) for the reason
        ``why`` (a sentence naming what to check); ``recommend``: with a stable speed for
        the depth."""
        return self._invalid(speed, depth, stamp_ns, why, recommend)

    def _invalid(self, speed, depth, stamp_ns, why: str, recommend: bool = True) -> Evaluation:
        ok_speed = speed is not None and math.isfinite(speed)
        ok_depth = depth is not None and math.isfinite(depth)
        th = self._threshold
        rec = self.recommended_speed(speed, depth) if (ok_speed and ok_depth and recommend) else None
        msg = f"invalid input: {why}"
        if rec is not None:
            msg += f"; a stable speed for this depth is {self._v(rec)}"
        return Evaluation(
            verdict=INVALID_INPUT, level=ERROR, message=msg,
            spindle_speed_rad_s=float(speed) if ok_speed else None,
            depth_of_cut_m=float(depth) if ok_depth else None,
            limit_depth_m=None, depth_margin=None,
            instability_threshold_rad_s=th,
            threshold_margin=(th - speed) / th if (th is not None and ok_speed) else None,
            recommended_spindle_speed_rad_s=rec, stamp_ns=int(stamp_ns))

    def _check_input(self, speed: float, depth: float) -> str | None:
        """Why the input is invalid, or None."""
        if not math.isfinite(speed):
            return f"spindle speed {speed} {self.units.speed_symbol} is not a finite number"
        if not math.isfinite(depth):
            return f"depth of cut {depth} {self.units.depth_symbol} is not a finite number"
        if speed < 0:
            return f"spindle speed {self._v(speed)} is negative"
        if depth < 0:
            return f"depth of cut {self._d(depth)} is negative"
        if not (self._speed_lo <= speed <= self._speed_hi):
            return self._off_map(speed)
        if depth > self._depth_max:
            return (f"depth of cut {self._d(depth)} is beyond the map's maximum depth "
                    f"{self._d(self._depth_max)}")
        return None

    def _update_threshold_latch(self, speed: float) -> None:
        th = self._threshold
        if th is None:
            return
        if speed > self._speed_warn:
            self._threshold_latch = True
        elif (th - speed) / th >= 1.0 - self.threshold_warn_fraction + self.hysteresis:
            self._threshold_latch = False

    def _not_cutting(self, speed: float, stamp_ns: int) -> Evaluation:
        """Depth exactly 0 at a speed outside the map's range (spindle stopped or
        spinning up out of the cut): no regenerative force, so only the free bar's
        stability matters -- the instability threshold, not the lobes."""
        th = self._threshold
        self._update_threshold_latch(speed)
        at = f"spindle at {self._v(speed)}, not cutting (depth 0)"
        if th is not None and speed >= th:
            verdict, level = ABOVE_THRESHOLD, ERROR
            msg = (f"above threshold: {at}, at or above the instability threshold "
                   f"{self._v(th)}, the bar whirls unstably; reduce speed below "
                   f"{self._v(self._speed_clear)}")
        elif th is not None and self._threshold_latch:
            verdict, level = NEAR_THRESHOLD, WARN
            msg = (f"near threshold: {at}, {100.0 * speed / th:.1f}% of the instability "
                   f"threshold {self._v(th)}; keep below {self._v(self._speed_clear)}")
        else:
            verdict, level = STABLE, OK
            msg = f"stable: {at}; outside the map's speed range, so do not start a cut here"
        return Evaluation(verdict=verdict, level=level, message=msg, spindle_speed_rad_s=speed,
                          depth_of_cut_m=0.0, limit_depth_m=None, depth_margin=None,
                          instability_threshold_rad_s=th,
                          threshold_margin=None if th is None else (th - speed) / th,
                          recommended_spindle_speed_rad_s=None, stamp_ns=int(stamp_ns))

    def evaluate(self, speed_rad_s: float, depth_m: float, stamp_ns: int = 0) -> Evaluation:
        """Verdict for spindle speed ``speed_rad_s`` (rad/s) and depth ``depth_m`` (m)."""
        try:
            speed = float(speed_rad_s)
            depth = float(depth_m)
        except (TypeError, ValueError):
            return self._invalid(None, None, stamp_ns,
                                 f"not numbers: speed {speed_rad_s!r}, depth {depth_m!r}")
        if (depth == 0.0 and math.isfinite(speed) and speed >= 0
                and not (self._speed_lo <= speed <= self._speed_hi)):
            return self._not_cutting(speed, stamp_ns)
        why = self._check_input(speed, depth)
        if (why is None or depth > self._depth_max) and math.isfinite(speed) and math.isfinite(depth) \
                and speed >= 0 and depth >= 0:
            implausible = self.plausibility.problem(speed, depth)   # a wrong unit setting?
            if implausible is not None:    # no advice: the numbers themselves are wrong
                return self._invalid(speed, depth, stamp_ns, implausible, recommend=False)
        if why is not None:
            return self._invalid(speed, depth, stamp_ns, why)

        # --- map lookup: which slot, which interval
        speeds = self._speeds
        j = bisect_left(speeds, speed)
        slot = 2 * j if (j < self._n and speeds[j] == speed) else 2 * j - 1
        lows, highs = self._slots[slot]
        m = bisect_right(lows, depth)  # intervals [0, m) start at or below the depth
        inside = m > 0 and depth <= highs[m - 1]
        if inside:
            lo, hi = lows[m - 1], highs[m - 1]
            limit = lo
            margin = (lo - depth) / lo if lo > 0 else -1.0
        else:
            limit = lows[m] if m < len(lows) else self._depth_max
            margin = (limit - depth) / limit if limit > 0 else 0.0

        th = self._threshold
        th_margin = None if th is None else (th - speed) / th
        rec = self.recommended_speed(speed, depth)

        # --- latches (hysteresis): set on entry, cleared only past the band
        wm, h = self.warn_margin, self.hysteresis
        if margin < wm:
            self._depth_latch = True
        elif margin >= wm + h:
            self._depth_latch = False
        self._update_threshold_latch(speed)

        # --- verdict by priority
        dmm = self._d(depth)
        at = f"at {self._v(speed)}"
        safe_depth = self._safe_fraction * limit
        move = f" or move to {self._v(rec)}" if rec is not None else ""
        if th is not None and speed >= th:
            verdict, level = ABOVE_THRESHOLD, ERROR
            msg = (f"above threshold: spindle speed {self._v(speed)} is at or above the "
                   f"instability threshold {self._v(th)}, the bar whirls unstably at any "
                   f"depth; ")
            msg += (f"reduce speed to {self._v(rec)}" if rec is not None else
                    f"reduce speed below {self._v(self._speed_clear)}")
        elif inside:
            verdict, level = CHATTER, ERROR
            band = (f"{self.units.depth_number(lo)}-{self._d(hi)}" if hi < self._depth_max else
                    f"from {self._d(lo)} up (to the map's {self._d(self._depth_max)})")
            msg = f"chatter: depth {dmm} is inside the unstable band {band} {at}; "
            if limit > 0:
                msg += f"reduce depth below {self._d(safe_depth)}{move}"
            else:
                msg += (f"move to {self._v(rec)}" if rec is not None
                        else "no stable speed on the map for this depth")
        elif self._threshold_latch:
            verdict, level = NEAR_THRESHOLD, WARN
            msg = (f"near threshold: spindle speed {self._v(speed)} is "
                   f"{100.0 * speed / th:.1f}% of the instability threshold {self._v(th)}; "
                   f"keep below {self._v(self._speed_clear)}")
            if rec is not None:
                msg += f", e.g. {self._v(rec)}"
        elif self._depth_latch:
            verdict, level = NEAR_LIMIT, WARN
            msg = (f"near limit: depth {dmm} is {percent(margin)} below the chatter "
                   f"limit {self._d(limit)} {at} (warning under {100.0 * wm:.0f}%); "
                   f"reduce depth below {self._d(safe_depth)}{move}")
        else:
            verdict, level = STABLE, OK
            msg = f"stable: depth {dmm} {at}, {percent(margin)} below the limit {self._d(limit)}"
        return Evaluation(verdict=verdict, level=level, message=msg,
                          spindle_speed_rad_s=speed, depth_of_cut_m=depth,
                          limit_depth_m=limit, depth_margin=margin,
                          instability_threshold_rad_s=th, threshold_margin=th_margin,
                          recommended_spindle_speed_rad_s=rec, stamp_ns=int(stamp_ns))

    def stale(self, stamp_ns: int = 0, *, detail: str = "") -> Evaluation:
        """The STALE record: no (recent) input.  ``detail`` says which and for how long,
        e.g. ``"no depth_of_cut for 1.3 s (timeout 1.0 s)"``."""
        return Evaluation(
            verdict=STALE_INPUT, level=STALE,
            message=f"stale: {detail or 'no recent input'}",
            spindle_speed_rad_s=None, depth_of_cut_m=None, limit_depth_m=None,
            depth_margin=None, instability_threshold_rad_s=self._threshold,
            threshold_margin=None, recommended_spindle_speed_rad_s=None, stamp_ns=int(stamp_ns))


def check_settings(*, warn_margin: float, threshold_warn_fraction: float,
                   hysteresis: float) -> None:
    """Raise ConfigError naming the first out-of-range evaluator setting
    (the ranges of :mod:`chatter_monitor.monitor.settings`)."""
    check_evaluator(warn_margin=warn_margin, threshold_warn_fraction=threshold_warn_fraction,
                    hysteresis=hysteresis)


__all__ = ["Evaluator", "check_settings", "DEFAULT_HYSTERESIS", "OK", "WARN", "ERROR", "STALE"]
