"""The one progress display (core/progress.py): in-place on a terminal, lines elsewhere."""

from __future__ import annotations

import io

from chatter_monitor.core import progress as P


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def _printer(monkeypatch, **kw):
    clock = Clock()
    monkeypatch.setattr(P.time, "monotonic", clock)
    return clock, P.ProgressPrinter(**kw)


def test_line_mode_prints_every_step_after_quiet_time_and_at_the_end(monkeypatch):
    lines = []
    clock, p = _printer(monkeypatch, prefix="map", log=lines.append, elapsed=False)
    for i in range(101):                       # 1 % per call, 0.01 s apart
        clock.t = i * 0.01
        p(i / 100, "x")
    assert [line.split()[1] for line in lines] == [f"{v:.1f}" for v in range(0, 101, 10)]
    lines.clear()
    clock.t = 100.0
    p(0.0, "slow")                              # (restarted at 0) more than quiet_s later
    clock.t = 106.0
    p(0.01, "slow")
    assert len(lines) == 2 and lines[-1] == "map:   1.0 %  slow"


def test_terminal_mode_redraws_one_line(monkeypatch):
    class Tty(io.StringIO):
        def isatty(self):
            return True
    out = Tty()
    clock, p = _printer(monkeypatch, stream=out, prefix="lobes", interval=0.1, elapsed=False)
    for i in range(11):
        clock.t = i * 0.05                      # every other call is due
        p(i / 10)
    text = out.getvalue()
    assert text.count("\r") == 6 and text.endswith("100.0 %\x1b[K\n")
    assert "\n" not in text[:-1]


def test_done_closes_an_unfinished_terminal_line(monkeypatch):
    class Tty(io.StringIO):
        def isatty(self):
            return True
    out = Tty()
    _, p = _printer(monkeypatch, stream=out, elapsed=False)
    p(0.5, "half")
    p.done()
    assert out.getvalue().endswith("half\x1b[K\n")
