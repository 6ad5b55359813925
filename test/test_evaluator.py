"""Evaluator (verdicts, margins, recommendation, hysteresis) and the map cache.

The stability map is built by hand (no solver):

    speeds 100, 200, ..., 2000 rad/s, depth_max 5 mm, system threshold 1800 rad/s
    ordinary speeds        unstable [1.0, 5.0] mm
    1000-1200 rad/s        unstable [3.0, 5.0] mm     (a stable pocket)
    1500 rad/s             unstable [0.85, 3.1] mm    (stable again 3.1-5 mm)
    1800-2000 rad/s        unstable [0, 0.5] and [1.0, 5.0] mm (high-speed region)
"""

import math

import numpy as np
import pytest

from chatter_monitor.monitor import mapcache
from chatter_monitor.core.errors import ConfigError, MapFileError
from chatter_monitor.monitor.evaluation import (ABOVE_THRESHOLD, CHATTER, ERROR, INVALID_INPUT, NEAR_LIMIT,
                                        NEAR_THRESHOLD, OK, STABLE, STALE, STALE_INPUT, WARN,
                                        Evaluation)
from chatter_monitor.monitor.evaluator import Evaluator, check_settings
from chatter_monitor.stability.stability_map import StabilityMap
from synthetic_maps import make_map

MM = 1e-3




@pytest.fixture
def ev() -> Evaluator:
    return Evaluator(make_map(), warn_margin=0.2, threshold_warn_fraction=0.9, hysteresis=0.02)


# --------------------------------------------------------------------------- verdicts
def test_stable_values(ev):
    e = ev.evaluate(500.0, 0.3 * MM, stamp_ns=42)
    assert isinstance(e, Evaluation)
    assert (e.verdict, e.level, e.stamp_ns) == (STABLE, OK, 42)
    assert e.spindle_speed_rad_s == 500.0 and e.depth_of_cut_m == pytest.approx(0.3 * MM)
    assert e.limit_depth_m == pytest.approx(1.0 * MM)
    assert e.depth_margin == pytest.approx(0.7)
    assert e.instability_threshold_rad_s == 1800.0
    assert e.threshold_margin == pytest.approx((1800 - 500) / 1800)
    assert e.recommended_spindle_speed_rad_s == 500.0        # already a safe grid speed
    assert e.message == "stable: depth 0.300 mm at 500 rad/s, 70% below the limit 1.00 mm"


def test_a_margin_that_rounds_to_zero_reads_under_one_percent():
    from chatter_monitor.monitor.evaluator import percent
    assert [percent(x) for x in (0.7, 0.17, 0.005, 0.003, 0.0)] == ["70%", "17%", "<1%", "<1%", "0%"]


def test_near_limit(ev):
    e = ev.evaluate(500.0, 0.9 * MM)
    assert (e.verdict, e.level) == (NEAR_LIMIT, WARN)
    assert e.depth_margin == pytest.approx(0.1)
    # 0.9 mm is safe (<= 0.78 x limit) only in the 1000-1200 pocket: 0.78 x 3 mm;
    # its margin is the same at 1000, 1100 and 1200: the centre of that plateau
    assert e.recommended_spindle_speed_rad_s == 1100.0
    assert "reduce depth below 0.780 mm or move to 1100 rad/s" in e.message


def test_chatter_message_and_margin(ev):
    e = ev.evaluate(1500.0, 1.2 * MM)
    assert (e.verdict, e.level) == (CHATTER, ERROR)
    assert e.limit_depth_m == pytest.approx(0.85 * MM)       # top of the stable band below
    assert e.depth_margin == pytest.approx((0.85 - 1.2) / 0.85)
    assert e.depth_margin < 0
    assert e.recommended_spindle_speed_rad_s == 1100.0            # centre of 1000-1200
    assert e.message == ("chatter: depth 1.20 mm is inside the unstable band 0.850-3.10 mm at "
                         "1500 rad/s; reduce depth below 0.663 mm or move to 1100 rad/s")


def test_boundaries_are_unstable(ev):
    assert ev.evaluate(500.0, 1.0 * MM).verdict == CHATTER      # closed interval
    assert ev.evaluate(500.0, 5.0 * MM).verdict == CHATTER      # depth_max itself


def test_band_above_an_interval_limit_is_next_interval_or_depth_max(ev):
    e = ev.evaluate(1500.0, 3.5 * MM)                           # stable again above 3.1 mm
    assert e.verdict == STABLE
    assert e.limit_depth_m == pytest.approx(5.0 * MM)           # no interval above: depth_max
    assert e.depth_margin == pytest.approx(0.3)
    assert ev.evaluate(1500.0, 4.5 * MM).verdict == NEAR_LIMIT   # (5 - 4.5) / 5 = 0.1


