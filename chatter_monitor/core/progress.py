"""Progress display for long computations (stderr; one updating line on a tty)."""

from __future__ import annotations

import sys
import time


class ProgressPrinter:
    """Callable ``(fraction, text)`` that prints at most every ``interval`` s."""

    def __init__(self, stream=None, interval: float = 0.5, prefix: str = "chatter-monitor"):
        self.stream = stream or sys.stderr
        self.interval = interval
        self.prefix = prefix
        self._last = 0.0
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._t0 = time.monotonic()

    def __call__(self, fraction: float, text: str) -> None:
        now = time.monotonic()
        done = fraction >= 1.0
        if not done and now - self._last < self.interval:
            return
        self._last = now
        line = f"{self.prefix}: {100 * fraction:5.1f} %  {text}  ({now - self._t0:.1f} s)"
        if self._tty:
            self.stream.write("\r" + line + ("\n" if done else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
