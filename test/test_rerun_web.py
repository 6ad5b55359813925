"""The Rerun recording as a person sees it: Rerun's web viewer in headless Chromium.

A small recording made for the test (the bundled map and 4 s of operating points
ending in chatter, with its warnings) is served by ``rerun --serve-web`` and
rendered by Chromium with software WebGL; the screenshot is then read as pixels:

- the map view's frame (drawn in pure blue) is found, and has the plot frame's
  aspect (speed and depth scaled independently, not a 6:1 strip);
- at data coordinates chosen from the map -- a point well inside an unstable
  interval, one well inside the stable region -- the pixels have the unstable
  fill's and the white paper's colour;
- the last operating point's pixels have the chatter verdict's colour;
- the Warnings panel shows rows of each level logged (ERROR and WARN text).

Screenshots are kept in ``$TEST_ARTIFACTS_DIR/rerun_web/`` (default
``test-artifacts/`` in the work tree).  Skipped, with the reason, only when no
Chromium is installed (``.ci/run`` installs Debian's ``chromium``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from chatter_monitor.core.units import SHOP
from chatter_monitor.monitor.evaluation import CHATTER, ERROR, WARN
from chatter_monitor.monitor.evaluator import Evaluator
from chatter_monitor.recording import palette, rerun_map
from chatter_monitor.recording.map_view import default_view
from chatter_monitor.stability.stability_map import StabilityMap

from rerun_browser import find_chromium, render_until

ROOT = Path(__file__).resolve().parents[1]
BUNDLED_MAP = ROOT / "bags" / "stability_map.json.gz"
T0 = 1_750_000_000_000_000_000
ERROR_TEXT = ((150, 200), (0, 45), (10, 65))      # Rerun's ERROR level text (light theme), RGB ranges
WARN_TEXT = ((170, 255), (110, 200), (0, 60))     # its WARN level text (amber)


def artefact_dir() -> Path:
    d = Path(os.environ.get("TEST_ARTIFACTS_DIR", ROOT / "test-artifacts")) / "rerun_web"
    d.mkdir(parents=True, exist_ok=True)
    return d


def solid_point(smap, frame, view, want_unstable: bool, px_margin: int = 6, away=()):
    """(speed, depth) in the view whose whole neighbourhood of +-px_margin plot pixels
    (in both directions) is unstable (or stable): found on the map, not assumed; at least
    60 plot pixels from the segment between the two points ``away`` (the trajectory)."""
    speeds = smap.speeds[(smap.speeds > view.speed_low_rad_s) & (smap.speeds < view.speed_high_rad_s)]
    dx = (view.speed_high_rad_s - view.speed_low_rad_s) / rerun_map.WIDTH * px_margin
    dy = view.depth_max_m / rerun_map.HEIGHT * px_margin
    # (not too shallow: a cut below 1/1000 of the map's depth range is refused as implausible)
    depths = np.linspace(0.3, 0.9, 25) * view.depth_max_m
    grid = [float(frame.y(frame.units.depth_si(t)))
            for t in rerun_map.nice_ticks(0.0, frame.units.depth(view.depth_max_m), 5)]
    for s in speeds[::3]:
        for d in depths:
            if away and _distance_to_segment(frame.xy(s, d, clamp=False), *(frame.xy(*p) for p in away)) < 60:
                continue
            if any(abs(float(frame.y(d)) - g) < 3 * px_margin for g in grid):
                continue       # (not on a depth gridline)
            stencil = [(s + a * dx, d + b * dy) for a in (-1, 0, 1) for b in (-1, 0, 1)]
            th = smap.system_threshold or math.inf
            if all(view.speed_low_rad_s < x < view.speed_high_rad_s and
                   smap.speed_range[0] <= x <= smap.speed_range[1] and
                   (not smap.is_stable(x, y)) == want_unstable and
                   # below the threshold (above it the verdict is above_threshold, not chatter)
                   x < 0.97 * th for x, y in stencil):
                return float(s), float(d)
    raise AssertionError(f"no {'unstable' if want_unstable else 'stable'} area of {px_margin} px in the view")


def _distance_to_segment(p, a, b) -> float:
    p, a, b = (np.asarray(v, dtype=float) for v in (p, a, b))
    t = np.clip(np.dot(p - a, b - a) / max(np.dot(b - a, b - a), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * (b - a))))


def make_recording(path: Path):
    """4 s at 10 Hz from a stable point into chatter; the warnings as the node logs them."""
    from chatter_monitor.recording.rerun_log import RerunRecorder
    smap = StabilityMap.load(BUNDLED_MAP)
    view = default_view(smap)
    frame = rerun_map.MapFrame(view, SHOP)
    stable = solid_point(smap, frame, view, want_unstable=False)
    chatter = solid_point(smap, frame, view, want_unstable=True)
    # where the fill and the paper are checked: off the trajectory's marker and trail
    checks = (solid_point(smap, frame, view, want_unstable=True, away=(stable, chatter)),
              solid_point(smap, frame, view, want_unstable=False, away=(stable, chatter)))
    # a measured chatter onset where the map said stable, and the map corrected by it
    # (observed_correction_width 0.1): its marker, and the band it added over the map
    from chatter_monitor.monitor.correction import Observation, corrected_map, first_unstable_at
    # (at 40 % of the view's speeds, in the wide stable middle: the band is +-10 % wide)
    onset = (0.4 * view.speed_high_rad_s, 0.4 * view.depth_max_m)
    assert all(smap.is_stable(onset[0] * (1 + a), onset[1] * (1 + b))
               for a in (-0.25, 0.0, 0.25) for b in (-0.2, 0.0, 1.2))
    corrected, _ = corrected_map(smap, [Observation(*onset)], 0.1)
    top = min(first_unstable_at(smap, onset[0]), view.depth_max_m)
    band = (onset[0], onset[1] + 0.5 * (top - onset[1]))       # inside the added band
    assert smap.is_stable(*band) and not corrected.is_stable(*band)
    assert frame.y(onset[1]) - frame.y(band[1]) > 25           # clear of the marker
    evaluator = Evaluator(smap, units=SHOP)
    rec = RerunRecorder("save", path=path, stability_map=smap, units=SHOP, point_period_s=0.0)
    rec.log_observed([(onset[0], onset[1], 1412.0)], T0 + 10 * 100_000_000)
    rec.log_corrected_map(corrected, T0 + 10 * 100_000_000)
    previous, warnings = None, []
    n = 40
    for i in range(n):
        f = min(1.0, i / (n - 10))
        speed = stable[0] + f * (chatter[0] - stable[0])
        depth = stable[1] + f * (chatter[1] - stable[1])
        ev = evaluator.evaluate(speed, depth, T0 + i * 100_000_000)
        rec.log_evaluation(ev, ev.stamp_ns)
        if ev.verdict != previous and ev.level in (WARN, ERROR):
            rec.log_warning(ev.message, ev.stamp_ns, ev.level)
            warnings.append(ev)
        previous = ev.verdict
    rec.log_warning("near limit: test row at WARN level", T0 + n * 100_000_000, WARN)
    rec.close()
    assert ev.verdict == CHATTER
    return smap, view, frame, checks + (onset, band), ev, warnings


def find_frame(img: np.ndarray):
    """Bounding box (x0, y0, x1, y1) of the map view's pure-blue frame, or None."""
    blue = (img[:, :, 0] < 30) & (img[:, :, 1] < 30) & (img[:, :, 2] > 225)
    blue[:, int(img.shape[1] * 0.75):] = False
    ys, xs = np.nonzero(blue)
    if xs.size < 200:
        return None
    return xs.min(), ys.min(), xs.max(), ys.max()