def test_between_grid_speeds_uses_both_neighbours(ev):
    # 1450: union of 1400 [1, 5] and 1500 [0.85, 3.1] -> [0.85, 5]
    e = ev.evaluate(1450.0, 0.9 * MM)
    assert e.verdict == CHATTER
    assert e.limit_depth_m == pytest.approx(0.85 * MM)
    # 950: union of 900 [1, 5] and 1000 [3, 5]: the pocket does not leak out of the grid
    assert ev.evaluate(950.0, 2.0 * MM).verdict == CHATTER
    assert ev.evaluate(1000.0, 2.0 * MM).verdict == STABLE


def test_near_threshold(ev):
    e = ev.evaluate(1650.0, 0.3 * MM)                           # > 0.9 x 1800 = 1620
    assert (e.verdict, e.level) == (NEAR_THRESHOLD, WARN)
    assert e.threshold_margin == pytest.approx(150 / 1800)
    # the recommendation also clears the warning: <= (0.9 - 0.02) x 1800 = 1584; the
    # pocket at 0.3 mm is 100-1500 rad/s; the nearest speed with room to spare: 1300
    # (200 rad/s >= 10 % of 1500 inside the end, margin 1 - 0.3/1 = 0.7 >= 2 x 0.22);
    # 1400 is only 100 rad/s inside
    assert e.recommended_spindle_speed_rad_s == 1300.0
    assert "keep below 1584 rad/s" in e.message


def test_near_threshold_outranks_near_limit(ev):
    assert ev.evaluate(1650.0, 0.9 * MM).verdict == NEAR_THRESHOLD


def test_above_threshold_whatever_the_depth(ev):
    for depth in (0.0, 0.3 * MM, 0.7 * MM, 2.0 * MM):       # below, between and inside intervals
        e = ev.evaluate(1900.0, depth)
        assert (e.verdict, e.level) == (ABOVE_THRESHOLD, ERROR), depth
        assert e.threshold_margin < 0
    e = ev.evaluate(1800.0, 0.7 * MM)                           # at the threshold exactly
    assert e.verdict == ABOVE_THRESHOLD and e.threshold_margin == 0.0
    assert e.recommended_spindle_speed_rad_s == 1200.0         # pocket 100-1400 (1500: 0.66 mm)
    assert "reduce speed to" in e.message


def test_above_threshold_interval_from_zero_depth(ev):
    e = ev.evaluate(1900.0, 0.3 * MM)                           # inside [0, 0.5 mm]
    assert e.limit_depth_m == 0.0 and e.depth_margin == -1.0   # no stable band below


@pytest.mark.parametrize("speed,depth,fragment", [
    (math.nan, 0.3 * MM, "spindle speed nan rad/s is not a finite number"),
    (math.inf, 0.3 * MM, "spindle speed inf rad/s is not a finite number"),
    (500.0, -math.inf, "depth of cut -inf mm is not a finite number"),
    (500.0, math.nan, "depth of cut nan mm is not a finite number"),
    (-10.0, 0.3 * MM, "spindle speed -10 rad/s is negative"),
    (500.0, -0.1 * MM, "depth of cut -0.100 mm is negative"),
    (50.0, 0.3 * MM, "spindle speed 50 rad/s is below the map's lowest speed 100 rad/s, so the map "
                     "cannot judge this cut; recompute the map from this speed or lower "
                     "(map.speed_min_rad_s, or spindle.min_rpm in the cutter configuration)"),
    (1e12, 0.3 * MM, "above the map's highest speed 2000 rad/s, so the map cannot judge this cut; "
                     "recompute the map up to this speed (map.speed_max_rad_s)"),
    (500.0, 6.0 * MM, "beyond the map's maximum depth 5.00 mm"),
    (500.0, 1e300, "beyond the map's maximum depth"),
])
def test_invalid_input(ev, speed, depth, fragment):
    e = ev.evaluate(speed, depth, stamp_ns=7)
    assert (e.verdict, e.level, e.stamp_ns) == (INVALID_INPUT, ERROR, 7)
    assert e.message.startswith("invalid input: ") and fragment in e.message
    assert e.limit_depth_m is None and e.depth_margin is None
    assert "\n" not in e.message


