"""Helpers for the hostile-input and fuzz tests (issue 13): run the command line in
process and check that a refusal is one line, exit status 2, no traceback, in bounded
time and memory."""

from __future__ import annotations

import contextlib
import io
import resource
import time

from chatter_monitor.cli.main import main

#: generous bounds: a regression (alias bomb, petabyte allocation, hang) exceeds them by
#: orders of magnitude; the measured times are milliseconds
MAX_SECONDS = 10.0
MAX_EXTRA_RSS_MB = 300.0


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class Refusal:
    def __init__(self, rc: int, stdout: str, stderr: str, seconds: float, extra_mb: float):
        self.rc, self.stdout, self.stderr = rc, stdout, stderr
        self.seconds, self.extra_mb = seconds, extra_mb

    @property
    def line(self) -> str:
        return self.stderr.strip()


def run_cli(argv: list[str]) -> Refusal:
    """Run ``chatter-monitor ARGV`` in this process; stdout/stderr captured."""
    out, err = io.StringIO(), io.StringIO()
    rss0 = peak_rss_mb()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return Refusal(rc, out.getvalue(), err.getvalue(), time.perf_counter() - t0, peak_rss_mb() - rss0)


def assert_refused(argv: list[str], *fragments: str, max_seconds: float = MAX_SECONDS) -> str:
    """The command exits 2 with ONE line on stderr containing every fragment, no
    traceback, within ``max_seconds`` and MAX_EXTRA_RSS_MB of new peak memory."""
    r = run_cli(argv)
    assert r.rc == 2, (r.rc, r.stderr[-2000:])
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr[-2000:]
    assert len(r.line) < 1000, r.line[:300]
    for f in fragments:
        assert f in r.line, r.line
    assert r.seconds < max_seconds, r.seconds
    assert r.extra_mb < MAX_EXTRA_RSS_MB, r.extra_mb
    return r.line


def one_line_error(fn, exc_type, *fragments: str) -> str:
    """``fn()`` raises ``exc_type`` whose message is one bounded line with the fragments."""
    rss0 = peak_rss_mb()
    t0 = time.perf_counter()
    try:
        fn()
    except exc_type as exc:
        msg = str(exc)
    else:
        raise AssertionError(f"{fn} did not raise {exc_type.__name__}")
    assert time.perf_counter() - t0 < MAX_SECONDS
    assert peak_rss_mb() - rss0 < MAX_EXTRA_RSS_MB
    assert "\n" not in msg and len(msg) < 1000, msg[:300]
    for f in fragments:
        assert f in msg, msg
    return msg
