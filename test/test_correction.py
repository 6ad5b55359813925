"""The map corrected by observed chatter onsets (monitor/correction.py), on the hand-built
map of ``synthetic_maps`` (every 100 rad/s, first unstable depth 1 mm almost everywhere,
3 mm in the pocket at 1000-1200 rad/s, 0.85 mm at 1500, unstable from zero depth above
the 1800 rad/s threshold).  The expected depths follow from the documented rule by hand:
s = b_o / L_o, weight 1 within h x speed, 2 - d / (h x speed) out to twice that."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.monitor.correction import (Observation, corrected_map, first_unstable_at,
                                                observations_from_file)
from chatter_monitor.monitor.evaluator import Evaluator
from chatter_monitor.monitor.observed import ObservedPoint, append_point
from synthetic_maps import MM, make_map


def firsts(m):
    return dict(zip(m.speeds.tolist(), np.minimum(m.first_unstable_depth, m.depth_max).tolist()))


def test_full_scaling_near_the_observation_and_the_taper_beyond():
    m = make_map()
    c, applied = corrected_map(m, [Observation(700.0, 0.6 * MM)], 0.2)
    assert applied[0].scale == pytest.approx(0.6)
    f0, f1 = firsts(m), firsts(c)
    # within 0.2 x 700 = 140 rad/s: the full factor 0.6
    for s in (600.0, 700.0, 800.0):
        assert f1[s] == pytest.approx(0.6 * MM)
    # 900 rad/s: d = 200 / 140, weight 2 - d = 0.5714, s = 1 - 0.5714 x 0.4
    assert f1[900.0] == pytest.approx((1 - (2 - 200 / 140) * 0.4) * MM)
    assert f1[500.0] == pytest.approx((1 - (2 - 200 / 140) * 0.4) * MM)
    # beyond 280 rad/s nothing changes
    for s in (100.0, 200.0, 300.0, 1000.0, 1100.0, 1500.0, 1900.0):
        assert f1[s] == f0[s]
    assert m.first_unstable_depth[6] == pytest.approx(1 * MM)       # the model map untouched
    assert "corrected by 1 observed chatter onset" in c.notes[-1]


def test_between_grid_speeds_both_neighbours_take_the_full_factor():
    m = make_map()
    c, _ = corrected_map(m, [Observation(750.0, 0.5 * MM)], 0.01)
    f0, f1 = firsts(m), firsts(c)
    assert f1[700.0] == pytest.approx(0.5 * MM) and f1[800.0] == pytest.approx(0.5 * MM)
    assert all(f1[s] == f0[s] for s in f0 if s not in (700.0, 800.0))
    # the observed point itself is now on the boundary: chatter there, not just below
    ev = Evaluator(c)
    assert ev.evaluate(750.0, 0.5 * MM).verdict == "chatter"
    assert ev.evaluate(750.0, 0.49 * MM).verdict != "chatter"
    assert Evaluator(m).evaluate(750.0, 0.5 * MM).verdict == "stable"
    assert first_unstable_at(c, 750.0) == 0.5 * MM                  # exactly: on the boundary


def test_in_the_pocket_and_the_smallest_factor_of_two_observations():
    m = make_map()
    c, applied = corrected_map(m, [Observation(1100.0, 2.0 * MM), Observation(1100.0, 2.4 * MM)], 0.05)
    assert [a.scale for a in applied] == pytest.approx([2 / 3, 0.8])
    f1 = firsts(c)
    assert f1[1100.0] == pytest.approx(2.0 * MM)
    # 1000 and 1200: d = 100 / 55, weight 2 - d, s = 1 - w (1 - 2/3)
    w = 2 - 100 / 55
    assert f1[1000.0] == pytest.approx(3.0 * MM * (1 - w / 3))
    assert f1[1200.0] == pytest.approx(3.0 * MM * (1 - w / 3))


def test_observations_the_map_already_predicts_change_nothing():
    m = make_map()
    obs = [Observation(1900.0, 0.3 * MM),          # above the threshold: unstable from 0
           Observation(1500.0, 2.0 * MM),          # inside the deep lobe
           Observation(50.0, 0.1 * MM),            # outside the map's speeds
           Observation(700.0, math.nan)]           # no depth reading
    c, applied = corrected_map(m, obs, 0.1)
    assert c is m
    assert [a.scale for a in applied] == [1.0] * 4
    assert "says unstable" in applied[0].note and "says unstable" in applied[1].note
    assert "outside" in applied[2].note and "no depth" in applied[3].note


def test_the_correction_is_only_ever_more_conservative():
    m = make_map()
    rng = np.random.default_rng(5)
    obs = [Observation(float(rng.uniform(100, 2000)), float(rng.uniform(0.05, 4.0)) * MM)
           for _ in range(12)]
    c, _ = corrected_map(m, obs, 0.08)
    depths = np.linspace(0, 5 * MM, 101)
    for speed in np.linspace(100, 2000, 77):
        for d in depths:
            if c.is_stable(speed, d):
                assert m.is_stable(speed, d), (speed, d)
    assert any(not c.is_stable(o.speed_rad_s, o.depth_m) for o in obs if m.is_stable(o.speed_rad_s, o.depth_m))
    for o in obs:     # every observed chatter point is unstable on the corrected map
        assert not c.is_stable(o.speed_rad_s, o.depth_m)


def test_width_is_checked():
    with pytest.raises(ConfigError, match=r"observed_correction_width: .*got 0\.7"):
        corrected_map(make_map(), [], 0.7)
    with pytest.raises(ConfigError, match="observed_correction_width"):
        corrected_map(make_map(), [], float("nan"))


def test_observations_from_the_observed_points_file(tmp_path):
    path = tmp_path / "map.observed.csv"
    assert observations_from_file(path) == []
    for depth in (0.6 * MM, None):
        append_point(path, ObservedPoint(stamp_ns=1_700_000_000_000_000_000, spindle_speed_rad_s=700.0,
                                         depth_of_cut_m=depth, chatter_frequency_hz=1400.0,
                                         indicator_db=20.0, model_verdict="stable",
                                         map_limit_depth_m=1 * MM, model_mismatch=True))
    assert observations_from_file(path) == [Observation(700.0, 0.6 * MM)]
    bad = tmp_path / "bad.csv"
    bad.write_text("spindle_speed_rad_s,depth_of_cut_m\n700,0.0006\nfast,0.001\n")
    with pytest.raises(ConfigError, match=r"bad\.csv line 3"):
        observations_from_file(bad)


def test_the_rerun_overlay_shows_exactly_what_the_correction_added():
    """The orange band over the Rerun map view (rerun_map.corrected_overlay): opaque-ish
    orange where the corrected map is unstable and the computed one is not -- between
    0.6 mm and 1 mm at 600-800 rad/s for an onset at 700 rad/s, 0.6 mm --, transparent
    everywhere else (above 1 mm the computed map already says chatter)."""
    from chatter_monitor.core.units import DisplayUnits
    from chatter_monitor.recording import palette
    from chatter_monitor.recording.map_view import MapView
    from chatter_monitor.recording.rerun_map import HEIGHT, WIDTH, MapFrame, corrected_overlay
    m = make_map()
    c, _ = corrected_map(m, [Observation(700.0, 0.6 * MM)], 0.2)
    frame = MapFrame(MapView(0.0, 1700.0, 2.0 * MM), DisplayUnits("rad_s", "mm"))
    img = corrected_overlay(m, c, frame)
    assert img.shape == (HEIGHT, WIDTH, 4)

    def px(speed, depth):
        x, y = frame.xy(speed, depth)
        return tuple(img[min(int(y), HEIGHT - 1), min(int(x), WIDTH - 1)])
    assert px(700.0, 0.8 * MM) == palette.CORRECTED_FILL
    assert px(650.0, 0.62 * MM) == palette.CORRECTED_FILL
    for speed, depth in ((700.0, 0.55 * MM), (700.0, 1.2 * MM), (300.0, 0.8 * MM), (1100.0, 0.8 * MM)):
        assert px(speed, depth)[3] == 0, (speed, depth)
    # its area: the band between the two maps' first unstable depths, interpolated between
    # grid speeds as the raster does, summed over the columns (within 3 %)
    xs = (np.arange(WIDTH) + 0.5) / WIDTH * 1700.0
    f0, f1 = firsts(m), firsts(c)
    sp = np.array(sorted(f0))
    band = np.interp(xs, sp, [f0[v] for v in sp]) - np.interp(xs, sp, [f1[v] for v in sp])
    expected = float(np.sum(band / (2.0 * MM) * HEIGHT))
    assert expected > 1e4
    assert (img[..., 3] > 0).sum() == pytest.approx(expected, rel=0.03)