def test_invalid_input_outranks_threshold_and_not_numbers(ev):
    assert ev.evaluate(2500.0, 0.3 * MM).verdict == INVALID_INPUT   # above threshold and the map
    e = ev.evaluate("fast", None)
    assert e.verdict == INVALID_INPUT and "not numbers" in e.message


def test_invalid_speed_with_valid_depth_still_recommends(ev):
    e = ev.evaluate(5000.0, 0.3 * MM)
    assert e.verdict == INVALID_INPUT
    assert e.recommended_spindle_speed_rad_s == 1300.0              # inside the nearest pocket
    assert e.threshold_margin == pytest.approx((1800 - 5000) / 1800)


def test_stale_record(ev):
    e = ev.stale(123, detail="no depth_of_cut for 1.2 s")
    assert (e.verdict, e.level, e.stamp_ns) == (STALE_INPUT, STALE, 123)
    assert e.message == "stale: no depth_of_cut for 1.2 s"
    assert e.spindle_speed_rad_s is None and e.recommended_spindle_speed_rad_s is None
    assert e.instability_threshold_rad_s == 1800.0


def test_depth_zero_is_stable_cutting_nothing(ev):
    e = ev.evaluate(500.0, 0.0)
    assert e.verdict == STABLE and e.depth_margin == 1.0


# --------------------------------------------------------------------------- recommendation
def test_no_recommendation_when_nothing_is_safe(ev):
    e = ev.evaluate(500.0, 4.5 * MM)
    assert e.verdict == CHATTER and e.recommended_spindle_speed_rad_s is None
    assert "move to" not in e.message


def test_recommendation_is_stable_with_margin_and_clears_warnings(ev):
    rng = np.random.default_rng(1)
    for speed, depth in zip(rng.uniform(100, 2000, 300), rng.uniform(0, 5 * MM, 300)):
        rec = ev.evaluate(speed, depth).recommended_spindle_speed_rad_s
        if rec is None:
            continue
        fresh = Evaluator(make_map())
        fresh.evaluate(rec, depth)          # set the latches as if we had been warned
        fresh._depth_latch = fresh._threshold_latch = True
        assert fresh.evaluate(rec, depth).verdict == STABLE, (speed, depth, rec)


def test_recommendation_stays_inside_a_safe_pocket_else_goes_to_the_centre():
    ev = Evaluator(make_map())
    # 0.9 mm is safe at 1000-1200 only: inside it, stay; outside, go to its centre
    assert ev.recommended_speed(1100.0, 0.9 * MM) == 1100.0
    assert ev.recommended_speed(1050.0, 0.9 * MM) == 1050.0
    assert ev.recommended_speed(1500.0, 0.9 * MM) == 1100.0
    assert ev.recommended_speed(300.0, 0.9 * MM) == 1100.0


def test_map_without_threshold():
    ev = Evaluator(make_map(threshold=None))
    e = ev.evaluate(1700.0, 0.3 * MM)
    assert e.verdict == STABLE
    assert e.instability_threshold_rad_s is None and e.threshold_margin is None
    assert ev.evaluate(1900.0, 0.7 * MM).verdict == STABLE     # between the two intervals


# --------------------------------------------------------------------------- hysteresis
def test_depth_hysteresis(ev):
    limit = 1.0 * MM                          # at 500 rad/s
    at = lambda margin: ev.evaluate(500.0, (1 - margin) * limit).verdict  # noqa: E731
    assert at(0.30) == STABLE
    assert at(0.199) == NEAR_LIMIT            # enters below warn_margin
    assert at(0.21) == NEAR_LIMIT             # inside the band: stays
    assert at(0.219) == NEAR_LIMIT
    assert at(0.221) == STABLE                # clears past warn_margin + hysteresis
    assert at(0.21) == STABLE                 # from OK, the band is OK


def test_threshold_hysteresis(ev):
    d = 0.3 * MM
    assert ev.evaluate(1610.0, d).verdict == STABLE
    assert ev.evaluate(1625.0, d).verdict == NEAR_THRESHOLD   # > 1620
    assert ev.evaluate(1600.0, d).verdict == NEAR_THRESHOLD   # < 1620 but > 1584
    assert ev.evaluate(1590.0, d).verdict == NEAR_THRESHOLD
    assert ev.evaluate(1584.0, d).verdict == STABLE           # (0.9 - 0.02) x 1800
    assert ev.evaluate(1600.0, d).verdict == STABLE


