"""Is an operating point physically plausible, or is a unit setting wrong? (no ROS)

A depth published in metres to a node whose ``depth_unit`` is ``mm`` arrives a
thousand times too small and reads ``stable`` everywhere; rpm published to a
``rad_s`` node arrives 9.55 times too fast.  Both give green lights while the
spindle chatters, so before an input is judged against the map it is checked
here, and an implausible one is reported (ERROR, ``invalid_input``) with the
unit setting that is probably wrong, instead of a verdict.

Rules (SI values after the unit conversion; a depth of exactly 0 is "not cutting"):

* a cutting depth below :meth:`UnitCheck.min_depth_m`: 1 um (the thinnest chip a
  milling cutter forms is several um) or a thousandth of the map's ``depth_max``
  if that is more, so that EVERY depth on the map, published in m to a node set
  to mm, is caught -- ``depth_unit`` probably wrong;
* a depth beyond any tool's reach (:data:`MAX_CUTTING_DEPTH_M`, 100 mm, or the
  map's ``depth_max`` if larger; a depth merely beyond the map is reported by the
  evaluator as off the map) -- ``depth_unit`` probably wrong;
* a speed more than :data:`SPINDLE_FACTOR` times the spindle's maximum, or, while
  cutting, below its minimum divided by that factor (the spindle cannot run
  there; the rpm/rad/s factor is 9.55) -- ``speed_unit`` probably wrong;
* with a vibration input, a speed whose harmonics the signal's lines are not on, while
  they are on those of 9.55 times it or a 9.55th (:meth:`UnitCheck.signal_slip`, from
  the detector's :mod:`~chatter_monitor.detection.speed_check`; used by
  :mod:`~chatter_monitor.monitor.fusion`) -- ``speed_unit`` probably wrong, with no
  spindle range needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Thinnest plausible cut, m.
MIN_CUTTING_DEPTH_M = 1e-6
#: Deepest plausible cut of a cutter bar, m (unless the map reaches further).
MAX_CUTTING_DEPTH_M = 0.1
#: How far outside the spindle's range a speed must be to blame the unit (rpm/rad/s = 9.55;
#: 10 % allows for a spindle override).  rpm published to a rad_s node is caught for every
#: true speed above max_rpm x 1.1 / 9.55.
SPINDLE_FACTOR = 1.1


@dataclass(frozen=True)
class UnitCheck:
    """Plausibility of (speed rad/s, depth m) given the unit settings of the inputs.

    ``speed_unit`` / ``depth_unit``: the settings the values were converted with
    ('rad_s' | 'rpm', 'm' | 'mm'; None: not known, the message then names the setting
    without its value); ``spindle_*_rad_s``: the machine's range (None: unknown);
    ``depth_max_m``: the tool's reach on the map.
    """

    speed_unit: str | None = None
    depth_unit: str | None = None
    spindle_min_rad_s: float | None = None
    spindle_max_rad_s: float | None = None
    depth_max_m: float | None = None

    def problem(self, speed_rad_s: float, depth_m: float) -> str | None:
        """Why (speed, depth) is implausible, naming the unit setting to check; None if plausible.

        Expects finite, non-negative values (the evaluator rejects the others first).
        """
        depth_problem = self._depth(depth_m)
        if depth_problem:
            return depth_problem
        return self._speed(speed_rad_s, depth_m)

    def _setting(self, name: str, value: str | None, other: str) -> str:
        if value is None:
            return f"check the {name} setting (is the topic in {other}?)"
        return f"{name} is probably wrong (set to {value}; the topic looks like {other})"

    @property
    def min_depth_m(self) -> float:
        """Thinnest plausible cut, m: 1 um, or depth_max / 1000 if more."""
        return max(MIN_CUTTING_DEPTH_M, 1e-3 * (self.depth_max_m or 0.0))

    def _depth(self, depth: float) -> str | None:
        floor = self.min_depth_m
        if 0.0 < depth <= floor:
            other = "m" if self.depth_unit in (None, "mm") else "other units"
            return (f"depth of cut {depth * 1e6:.3g} um is below the {floor * 1e6:.3g} um "
                    f"a cut on this map can have: "
                    f"{self._setting('depth_unit', self.depth_unit, other)}")
        reach = max(MAX_CUTTING_DEPTH_M, self.depth_max_m or 0.0)
        if reach < depth <= 1e3 * reach:      # what mm read as m gives
            other = "mm" if self.depth_unit in (None, "m") else "other units"
            return (f"depth of cut {depth:.4g} m is beyond any tool's reach ({reach * 1e3:.0f} mm): "
                    f"{self._setting('depth_unit', self.depth_unit, other)}")
        return None

    def signal_slip(self, speed: float, factor: float) -> str:
        """Why ``speed`` (rad/s) is implausible when the vibration signal's lines are the
        harmonics of ``factor`` x it (``Detection.speed_slip_factor``: 60 / 2 pi or its
        inverse), naming the unit setting to check."""
        rpm = speed * 60.0 / (2.0 * math.pi)
        if factor < 1.0:      # the speed reads 9.55 times too high: rpm read as rad/s
            other = "rpm" if self.speed_unit in (None, "rad_s") else "other units"
        else:
            other = "rad/s" if self.speed_unit in (None, "rpm") else "other units"
        true = factor * speed
        return (f"spindle speed {speed:.0f} rad/s ({rpm:.0f} rpm): the vibration signal's lines "
                f"are the harmonics of {true:.0f} rad/s ({true * 60.0 / (2.0 * math.pi):.0f} rpm), "
                f"{factor:.3g} times it: {self._setting('speed_unit', self.speed_unit, other)}")

    def _speed(self, speed: float, depth: float) -> str | None:
        hi, lo = self.spindle_max_rad_s, self.spindle_min_rad_s
        rpm = speed * 60.0 / (2.0 * math.pi)
        if hi is not None and speed > SPINDLE_FACTOR * hi:
            other = "rpm" if self.speed_unit in (None, "rad_s") else "other units"
            return (f"spindle speed {speed:.0f} rad/s ({rpm:.0f} rpm) is far above the spindle's "
                    f"maximum {hi * 60.0 / (2.0 * math.pi):.0f} rpm: "
                    f"{self._setting('speed_unit', self.speed_unit, other)}")
        if lo is not None and lo > 0 and depth > 0 and 0 < speed < lo / SPINDLE_FACTOR:
            other = "rad/s" if self.speed_unit in (None, "rpm") else "other units"
            return (f"cutting at spindle speed {rpm:.0f} rpm, far below the spindle's minimum "
                    f"{lo * 60.0 / (2.0 * math.pi):.0f} rpm: "
                    f"{self._setting('speed_unit', self.speed_unit, other)}")
        return None