def to_screen(box, px, py):
    x0, y0, x1, y1 = box
    return (int(round(x0 + px / rerun_map.WIDTH * (x1 - x0))),
            int(round(y0 + py / rerun_map.HEIGHT * (y1 - y0))))


def colour_share(img, x, y, color, r=3, tol=12):
    patch = img[y - r:y + r + 1, x - r:x + r + 1, :3].astype(int)
    return float(np.mean(np.all(np.abs(patch - np.asarray(color[:3])) <= tol, axis=2)))


def hanging_labels(img, x_from: int, x_to: int, rows) -> list[float | None]:
    """For each tick row: how far under it (px) the top of the nearest dark text in the
    label column [x_from, x_to) starts, or None when no text starts 0-14 px under it
    (8-9 px at 1600 x 1000: the label's box starts 2 px under its anchor).
    Rerun draws a label below its anchor; a value label must hang under its own tick."""
    col = img[:, max(x_from, 0):max(x_to, 1), :3].astype(int)
    dark = (col.max(axis=2) < 50).any(axis=1)      # the labels' (20, 20, 20), not a tick's
    out = []
    for r in rows:
        r = int(round(r))
        below = [i for i in range(r - 2, r + 15) if 0 < i < dark.size and dark[i] and not dark[i - 1]]
        out.append(float(below[0] - r) if below else None)
    return out