def test_hysteresis_never_delays_an_error(ev):
    assert ev.evaluate(500.0, 0.85 * MM).verdict == NEAR_LIMIT
    assert ev.evaluate(500.0, 1.0 * MM).verdict == CHATTER    # straight to ERROR
    assert ev.evaluate(1650.0, 0.3 * MM).verdict == NEAR_THRESHOLD
    assert ev.evaluate(1800.0, 0.3 * MM).verdict == ABOVE_THRESHOLD
    ev.reset()
    assert ev.evaluate(500.0, 0.3 * MM).verdict == STABLE
    assert ev.evaluate(500.0, 2.0 * MM).verdict == CHATTER


def test_leaving_an_error_passes_the_band(ev):
    assert ev.evaluate(500.0, 2.0 * MM).verdict == CHATTER
    assert ev.evaluate(500.0, 0.79 * MM).verdict == NEAR_LIMIT   # margin 0.21: in the band
    assert ev.evaluate(500.0, 0.7 * MM).verdict == STABLE
    assert ev.evaluate(1900.0, 0.3 * MM).verdict == ABOVE_THRESHOLD
    assert ev.evaluate(1600.0, 0.3 * MM).verdict == NEAR_THRESHOLD  # back down, still in band


def test_invalid_input_keeps_the_latches(ev):
    assert ev.evaluate(500.0, 0.85 * MM).verdict == NEAR_LIMIT
    assert ev.evaluate(math.nan, 0.85 * MM).verdict == INVALID_INPUT
    assert ev.evaluate(500.0, 0.79 * MM).verdict == NEAR_LIMIT


def test_zero_hysteresis_flips_at_the_margin():
    ev = Evaluator(make_map(), hysteresis=0.0)
    assert ev.evaluate(500.0, 0.81 * MM).verdict == NEAR_LIMIT
    assert ev.evaluate(500.0, 0.79 * MM).verdict == STABLE


# --------------------------------------------------------------------------- settings
@pytest.mark.parametrize("kwargs,fragment", [
    ({"warn_margin": -0.1}, "warn_margin: must be in [0, 0.9], got -0.1"),
    ({"warn_margin": math.nan}, "warn_margin"),
    ({"threshold_warn_fraction": 1.5}, "threshold_warn_fraction"),
    ({"hysteresis": "big"}, "hysteresis"),
    ({"warn_margin": 0.95, "hysteresis": 0.02}, "warn_margin: must be in [0, 0.9], got 0.95"),
])
def test_bad_settings(kwargs, fragment):
    with pytest.raises(ConfigError) as info:
        Evaluator(make_map(), **kwargs)
    assert fragment in str(info.value)


def test_check_settings_accepts_defaults():
    check_settings(warn_margin=0.2, threshold_warn_fraction=0.9, hysteresis=0.02)


# --------------------------------------------------------------------------- map cache

@pytest.fixture
def cutter_config(tmp_path, config_dir):
    """A real, valid configuration file (the shipped lumped example)."""
    src = config_dir / "example4_lumped.yaml"
    dst = tmp_path / "cutter.yaml"
    dst.write_text(src.read_text())
    return dst


@pytest.fixture
def fake_solver(monkeypatch):
    calls = []

    def compute(cfg, progress):
        calls.append(cfg)
        if progress:
            progress(0.5, "halfway")
        m = make_map()
        m.config_hash = cfg.hash()
        return m
    monkeypatch.setattr(mapcache, "_compute", compute)
    return calls


def test_cache_loads_existing_map_without_config(tmp_path, fake_solver):
    path = make_map().save(tmp_path / "map.json")
    m = mapcache.load_or_compute(str(path), None)
    assert m.config_hash == "test" and fake_solver == []


def test_cache_missing_map_without_config(tmp_path):
    with pytest.raises(MapFileError) as info:
        mapcache.load_or_compute(str(tmp_path / "nope.json"), None)
    assert "nope.json: no such stability map file; set cutter_config" in str(info.value)


