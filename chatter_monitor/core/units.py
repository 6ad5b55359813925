"""Display units at the edges: rpm and mm for people, rad/s and m inside.

Everything inside the package is SI (rad/s, m).  Whatever a person reads or
types -- warnings, ``/diagnostics`` messages, CLI tables and flags, pictures,
Rerun axes -- goes through one :class:`DisplayUnits` value, chosen by the
``display_speed_unit`` / ``display_depth_unit`` settings or the CLI's
``--speed-unit`` / ``--depth-unit`` flags.

>>> u = DisplayUnits("rpm", "mm")
>>> round(u.speed(1000.0), 1), u.speed_text(1000.0)
(9549.3, '9549 rpm')
>>> u.depth_si(2.5)          # 2.5 mm typed by a machinist, in m
0.0025
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from chatter_monitor.core.errors import ConfigError

RAD_S_PER_RPM = 2.0 * math.pi / 60.0

#: display unit name -> SI value of one unit (rad/s per unit, m per unit)
SPEED_UNITS: dict[str, float] = {"rpm": RAD_S_PER_RPM, "rad_s": 1.0}
DEPTH_UNITS: dict[str, float] = {"mm": 1e-3, "m": 1.0}
#: how each unit is written after a number
SPEED_SYMBOLS = {"rpm": "rpm", "rad_s": "rad/s"}
DEPTH_SYMBOLS = {"mm": "mm", "m": "m"}


def rpm_to_rad_s(rpm: float) -> float:
    """Spindle speed rpm -> rad/s."""
    return float(rpm) * RAD_S_PER_RPM


def rad_s_to_rpm(rad_s: float) -> float:
    """Spindle speed rad/s -> rpm."""
    return float(rad_s) / RAD_S_PER_RPM


def check_speed_unit(name, where: str = "speed_unit") -> str:
    """``name`` if it is a speed unit, else ConfigError naming ``where`` and the value."""
    if name not in SPEED_UNITS:
        raise ConfigError(f"{where}: {name!r} is not one of {', '.join(SPEED_UNITS)}")
    return name


def check_depth_unit(name, where: str = "depth_unit") -> str:
    """``name`` if it is a depth unit, else ConfigError naming ``where`` and the value."""
    if name not in DEPTH_UNITS:
        raise ConfigError(f"{where}: {name!r} is not one of {', '.join(DEPTH_UNITS)}")
    return name


def _sig(value: float, digits: int) -> str:
    """``value`` with ``digits`` significant digits, no exponent for ordinary magnitudes."""
    if value == 0 or not math.isfinite(value):
        return f"{value:g}"
    if not 1e-6 <= abs(value) < 1e6:         # (a hostile input's 1e300 in 300 digits)
        return f"{value:.{digits}g}"
    decimals = max(0, digits - 1 - int(math.floor(math.log10(abs(value)))))
    return f"{value:.{decimals}f}"


@dataclass(frozen=True)
class DisplayUnits:
    """The units a person reads: ``speed`` 'rpm' | 'rad_s', ``depth`` 'mm' | 'm'."""

    speed_unit: str = "rpm"
    depth_unit: str = "mm"

    def __post_init__(self):
        check_speed_unit(self.speed_unit, "display_speed_unit")
        check_depth_unit(self.depth_unit, "display_depth_unit")

    # ------------------------------------------------------------ conversion
    @property
    def speed_scale(self) -> float:
        """rad/s per display speed unit."""
        return SPEED_UNITS[self.speed_unit]

    @property
    def depth_scale(self) -> float:
        """m per display depth unit."""
        return DEPTH_UNITS[self.depth_unit]

    def speed(self, rad_s):
        """SI speed (rad/s, scalar or array) -> display unit."""
        return rad_s / self.speed_scale

    def depth(self, m):
        """SI depth (m, scalar or array) -> display unit."""
        return m / self.depth_scale

    def speed_si(self, value):
        """Display speed -> rad/s."""
        return value * self.speed_scale

    def depth_si(self, value):
        """Display depth -> m."""
        return value * self.depth_scale

    # ------------------------------------------------------------ text
    @property
    def speed_symbol(self) -> str:
        return SPEED_SYMBOLS[self.speed_unit]

    @property
    def depth_symbol(self) -> str:
        return DEPTH_SYMBOLS[self.depth_unit]

    def speed_number(self, rad_s: float) -> str:
        """A spindle speed as a machinist reads it: whole rpm (or rad/s); no spindle turns
        10 million rpm, so such a value (a hostile input) is written with an exponent."""
        value = self.speed(rad_s)
        return f"{value:.0f}" if abs(value) < 1e7 else f"{value:.3g}"

    def depth_number(self, m: float) -> str:
        """A depth with three significant digits (composite bars chatter at hundredths of a mm)."""
        return _sig(self.depth(m), 3)

    def speed_text(self, rad_s: float) -> str:
        return f"{self.speed_number(rad_s)} {self.speed_symbol}"

    def depth_text(self, m: float) -> str:
        return f"{self.depth_number(m)} {self.depth_symbol}"

    def speed_key(self, stem: str = "spindle_speed") -> str:
        """A key with the unit in its name: ``spindle_speed_rpm``."""
        return f"{stem}_{self.speed_unit}"

    def depth_key(self, stem: str = "depth_of_cut") -> str:
        return f"{stem}_{self.depth_unit}"

    def speed_label(self, what: str = "spindle speed") -> str:
        """An axis label: ``spindle speed (rpm)``."""
        return f"{what} ({self.speed_symbol})"

    def depth_label(self, what: str = "depth of cut") -> str:
        return f"{what} ({self.depth_symbol})"


SI = DisplayUnits("rad_s", "m")
SHOP = DisplayUnits("rpm", "mm")

__all__ = ["DisplayUnits", "SI", "SHOP", "SPEED_UNITS", "DEPTH_UNITS", "RAD_S_PER_RPM",
           "rpm_to_rad_s", "rad_s_to_rpm", "check_speed_unit", "check_depth_unit"]