def grid_share(img, row: float, x0: int, x1: int) -> float:
    """Share of the columns [x0, x1) whose pixel within +-1 px of ``row`` is a faint grey
    (the gridline over white or over a fill): r, g, b within 12 of each other, darker
    than the paper; over a coloured fill the line only darkens it, so any darker pixel
    than its neighbours 4 px above and below counts too."""
    r = int(round(row))
    band = img[r - 1:r + 2, x0:x1, :3].astype(int)
    ref = 0.5 * (img[r - 4, x0:x1, :3].astype(int) + img[r + 4, x0:x1, :3].astype(int))
    darker = (band.sum(axis=2) < ref.sum(axis=1)[None, :] - 12).any(axis=0)
    return float(darker.mean())


def count_in_range(region, ranges):
    m = np.ones(region.shape[:2], dtype=bool)
    for ch, (lo, hi) in enumerate(ranges):
        m &= (region[:, :, ch] >= lo) & (region[:, :, ch] <= hi)
    return int(m.sum())


@pytest.mark.slow
def test_map_view_and_warnings_in_the_web_viewer(tmp_path):
    chromium = find_chromium()
    if chromium is None:
        pytest.skip("no Chromium installed (Debian package 'chromium'; .ci/run installs it with apt-get)")
    out = artefact_dir()
    rrd = tmp_path / "web_test.rrd"
    smap, view, frame, (fill_point, paper_point, onset, band), last, warnings = make_recording(rrd)
    # the added band: the correction's orange, alpha-blended over the white paper -- in
    # linear light, as Rerun's renderer blends (sRGB decoded, mixed, encoded again)
    a = palette.CORRECTED_FILL[3] / 255.0

    def to_linear(c):
        c = c / 255.0
        return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4

    def to_srgb(v):
        return 255.0 * (12.92 * v if v <= 0.0031308 else 1.055 * v ** (1 / 2.4) - 0.055)
    band_rgb = tuple(to_srgb(a * to_linear(c) + (1 - a) * 1.0) for c in palette.CORRECTED_FILL[:3])
    assert warnings, "the trajectory must produce at least one warning"

    def measure(img):
        box = find_frame(img)
        if box is None:
            return None
        fill_xy = to_screen(box, *frame.xy(*fill_point, clamp=False))
        paper_xy = to_screen(box, *frame.xy(*paper_point, clamp=False))
        point_xy = to_screen(box, *frame.xy(last.spindle_speed_rad_s, last.depth_of_cut_m))
        right = img[:, box[2] + 20:, :]
        u = frame.units
        ticks = rerun_map.nice_ticks(0.0, u.depth(view.depth_max_m), 5)
        rows = [to_screen(box, 0, float(frame.y(u.depth_si(t))))[1] for t in ticks]
        lx0 = to_screen(box, -rerun_map.GRID_LABEL_REACH, 0)[0]
        lx1 = to_screen(box, -15, 0)[0]
        inner = [r for r, t in zip(rows, ticks) if 0 < t < u.depth(view.depth_max_m)]
        return {
            "depth labels under their ticks, px": hanging_labels(img, lx0, lx1, rows),
            "depth gridlines, share of the frame": [round(grid_share(img, r, box[0] + 4, box[2] - 4), 2)
                                                    for r in inner],
            "frame aspect": (box[2] - box[0]) / max(1, box[3] - box[1]),
            "unstable fill": colour_share(img, *fill_xy, palette.UNSTABLE_FILL, r=2),
            "stable paper": colour_share(img, *paper_xy, (255, 255, 255), r=2),
            # (points are shaded like spheres: darker towards the rim)
            "operating point": colour_share(img, *point_xy, palette.VERDICT_COLORS[CHATTER], r=2, tol=45),
            "observed onset": colour_share(img, *to_screen(box, *frame.xy(*onset)),
                                           palette.OBSERVED_MARK, r=1, tol=45),
            "corrected band": colour_share(img, *to_screen(box, *frame.xy(*band)), band_rgb, r=2,
                                           tol=20),
            "ERROR rows": count_in_range(right, ERROR_TEXT),
            "WARN rows": count_in_range(right, WARN_TEXT),
        }

    def done(c):
        return (c["unstable fill"] > 0.9 and c["stable paper"] > 0.9 and c["operating point"] > 0.5
                and c["ERROR rows"] > 15 and c["WARN rows"] > 15 and c["observed onset"] > 0.5
                and c["corrected band"] > 0.9)

    checks, shot = render_until(chromium, rrd, out / "rerun_web_viewer.png", measure, done, tmp_path)
    (out / "checks.txt").write_text("\n".join(f"{k}: {v}" for k, v in checks.items()) + "\n")
    assert checks, f"the map view's frame never appeared (screenshot {shot})"
    assert checks["frame aspect"] == pytest.approx(rerun_map.WIDTH / rerun_map.HEIGHT, rel=0.03), checks
    assert checks["unstable fill"] > 0.9, (checks, shot)
    assert checks["stable paper"] > 0.9, (checks, shot)
    assert checks["operating point"] > 0.5, (checks, shot)
    assert checks["observed onset"] > 0.5, (checks, shot)
    assert checks["corrected band"] > 0.9, (checks, shot)
    assert checks["ERROR rows"] > 15 and checks["WARN rows"] > 15, (checks, shot)
    # each depth label hangs just under its own tick, which runs on across the frame as a
    # gridline (Rerun draws labels below their anchors: centred on the tick they sat 13
    # px low, between two values)
    under = checks["depth labels under their ticks, px"]
    assert under and all(v is not None and 0 <= v <= 12 for v in under), (checks, shot)
    assert all(g > 0.8 for g in checks["depth gridlines, share of the frame"]), (checks, shot)