def test_cache_corrupt_map_without_config(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(MapFileError, match="bad.json: corrupt stability map"):
        mapcache.load_or_compute(path, None)


def test_cache_nothing_given():
    with pytest.raises(MapFileError, match="set stability_map"):
        mapcache.load_or_compute(None, None)


def test_cache_computes_saves_and_reuses(tmp_path, cutter_config, fake_solver):
    from chatter_monitor.model import config
    path = tmp_path / "sub" / "map.json.gz"
    progress = []
    m = mapcache.load_or_compute(path, cutter_config, progress=lambda f, t: progress.append((f, t)))
    assert len(fake_solver) == 1 and path.exists()
    assert (0.5, "halfway") in progress
    assert m.config_hash == config.load(cutter_config).hash()
    assert [p.name for p in path.parent.iterdir()] == ["map.json.gz"]   # no temporary left
    again = mapcache.load_or_compute(path, cutter_config)
    assert len(fake_solver) == 1 and again.config_hash == m.config_hash


def test_cache_recomputes_for_another_config(tmp_path, cutter_config, fake_solver):
    path = make_map().save(tmp_path / "map.json")          # hash "test": not this config
    notes = []
    m = mapcache.load_or_compute(path, cutter_config, log=notes.append)
    assert len(fake_solver) == 1
    assert any("another configuration" in n for n in notes)
    from chatter_monitor.stability.stability_map import StabilityMap as SM
    assert SM.load(path).config_hash == m.config_hash != "test"


def test_cache_recomputes_a_corrupt_map(tmp_path, cutter_config, fake_solver):
    path = tmp_path / "map.json"
    path.write_bytes(b"\x1f\x8b garbage")
    mapcache.load_or_compute(path, cutter_config)
    assert len(fake_solver) == 1
    StabilityMap.load(path)


def test_cache_without_map_path_is_not_written(tmp_path, cutter_config, fake_solver):
    m = mapcache.load_or_compute(None, cutter_config)
    assert len(fake_solver) == 1 and isinstance(m, StabilityMap)


def test_cache_unwritable_directory_still_returns_the_map(tmp_path, cutter_config, fake_solver):
    """A file where the cache directory should be: nobody, root included, can write there."""
    blocker = tmp_path / "maps"
    blocker.write_text("not a directory\n")
    notes = []
    m = mapcache.load_or_compute(blocker / "map.json", cutter_config, log=notes.append)
    assert isinstance(m, StabilityMap) and len(fake_solver) == 1
    assert blocker.read_text() == "not a directory\n"
    assert any("cannot cache" in n and "map.json" in n for n in notes), notes


def test_cache_bad_cutter_config(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("bar: {length: -1}\n")
    with pytest.raises(ConfigError, match="bad.yaml"):
        mapcache.load_or_compute(tmp_path / "map.json", bad)


def test_cache_damaged_gzip_is_a_map_file_error(tmp_path):
    path = tmp_path / "map.json.gz"
    path.write_bytes(b"\x1f\x8b\x08 truncated gzip")
    with pytest.raises(MapFileError, match="map.json.gz: corrupt stability map file"):
        mapcache.load_or_compute(path, None)


def test_not_cutting_outside_the_map_range_is_not_an_error():
    """A stopped spindle (or one spinning up out of the cut) with zero depth is not
    invalid input: without a cut only the free bar's threshold matters."""
    from chatter_monitor.stability.stability_map import StabilityMap
    smap = StabilityMap(speeds=[500.0, 1000.0, 1500.0], depth_max=0.01,
                        intervals=[[[0.001, 0.01]], [], [[0.002, 0.01]]], system_threshold=1800.0)
    ev = Evaluator(smap)
    stopped = ev.evaluate(0.0, 0.0)
    assert stopped.verdict == "stable" and stopped.level == 0 and "not cutting" in stopped.message
    assert ev.evaluate(100.0, 1e-4).verdict == "invalid_input"      # cutting off the map: error
    assert ev.evaluate(2000.0, 0.0).verdict == "above_threshold"     # whirl whatever the depth
    assert ev.evaluate(1700.0, 0.0).verdict == "near_threshold"


@pytest.mark.parametrize("speed, depth", [(1000.0, 1e300), (1e300, 0.5e-3), (1e12, 0.5e-3),
                                          (1000.0, 5e-324)])
def test_a_hostile_number_is_written_short_in_the_message(speed, depth):
    """1e300 m was written out in 304 digits into /diagnostics and ~/warning; a number
    outside any machine's range now has an exponent, and the message stays short."""
    from chatter_monitor.core.units import DisplayUnits
    e = Evaluator(make_map(), units=DisplayUnits("rpm", "mm")).evaluate(speed, depth, 0)
    assert e.verdict == INVALID_INPUT and len(e.message) < 300, e.message
    assert "0000000000" not in e.message


def test_a_missing_cutter_config_is_named_as_the_setting(tmp_path):
    """The node's cutter_config:=/nowhere.yaml said only "/nowhere.yaml: no such file"."""
    with pytest.raises(ConfigError, match=r"^cutter_config: .*nowhere\.yaml: no such file"):
        mapcache.load_or_compute(tmp_path / "map.json", tmp_path / "nowhere.yaml")
