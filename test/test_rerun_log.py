"""RerunRecorder: .rrd contents read back, modes, unreachable viewers, bounded close."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import textwrap
import time
import uuid
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.monitor.evaluation import (ABOVE_THRESHOLD, CHATTER, ERROR, INVALID_INPUT, NEAR_LIMIT, OK, STABLE,
                                        WARN, Evaluation)
from chatter_monitor.recording.rerun_log import SERIES, RerunRecorder, _nice_ticks, normalise_mode
from chatter_monitor.stability.stability_map import LobeCurve, StabilityMap

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

T0 = 1_750_000_000_000_000_000
MS = 1_000_000


def small_map() -> StabilityMap:
    speeds = np.linspace(500.0, 6000.0, 40)
    lower = 0.002 + 0.001 * np.sin(speeds / 700.0)
    intervals = [np.array([[lo, 0.006], [0.008, 0.01]]) for lo in lower]
    return StabilityMap(speeds=speeds, depth_max=0.01, intervals=intervals, system_threshold=5200.0,
                        lobes=[LobeCurve("lobe", 0, speeds, lower, speeds * 8),
                               LobeCurve("high_speed", 1, speeds[-5:], lower[-5:], speeds[-5:])])


def ev(verdict=STABLE, level=OK, speed=1000.0, depth=0.001, **kw) -> Evaluation:
    fields = dict(verdict=verdict, level=level, message=verdict, spindle_speed_rad_s=speed,
                  depth_of_cut_m=depth, limit_depth_m=0.002, depth_margin=0.5,
                  instability_threshold_rad_s=5200.0, threshold_margin=0.8,
                  recommended_spindle_speed_rad_s=None)
    fields.update(kw)
    return Evaluation(**fields)


def rrd_rows(path) -> dict[tuple[str, bool], int]:
    """(entity path, static) -> number of rows, from the store summary."""
    rows: dict[tuple[str, bool], int] = defaultdict(int)
    for line in RrdReader(path).stream().collect().summary().splitlines():
        m = re.match(r"(\S+)\s+rows=(\d+)\s+static=(True|False)", line)
        if m:
            rows[(m.group(1), m.group(3) == "True")] += int(m.group(2))
    return dict(rows)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_save_writes_map_series_points_and_warnings(tmp_path):
    path = tmp_path / "sub" / "run.rrd"
    rec = RerunRecorder("save", path=path, stability_map=small_map(), point_period_s=0.05,
                        recording_id=uuid.uuid4().hex)
    assert rec.healthy and rec.status == f"rerun: saving to {path}"
    n = 1000                                   # 1 s at 1 kHz
    for i in range(n):
        verdict, level = (NEAR_LIMIT, WARN) if 400 <= i < 600 else (STABLE, OK)
        rec.log_evaluation(ev(verdict, level, speed=1000.0 + i), T0 + i * MS)
        if i % 50 == 49:
            rec.flush()                        # the node's 20 Hz timer
    rec.log_evaluation(ev(INVALID_INPUT, ERROR, speed=None, depth=None, limit_depth_m=None, depth_margin=None,
                          threshold_margin=None), T0 + n * MS)
    rec.log_warning("near the stability limit: go to 1100 rad/s", T0 + 400 * MS, WARN)
    rec.log_warning("chatter", T0 + 700 * MS, "error")
    rec.close()
    rec.close()                                # idempotent
    rows = rrd_rows(path)

    for key in SERIES:
        assert rows[(f"/{key}", True)] == 1    # SeriesLines styling, static
    assert rows[("/cell/spindle/speed_rpm", False)] == n
    assert rows[("/cell/stability/level", False)] == n + 1
    assert rows[("/cell/cut/depth_mm", False)] == n          # the invalid row has no depth
    assert ("/cell/spindle/recommended_speed_rpm", False) not in rows   # always None here
    # one point per 50 ms plus the two verdict changes (at 400 and 600 ms fall on the grid)
    assert rows[("/map/operating_point", False)] == 20
    assert rows[("/map/trail", False)] == 20
    assert rows[("/map/readout", False)] == 20
    # the two warnings and the timed start row; nothing static on the warnings entity
    assert rows[("/cell/warnings", False)] == 3
    assert ("/cell/warnings", True) not in rows
    for static in ("/map/unstable", "/map/lobes", "/map/threshold",
                   "/map/frame", "/map/ticks", "/map/tick_labels", "/map/axis_titles"):
        assert rows[(static, True)] == 1, static
    assert RrdReader(path).blueprints(), "blueprint sent"


def test_verdict_changes_add_points_between_periods(tmp_path):
    path = tmp_path / "v.rrd"
    with RerunRecorder("save", path=path, point_period_s=10.0) as rec:
        for i, verdict in enumerate([STABLE, STABLE, CHATTER, CHATTER, ABOVE_THRESHOLD, STABLE]):
            rec.log_evaluation(ev(verdict, speed=1000.0 + i), T0 + i * MS)
    rows = rrd_rows(path)
    assert rows[("/map/operating_point", False)] == 4
    assert ("/map/unstable", True) not in rows          # no map given: no static map


def test_log_evaluation_flushes_itself_when_the_buffer_is_full(tmp_path):
    path = tmp_path / "b.rrd"
    rec = RerunRecorder("save", path=path, max_buffer_rows=100)
    for i in range(250):
        rec.log_evaluation(ev(), T0 + i * MS)
    assert len(rec._times) == 50
    rec.close()
    assert rrd_rows(path)[("/cell/spindle/speed_rpm", False)] == 250


def test_modes_are_normalised():
    assert normalise_mode(False) == "off" and normalise_mode(None) == "off"
    assert normalise_mode(" Save ") == "save"
    for bad in (True, "on", "file", 1):
        with pytest.raises(ConfigError, match="rerun_mode: .* is not one of off, spawn, connect, save"):
            normalise_mode(bad)
    with pytest.raises(ConfigError, match="rerun_path: required"):
        RerunRecorder("save")
    with pytest.raises(ConfigError, match="rerun_url: 'http://x:1' must start with"):
        RerunRecorder("connect", url="http://x:1")


def test_off_mode_is_a_no_op():
    rec = RerunRecorder(False, stability_map=small_map())
    assert rec.mode == "off" and rec.healthy and rec.status == "off" and not rec.enabled
    rec.log_evaluation(ev(), T0)
    rec.log_warning("x", T0)
    rec.flush()
    rec.close()
    rec.close()


def test_save_to_an_unwritable_place_reports_and_keeps_going(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rec = RerunRecorder("save", path=blocker / "out.rrd", stability_map=small_map())
    assert not rec.healthy and rec.error.startswith("rerun: cannot save to")
    rec.log_evaluation(ev(), T0)
    assert rec.dropped_rows == 1 and not rec._times        # dropped, not buffered in memory
    rec.flush()
    rec.close()


def test_connect_to_nowhere_does_not_raise_and_close_is_bounded():
    url = f"rerun+http://127.0.0.1:{free_port()}/proxy"
    started = time.monotonic()
    rec = RerunRecorder("connect", url=url, stability_map=small_map(), close_timeout_s=1.0)
    assert time.monotonic() - started < 5.0          # start never waits for the viewer
    for i in range(2000):
        rec.log_evaluation(ev(), T0 + i * MS)
    rec.log_warning("w", T0, WARN)
    rec.flush()
    deadline = time.monotonic() + 10
    while rec.healthy and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not rec.healthy
    assert rec.status.startswith(f"rerun: no viewer at {url}") and "dropping data" in rec.status
    assert rec.dropped_rows >= 2000
    started = time.monotonic()
    rec.close()
    assert time.monotonic() - started < 10.0


def test_a_peer_that_accepts_and_never_reads_is_unhealthy_and_does_not_hold_the_exit(tmp_path):
    """A port that accepts the TCP connection and never reads (a hung viewer): the status
    says the data does not arrive, close() is bounded, and the process exits at once after
    it -- rerun's own atexit flush, which has no timeout, held it until the peer went away
    (a node after SIGINT: killed 90 s later)."""
    script = tmp_path / "client.py"
    script.write_text(textwrap.dedent(f"""
        import socket, sys, threading, time
        sys.path.insert(0, {str(ROOT)!r})
        srv = socket.socket(); srv.bind(("127.0.0.1", 0)); srv.listen(8)
        held = []
        threading.Thread(target=lambda: [held.append(srv.accept()) for _ in range(8)],
                         daemon=True).start()
        from chatter_monitor.recording.rerun_log import RerunRecorder
        from chatter_monitor.stability.stability_map import StabilityMap
        url = f"rerun+http://127.0.0.1:{{srv.getsockname()[1]}}/proxy"
        smap = StabilityMap.load({str(ROOT / "bags" / "stability_map.json.gz")!r})
        rec = RerunRecorder("connect", url=url, stability_map=smap, close_timeout_s=1.0)
        deadline = time.monotonic() + 20
        while rec.healthy and time.monotonic() < deadline:
            time.sleep(0.05)
        print("STATUS", rec.status, flush=True)
        rec.close()
        print("CLOSED", flush=True)
    """))
    started = time.monotonic()
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    took = time.monotonic() - started
    assert "accepts the connection but does not take the data" in r.stdout, r.stdout + r.stderr
    assert "CLOSED" in r.stdout and r.returncode == 0
    assert took < 40, took


def test_connect_streams_to_a_live_grpc_proxy():
    port = free_port()
    proxy = rr.RecordingStream("test_proxy", recording_id=uuid.uuid4().hex)
    proxy.serve_grpc(grpc_port=port)
    try:
        rec = RerunRecorder("connect", url=f"rerun+http://127.0.0.1:{port}/proxy", stability_map=small_map())
        deadline = time.monotonic() + 10
        while not rec._connected and time.monotonic() < deadline:
            time.sleep(0.02)
        assert rec.healthy and rec.status == f"rerun: streaming to rerun+http://127.0.0.1:{port}/proxy"
        for i in range(500):
            rec.log_evaluation(ev(), T0 + i * MS)
        rec.flush()
        rec.close()
        assert rec.healthy
    finally:
        proxy.disconnect()


def test_spawn_without_display_or_viewer_reports_instead_of_crashing(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    rec = RerunRecorder("spawn", spawn_port=free_port(), stability_map=small_map())
    rec._thread.join(10)
    assert not rec.healthy
    assert rec.error.startswith("rerun: cannot spawn a viewer: no")
    rec.log_evaluation(ev(), T0)
    rec.flush()
    started = time.monotonic()
    rec.close()
    assert time.monotonic() - started < 10.0


def test_nice_ticks():
    assert _nice_ticks(0.5, 6.0) == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert _nice_ticks(0.0, 10.0) == [0.0, 2.0, 4.0, 6.0, 8.0, 10.0]
    assert _nice_ticks(3.0, 3.0) == [3.0]


def test_flush_from_another_thread_keeps_rows_aligned(tmp_path):
    import threading
    path = tmp_path / "t.rrd"
    rec = RerunRecorder("save", path=path)
    stop = threading.Event()

    def timer():
        while not stop.is_set():
            rec.flush()
            time.sleep(0.001)

    worker = threading.Thread(target=timer)
    worker.start()
    for i in range(5000):
        rec.log_evaluation(ev(speed=1000.0 + i), T0 + i * MS)
    stop.set()
    worker.join()
    rec.close()
    assert rec.healthy, rec.error
    rows = rrd_rows(path)
    assert rows[("/cell/spindle/speed_rpm", False)] == rows[("/cell/cut/depth_mm", False)] == 5000