def test_the_web_server_leaves_no_process_behind(tmp_path):
    """``rerun --serve-web`` runs the viewer binary as a child of a Python wrapper: closing
    the server must end both (a leaked binary kept serving at 40-70 % of a core)."""
    import subprocess
    from rerun_browser import RerunWebServer
    import rerun as rr
    rrd = tmp_path / "empty.rrd"
    rec = rr.RecordingStream("chatter_monitor_leak_test")
    rec.save(str(rrd))
    rec.log("x", rr.TextLog("hello"))
    rec.flush()
    server = RerunWebServer(rrd, tmp_path / "serve.log")
    port = str(server.web_port)
    server.close()
    left = subprocess.run(["pgrep", "-f", f"--web-viewer-port {port}"], capture_output=True, text=True)
    assert left.stdout.strip() == "", f"left running: {left.stdout}"


def make_vibration_recording(path: Path):
    """0.6 s of a 20 kHz signal with forced harmonics and a chatter line at 1234.5 Hz through
    the detector, logged as the node logs it (map view beside it)."""
    from chatter_monitor.detection.detector import ChatterDetector, DetectorSettings
    from chatter_monitor.recording.rerun_log import RerunRecorder
    from chatter_monitor.recording.rerun_vibration import VibrationRerun
    from test_vibration_recording import FS, chatter_signal
    det = ChatterDetector(DetectorSettings(FS, 8))
    det.set_speed(3000.0, 0.0)
    x = chatter_signal()
    rec = RerunRecorder("save", path=path, stability_map=StabilityMap.load(BUNDLED_MAP), units=SHOP,
                        vibration=True)
    vr = VibrationRerun(rec, spectrum_period_s=0.1)
    for i in range(0, x.size, 1024):
        st = det.add_chunk(x[i:i + 1024])
        vr.log(st, det.spectrum, T0 + int(st.t_s * 1e9))
    rec.close()
    assert det.state.chatter and det.spectrum.peak_hz == pytest.approx(1234.5, abs=3.0)
    return det


def find_spectrum_frame(img: np.ndarray):
    """Bounding box of the spectrum's dark-grey frame in the right third of the screen."""
    from chatter_monitor.recording.rerun_vibration import FRAME_COLOR
    part = img[:, int(img.shape[1] * 0.66):, :].astype(int)
    m = np.all(np.abs(part - np.asarray(FRAME_COLOR[:3])) <= 8, axis=2)
    rows, cols = np.nonzero(m.sum(axis=1) > 200)[0], np.nonzero(m.sum(axis=0) > 120)[0]
    if rows.size < 2 or cols.size < 2:
        return None
    off = int(img.shape[1] * 0.66)
    return cols.min() + off, rows.min(), cols.max() + off, rows.max()


