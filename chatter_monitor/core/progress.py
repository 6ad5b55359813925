"""The one progress display for long computations and replays.

:class:`ProgressPrinter` is a callable ``(fraction, text)``.  On a terminal it
redraws one line in place (at most every ``interval`` s); anywhere else -- a
pipe, a log file, a ROS logger given as ``log`` -- it writes whole lines, at
every ``step`` of progress (10 % by default), after ``quiet_s`` seconds without
one, and at the end, so a log is never flooded and never silent for long.
"""

from __future__ import annotations

import sys
import time
from typing import Callable


class ProgressPrinter:
    """Callable ``(fraction, text)``; ``fraction`` in [0, 1], 1 (or ``force``) prints at once.

    ``log``: a callable taking one line (e.g. a ROS logger's ``info``): always
    line mode.  Otherwise lines go to ``stream`` (default stderr).
    """

    def __init__(self, stream=None, *, prefix: str = "chatter-monitor", interval: float = 0.1,
                 step: float = 0.1, quiet_s: float = 5.0, log: Callable[[str], None] | None = None,
                 elapsed: bool = True):
        self.stream = stream or sys.stderr
        self.prefix = prefix
        self.interval = interval
        self.step = step
        self.quiet_s = quiet_s
        self.log = log
        self.elapsed = elapsed
        self.tty = log is None and bool(getattr(self.stream, "isatty", lambda: False)())
        self._t0 = time.monotonic()
        self._last_time: float | None = None
        self._last_fraction: float | None = None
        self._open_line = False

    def __call__(self, fraction: float, text: str = "", force: bool = False) -> None:
        now = time.monotonic()
        done = fraction >= 1.0
        if self._last_time is None:
            due = True
        elif self.tty:
            due = now - self._last_time >= self.interval
        else:
            due = (fraction - self._last_fraction >= self.step - 1e-9
                   or now - self._last_time >= self.quiet_s)
        if not (due or done or force):
            return
        self._last_time, self._last_fraction = now, fraction
        line = f"{self.prefix}: {100 * fraction:5.1f} %  {text}".rstrip()
        if self.elapsed:
            line += f"  ({now - self._t0:.1f} s)"
        if self.log is not None:
            self.log(line)
        elif self.tty:
            self.stream.write("\r" + line + "\x1b[K" + ("\n" if done else ""))
            self._open_line = not done
            self.stream.flush()
        else:
            self.stream.write(line + "\n")
            self.stream.flush()

    def done(self) -> None:
        """End an in-place line (on a terminal) that did not reach 100 %."""
        if self._open_line:
            self.stream.write("\n")
            self.stream.flush()
            self._open_line = False


__all__ = ["ProgressPrinter"]
