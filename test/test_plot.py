"""The lobe diagram picture, read back as pixels at known data coordinates.

Expectations come from the map being drawn (its intervals, threshold, pockets),
never from pinned numbers: the bundled map is regenerated when the physics changes.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from chatter_monitor.cli.main import main
from chatter_monitor.core.units import SHOP, SI, DisplayUnits
from chatter_monitor.monitor.evaluation import CHATTER, STABLE
from chatter_monitor.recording import palette
from chatter_monitor.recording.map_view import MapView, default_view, map_pockets, nice_ceiling
from chatter_monitor.recording.plots import OperatingPoints, draw_campbell, lobe_figure, save_figure
from chatter_monitor.stability.stability_map import LobeCurve, StabilityMap

ROOT = Path(__file__).resolve().parents[1]
BUNDLED_MAP = ROOT / "bags" / "stability_map.json.gz"
SWEEP = ROOT / "bags" / "speed_sweep"


@pytest.fixture(scope="module")
def bundled():
    return StabilityMap.load(BUNDLED_MAP)


def render(fig, ax, path):
    """Save and return (pixels RGB, data -> pixel function)."""
    from PIL import Image
    fig.canvas.draw()
    height = fig.canvas.get_width_height()[1]
    trans = ax.transData

    def to_px(x, y):
        px, py = trans.transform((x, y))
        return int(round(px)), int(round(height - py))
    save_figure(fig, path)
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    assert img.shape[0] == height
    return img, to_px


def share(img, xy, color, r=2, tol=14):
    x, y = xy
    patch = img[y - r:y + r + 1, x - r:x + r + 1]
    return float(np.mean(np.all(np.abs(patch - np.asarray(color[:3])) <= tol, axis=2)))


def solid(smap, view, unstable: bool, frac=0.012):
    """A (speed, depth) whose neighbourhood (+-frac of the axes) is all unstable / all stable."""
    ds = (view.speed_high_rad_s - view.speed_low_rad_s) * frac
    dd = (view.depth_max_m - view.depth_min_m) * frac * 1.6
    th = smap.system_threshold or math.inf
    for s in np.linspace(view.speed_low_rad_s, view.speed_high_rad_s, 120)[3:-3]:
        for d in np.linspace(view.depth_max_m * 0.1, view.depth_max_m * 0.9, 30):
            if s > 0.97 * th and (not unstable or s < 1.03 * th or 0.3 < d / view.depth_max_m < 0.7):
                continue    # the threshold line and its label (middle height) are drawn there
            pts = [(s + a * ds, d + b * dd) for a in (-1, 0, 1) for b in (-1, 0, 1)]
            if all((not smap.is_stable(x, y)) == unstable for x, y in pts):
                return float(s), float(d)
    raise AssertionError("no such area in view")


def test_fill_and_paper_at_map_coordinates(bundled, tmp_path):
    fig, ax, _ = lobe_figure(bundled, units=SHOP)
    view = default_view(bundled)
    img, to_px = render(fig, ax, tmp_path / "map.png")
    for unstable, color in ((True, palette.UNSTABLE_FILL), (False, (255, 255, 255))):
        s, d = solid(bundled, view, unstable)
        xy = to_px(SHOP.speed(s), SHOP.depth(d))
        assert share(img, xy, color, r=1) == 1.0, (unstable, s, d, img[xy[1], xy[0]])


def test_default_depth_axis_is_a_few_critical_depths_and_full_map_on_request(bundled):
    view = default_view(bundled)
    assert view.depth_max_m == pytest.approx(min(bundled.depth_max, nice_ceiling(4 * bundled.critical_depth)))
    assert 4 * bundled.critical_depth <= view.depth_max_m < 8 * bundled.critical_depth
    fig, ax, _ = lobe_figure(bundled, units=SHOP)
    assert ax.get_ylim() == pytest.approx((0.0, SHOP.depth(view.depth_max_m)))
    assert ax.get_xlabel() == "spindle speed (rpm)" and ax.get_ylabel() == "axial depth of cut (mm)"
    log = MapView(*bundled.speed_range, bundled.depth_max, log_depth=True)
    fig, ax, _ = lobe_figure(bundled, units=SI, view=log)
    assert ax.get_yscale() == "log"
    assert ax.get_ylim()[1] == pytest.approx(bundled.depth_max)
    assert ax.get_xlabel() == "spindle speed (rad/s)" and ax.get_ylabel() == "axial depth of cut (m)"


def test_bag_points_coloured_by_verdict_and_axes_around_them(bundled, tmp_path):
    from chatter_monitor.cli.plot import bag_points
    pts = bag_points(SWEEP, bundled)
    view = default_view(bundled, speeds_rad_s=pts.speeds_rad_s, depths_m=pts.depths_m)
    assert view.depth_max_m >= pts.depths_m.max() * 1.3 - 1e-12
    assert view.speed_low_rad_s <= pts.speeds_rad_s.min() and view.speed_high_rad_s >= pts.speeds_rad_s.max()
    fig, ax, _ = lobe_figure(bundled, units=SHOP, view=view, points=pts, pockets=0)
    img, to_px = render(fig, ax, tmp_path / "bag.png")
    verdicts = np.asarray(pts.verdicts)
    seen = set()
    for verdict in (STABLE, CHATTER):
        run = [i for i in range(30, len(verdicts) - 30) if np.all(verdicts[i - 30:i + 30] == verdict)]
        assert run, f"the bag has a long {verdict} stretch"
        i = run[len(run) // 2]
        xy = to_px(SHOP.speed(pts.speeds_rad_s[i]), SHOP.depth(pts.depths_m[i]))
        assert share(img, xy, palette.VERDICT_COLORS[verdict], r=1, tol=20) >= 0.5, (verdict, img[xy[1], xy[0]])
        seen.add(verdict)
    assert seen == {STABLE, CHATTER}


def synthetic_map(spindle=(200.0, 1500.0)):
    """Hand-made map: one lobe (unstable above 2 mm at 600-900 rad/s, above 5 mm elsewhere),
    threshold 1800 rad/s (unstable from 0 above it), spindle range given."""
    speeds = np.linspace(100.0, 2000.0, 96)
    intervals = []
    for s in speeds:
        if s >= 1800:
            intervals.append([[0.0, 0.01]])
        elif 600 <= s <= 900:
            intervals.append([[0.002, 0.01]])
        else:
            intervals.append([[0.005, 0.01]])
    lobe = speeds[(speeds >= 600) & (speeds <= 900)]
    return StabilityMap(speeds=speeds, depth_max=0.01, intervals=intervals, system_threshold=1800.0,
                        critical_depth=0.002, spindle_range=spindle,
                        lobes=[LobeCurve("lobe", 3, lobe, np.full(lobe.size, 0.002), lobe * 10)])


def test_threshold_high_speed_region_spindle_range_and_pockets():
    smap = synthetic_map()
    view = MapView(100.0, 2000.0, 0.008)
    fig, ax, _ = lobe_figure(smap, units=SI, view=view, pockets=2)
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        img, to_px = render(fig, ax, Path(d) / "p.png")
    # above the threshold: unstable from zero depth (fill); below it between the lobes: paper
    assert share(img, to_px(1900.0, 0.001), palette.UNSTABLE_FILL, tol=40) == 1.0
    # the spindle cannot run below 200 rad/s: shaded grey where the map is stable
    shade = img[to_px(150.0, 0.001)[1], to_px(150.0, 0.001)[0]]
    assert np.all(np.abs(shade - 229) < 20) and not np.all(shade == 255), shade
    assert share(img, to_px(1060.0, 0.0013), (255, 255, 255), r=1, tol=3) == 1.0
    # threshold line: its colour in the column at 1800 rad/s
    x = to_px(1800.0, 0.004)[0]
    column = img[:, x - 1:x + 2]
    assert np.any(np.all(np.abs(column - np.asarray(palette.THRESHOLD_LINE[:3])) < 30, axis=2))
    # pockets: inside the spindle range and below 0.9 x threshold, the deepest first
    pockets = map_pockets(smap, count=2)
    assert pockets and all(200.0 <= p.centre_speed_rad_s <= 1500.0 for p in pockets)
    assert pockets[0].max_stable_depth_m == pytest.approx(0.005)
    p = pockets[0]
    mark = to_px(p.centre_speed_rad_s, p.max_stable_depth_m)
    assert share(img, (mark[0], mark[1] - 4), palette.POCKET_MARK, r=1, tol=30) > 0.5


def test_campbell_panel_marks_critical_speed_and_thresholds(tmp_path):
    from chatter_monitor.model import config as config_mod
    from chatter_monitor.model.rotor import RotorModel
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    model = RotorModel(config_mod.load(ROOT / "config" / "example2_solid.yaml"))
    thr = model.run_thresholds()
    top = max(t for t in thr.mode_thresholds if t is not None)
    camp = model.run_campbell(np.linspace(0.0, 1.05 * top, 400))
    fig, ax = plt.subplots(figsize=(10, 5), dpi=100)
    draw_campbell(ax, camp, thr, units=SHOP)
    img, to_px = render(fig, ax, tmp_path / "campbell.png")
    cs = thr.critical_speed
    assert share(img, to_px(SHOP.speed(cs), cs / (2 * np.pi)), (0, 0, 0), r=1, tol=60) > 0.5
    j = thr.governing_mode - 1
    x = to_px(SHOP.speed(thr.system_threshold), 0)[0]
    color = np.array(matplotlib.colors.to_rgb(ax.get_lines()[2 * j].get_color())) * 255
    column = img[:, x - 1:x + 2]
    assert np.any(np.all(np.abs(column - color) < 40, axis=2)), "governing mode's threshold line"
    labels = [t.get_text() for t in ax.texts]
    assert any(f"FW{j + 1} threshold {SHOP.speed_text(thr.system_threshold)}" in t for t in labels)
    assert any(t.startswith(f"critical speed {SHOP.speed_text(cs)}") for t in labels)


def test_cli_writes_png_svg_html_and_reports_bad_input(tmp_path, capsys):
    png, svg, page = tmp_path / "a.png", tmp_path / "a.svg", tmp_path / "a.html"
    assert main(["plot", str(BUNDLED_MAP), "-o", str(png), "--bag", str(SWEEP)]) == 0
    out = capsys.readouterr().out
    assert "rpm" in out and "mm" in out
    from PIL import Image
    assert Image.open(png).size[0] >= 1000
    assert main(["plot", str(BUNDLED_MAP), "-o", str(svg), "--speed-unit", "rad_s", "--depth-unit", "m",
                 "--depth-max", "0.00005"]) == 0
    root = ET.parse(svg).getroot()
    assert root.tag.endswith("svg")
    assert "rad/s" in svg.read_text()
    assert main(["plot", str(BUNDLED_MAP), "-o", str(page), "--log-depth"]) == 0
    text = page.read_text()
    assert text.startswith("<!DOCTYPE html>") and "<svg" in text and "critical depth" in text
    assert "http://" not in text.split("<svg", 1)[0] and "<script" not in text and "<link" not in text
    capsys.readouterr()
    assert main(["plot", str(BUNDLED_MAP), "-o", str(tmp_path / "a.jpg")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown picture type '.jpg'" in err
    assert main(["plot", str(BUNDLED_MAP), "-o", str(png), "--depth-max", "-1"]) == 2
    assert "--depth-max: must be a positive depth in mm, got -1" in capsys.readouterr().err


def test_demo_pictures_one_per_bag_with_its_points(bundled, tmp_path):
    from PIL import Image
    from chatter_monitor.cli.plot import bag_pictures
    (path,) = bag_pictures(bundled, [ROOT / "bags" / "depth_step"], tmp_path)
    assert path.name == "lobes_depth_step.png"
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    for verdict in (STABLE, CHATTER):     # the bag steps from stable into chatter
        color = np.asarray(palette.VERDICT_COLORS[verdict][:3])
        assert np.count_nonzero(np.all(np.abs(img - color) <= 3, axis=2)) > 20, verdict


def test_a_curve_stored_as_branches_draws_no_chord_across_stable_ground(tmp_path):
    """The solver stores a lobe index as a point set (branches interleaved: speeds jump back
    from the top of the range to its bottom); drawn in storage order it crossed the stable
    band of the bundled map at 0.03 mm.  The lines drawn are the edges of the unstable
    intervals, so nothing joins the two stretches across the stable pocket between them."""
    speeds = np.linspace(1000.0, 2000.0, 101)
    lo, hi = speeds[:10], speeds[-10:]
    curve = LobeCurve(kind="lobe", index=1, speeds_rad_s=np.concatenate([hi, lo]),
                      depths_m=np.concatenate([np.full(10, 0.9e-3), np.full(10, 0.1e-3)]),
                      chatter_frequencies_rad_s=np.full(20, 3000.0))
    first = np.full(speeds.size, np.inf)
    first[:10], first[-10:] = 0.1e-3, 0.9e-3
    smap = StabilityMap(speeds=speeds, depth_max=1e-3, intervals=[
        np.array([[f, 1e-3]]) if math.isfinite(f) else np.zeros((0, 2)) for f in first], lobes=[curve])
    from chatter_monitor.recording.map_view import boundary_segments
    seg = boundary_segments(smap)
    # the edges of the two unstable stretches (9 segments each), nothing across the pocket
    assert seg.shape == (18, 2, 2)
    assert np.all(np.abs(seg[:, 1, 0] - seg[:, 0, 0]) < 11.0)
    assert set(np.round(seg[:, :, 1].ravel(), 9)) == {0.1e-3, 0.9e-3}
    view = MapView(speed_low_rad_s=1000.0, speed_high_rad_s=2000.0, depth_max_m=1e-3)
    fig, ax, _ = lobe_figure(smap, units=SI, view=view, pockets=0)
    img, to_px = render(fig, ax, tmp_path / "chord.png")
    # the chord would pass through the middle of the map at half the depth
    assert share(img, to_px(1500.0, 0.5e-3), palette.LOBE_LINE, r=3, tol=40) == 0.0