@pytest.mark.slow
def test_vibration_spectrum_is_readable_in_the_web_viewer(tmp_path):
    """The spectrum panel as a person sees it: a landscape plot frame (not the thin,
    upside-down strip that kHz x dB in Rerun's 1:1 2-D view gave); the red threshold line
    at 15 dB of the frame's dB scale, the floor line below it, and the spectrum's blue
    line rising above the threshold at the chatter frequency only."""
    chromium = find_chromium()
    if chromium is None:
        pytest.skip("no Chromium installed (Debian package 'chromium'; .ci/run installs it with apt-get)")
    from chatter_monitor.recording import rerun_vibration as rv

    out = artefact_dir()
    rrd = tmp_path / "vibration.rrd"
    det = make_vibration_recording(rrd)

    def measure(img):
        box = find_spectrum_frame(img)
        if box is None:
            return None
        x0, y0, x1, y1 = box
        inner = img[y0 + 3:y1 - 2, x0 + 3:x1 - 2]
        red = np.all(np.abs(inner - np.asarray(rv.THRESHOLD_COLOR[:3])) <= 30, axis=2)
        red_rows = np.nonzero(red.sum(axis=1) > 0.6 * inner.shape[1])[0]
        blue = np.all(np.abs(inner - np.asarray(rv.PSD_COLOR[:3])) <= 35, axis=2)
        scale = (y1 - y0) / rv.SPECTRUM_HEIGHT
        f_top = float(det.spectrum.freqs_hz[-1])
        thr_row = float(red_rows.mean()) if red_rows.size else -1.0
        above = blue[:max(int(thr_row) - 3, 0), :]
        from chatter_monitor.recording.rerun_map import GRID_LABEL_REACH, nice_ticks
        db_ticks = nice_ticks(rv.Y_MIN_DB, rv.Y_MAX_DB, 8)
        rows = [y0 + float(rv.y_of_db(t)) * scale for t in db_ticks]
        lx0, lx1 = int(x0 - GRID_LABEL_REACH * scale), int(x0 - 15 * scale)
        return {
            # (the interior ticks: the bottom one's label meets the frequency axis's "0")
            "dB labels under their ticks, px": hanging_labels(
                img, lx0, lx1, [r for r, t in zip(rows, db_ticks) if rv.Y_MIN_DB < t < rv.Y_MAX_DB]),
            "dB gridlines, share of the frame": [round(grid_share(img, r, x0 + 4, x1 - 4), 2)
                                                 for r, t in zip(rows, db_ticks)
                                                 if rv.Y_MIN_DB < t < rv.Y_MAX_DB],
            "frame aspect": (x1 - x0) / max(1, y1 - y0),
            "threshold row": thr_row,
            "expected threshold row": float(rv.y_of_db(det.settings.threshold_db) * scale - 3),
            "blue above threshold, columns": np.nonzero(above.any(axis=0))[0].tolist(),
            "chatter column": int(rv.x_of_hz(1234.5, f_top) * (x1 - x0) / rv.SPECTRUM_WIDTH) - 3,
            "blue below threshold": int(blue[int(thr_row) + 3:, :].sum()) if red_rows.size else 0,
        }

    checks, shot = render_until(chromium, rrd, out / "rerun_web_vibration.png", measure,
                                lambda c: c["threshold row"] >= 0 and c["blue above threshold, columns"],
                                tmp_path)
    (out / "checks_vibration.txt").write_text("\n".join(f"{k}: {v}" for k, v in checks.items()) + "\n")
    assert checks, f"the spectrum's frame never appeared (screenshot {shot})"
    assert checks["frame aspect"] == pytest.approx(rv.SPECTRUM_WIDTH / rv.SPECTRUM_HEIGHT, rel=0.05), checks
    assert checks["threshold row"] == pytest.approx(checks["expected threshold row"], abs=4), checks
    cols = checks["blue above threshold, columns"]
    assert cols and all(abs(c - checks["chatter column"]) <= 8 for c in cols), checks
    assert checks["blue below threshold"] > 500, checks
    under = checks["dB labels under their ticks, px"]
    assert under and all(v is not None and 0 <= v <= 12 for v in under), (checks, shot)
    assert all(g > 0.6 for g in checks["dB gridlines, share of the frame"]), (checks, shot)
