"""Advice that fits the machine: pocket centres, spindle limits, display units, check --json."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from chatter_monitor.cli.main import main
from chatter_monitor.core.errors import ConfigError
from chatter_monitor.core.units import SHOP, DisplayUnits, rad_s_to_rpm, rpm_to_rad_s
from chatter_monitor.model import config as config_mod
from chatter_monitor.monitor.evaluation import CHATTER, INVALID_INPUT
from chatter_monitor.monitor.evaluator import Evaluator
from chatter_monitor.stability.stability_map import StabilityMap

ROOT = Path(__file__).resolve().parents[1]
MM = 1e-3


def lobe_map(spindle=None):
    """Classical lobes, built here: U-shaped lobes j = 0..5 whose lowest depth is 1 mm,
    centred at 6000 / (j + 1.3) rad/s, the stable envelope their minimum (cusps between)."""
    speeds = np.linspace(500.0, 8000.0, 1500)
    centres = 6000.0 / (np.arange(6) + 1.3)
    widths = 0.35 * centres
    lobes = 1e-3 * (1.0 + ((speeds[:, None] - centres) / widths) ** 2)
    first = np.minimum(lobes.min(axis=1), 0.02)
    intervals = [[[f, 0.02]] if f < 0.02 else [] for f in first]
    return StabilityMap(speeds=speeds, depth_max=0.02, intervals=intervals, system_threshold=None,
                        critical_depth=1e-3, spindle_range=spindle)


def test_recommendations_sit_inside_pockets_with_the_margin_and_within_the_limits():
    smap = lobe_map(spindle=(800.0, 6500.0))
    ev = Evaluator(smap)
    first = np.minimum(smap.first_unstable_depth, smap.depth_max)
    rng = np.random.default_rng(3)
    checked = 0
    for speed, depth in zip(rng.uniform(500, 8000, 400), rng.uniform(0.5 * MM, 4 * MM, 400)):
        e = ev.evaluate(speed, depth)
        rec = e.recommended_spindle_speed_rad_s
        if e.verdict != CHATTER or rec is None:
            continue
        checked += 1
        assert 800.0 <= rec <= 6500.0                          # the spindle's limits
        (k,) = np.flatnonzero(smap.speeds == rec)                # a grid speed of the map
        assert depth <= ev.safe_fraction * first[k] + 1e-15     # stable there with the margin
        pocket = ev.recommended_pocket(speed, depth)
        if np.count_nonzero((smap.speeds >= pocket.speed_low_rad_s) & (smap.speeds <= pocket.speed_high_rad_s)) < 3:
            continue    # one or two grid speeds: no inside to prefer
        # not on an edge: both neighbours also take the depth with the margin
        assert depth <= ev.safe_fraction * first[k - 1] and depth <= ev.safe_fraction * first[k + 1]
        assert pocket.speed_low_rad_s < rec < pocket.speed_high_rad_s, (speed, depth, pocket)
    assert checked > 50


def test_the_pocket_centre_is_found_independently_by_brute_force():
    smap = lobe_map()
    ev = Evaluator(smap)
    first = np.minimum(smap.first_unstable_depth, smap.depth_max)
    depth = 1.2 * MM
    ok = ev.safe_fraction * first >= depth
    for p in ev.best_pockets(depth, 10):
        idx = np.flatnonzero((smap.speeds >= p.speed_low_rad_s) & (smap.speeds <= p.speed_high_rad_s))
        assert ok[idx].all() and not ok[max(idx[0] - 1, 0)] or idx[0] == 0
        # the score, written out: min(speed room, depth room), each capped at 1; speed room:
        # distance to each end over min(half width, 10 % of that end's speed); depth room:
        # the margin 1 - b/limit over 2 x (1 - safe fraction); ties: the deepest
        s = smap.speeds[idx]
        half = (s[-1] - s[0]) / 2
        score = np.array([min(1.0, (x - s[0]) / min(half, 0.1 * s[0]), (s[-1] - x) / min(half, 0.1 * s[-1]),
                              (1 - depth / first[i]) / (2 * (1 - ev.safe_fraction))) for i, x in zip(idx, s)])
        best = np.flatnonzero(score >= score.max() - 1e-9)
        k = best[np.argmax(first[idx][best])]
        assert p.centre_speed_rad_s == s[k]
        assert p.max_stable_depth_m == pytest.approx(first[idx[k]])
        assert p.peak_stable_depth_m == pytest.approx(first[idx].max())
        assert p.mrr_gain(3000.0, depth) == pytest.approx(p.safe_depth_m * p.centre_speed_rad_s / (depth * 3000.0))


def test_limits_from_the_map_or_given_and_none_when_no_pocket_fits():
    smap = lobe_map(spindle=(800.0, 6500.0))
    assert Evaluator(smap).spindle_max_rad_s == 6500.0
    narrow = Evaluator(smap, spindle_min_rad_s=3000.0, spindle_max_rad_s=3100.0)
    # 3000-3100 rad/s is on a lobe flank at 1.5 mm: no speed there takes the cut
    assert narrow.recommended_speed(2000.0, 1.5 * MM) is None
    with pytest.raises(ConfigError, match="spindle_max_rpm: must be above spindle_min_rpm"):
        Evaluator(smap, spindle_min_rad_s=3000.0, spindle_max_rad_s=2000.0)


def test_messages_in_display_units_match_the_si_numbers():
    smap = lobe_map()
    e = Evaluator(smap, units=SHOP).evaluate(2600.0, 1.5 * MM)
    assert e.verdict == CHATTER
    rpm = [float(x) for x in re.findall(r"([\d.]+) rpm", e.message)]
    mm = [float(x) for x in re.findall(r"([\d.]+) mm", e.message)]
    assert rpm[0] == pytest.approx(rad_s_to_rpm(2600.0), abs=0.5)
    assert rpm[-1] == pytest.approx(rad_s_to_rpm(e.recommended_spindle_speed_rad_s), abs=0.5)
    assert mm[0] == pytest.approx(1.5, rel=5e-3)
    assert "rad/s" not in e.message and " m " not in e.message
    si = Evaluator(smap, units=DisplayUnits("rad_s", "m")).evaluate(2600.0, 1.5 * MM)
    assert "2600 rad/s" in si.message and "0.00150 m" in si.message


def test_off_map_cut_says_what_to_do():
    smap = lobe_map()
    e = Evaluator(smap, units=SHOP).evaluate(rpm_to_rad_s(3000.0), 0.5 * MM)   # map starts at 4775 rpm
    assert e.verdict == INVALID_INPUT
    assert "3000 rpm is below the map's lowest speed 4775 rpm" in e.message
    assert "recompute the map from this speed or lower" in e.message


def test_maps_start_at_the_spindle_minimum_by_default():
    base = {"bar": {"length": 0.6, "tip_outer_radius": 0.015, "taper_ratio": 0.5, "layup": "[0]_8"}}
    cfg = config_mod.from_dict({**base, "spindle": {"min_rpm": 3000, "max_rpm": 24000}})
    assert cfg.map.speed_min_rad_s == pytest.approx(rpm_to_rad_s(3000))
    assert cfg.map.speed_max_rad_s == pytest.approx(rpm_to_rad_s(24000))
    zero = config_mod.from_dict({**base, "spindle": {"min_rpm": 0, "max_rpm": 24000}})
    assert zero.map.speed_min_rad_s == pytest.approx(rpm_to_rad_s(240))      # 1 % of the maximum
    with pytest.raises(ConfigError, match="spindle.max_rpm"):
        config_mod.from_dict({**base, "spindle": {"min_rpm": 5000, "max_rpm": 4000}})


def test_check_reads_display_units_and_lists_pockets(tmp_path, capsys):
    path = lobe_map(spindle=(800.0, 6500.0)).save(tmp_path / "m.json")
    speed, depth = 2600.0, 1.5 * MM
    assert main(["check", str(path), "--speed", f"{rad_s_to_rpm(speed)!r}", "--depth", "1.5",
                 "--speed-unit", "rpm", "--depth-unit", "mm", "--json"]) == 1
    in_rpm = json.loads(capsys.readouterr().out)
    assert main(["check", str(path), "--speed", "2600", "--depth", "0.0015", "--speed-unit", "rad_s",
                 "--depth-unit", "m", "--json"]) == 1
    in_si = json.loads(capsys.readouterr().out)
    for key in ("verdict", "limit_depth_m", "recommended_spindle_speed_rad_s", "pockets"):
        assert in_rpm[key] == pytest.approx(in_si[key]) if key != "pockets" else \
            [p["centre_speed_rad_s"] for p in in_rpm[key]] == [p["centre_speed_rad_s"] for p in in_si[key]]
    assert in_rpm["spindle_speed_rpm"] == pytest.approx(rad_s_to_rpm(speed))
    assert in_rpm["depth_of_cut_mm"] == pytest.approx(1.5)
    assert in_rpm["spindle_range_rad_s"] == [800.0, 6500.0]
    pockets = in_rpm["pockets"]
    assert 1 <= len(pockets) <= 3
    depths = [p["max_stable_depth_m"] for p in pockets]
    assert depths == sorted(depths, reverse=True)
    smap = StabilityMap.load(path)
    for p in pockets:
        assert 800.0 <= p["centre_speed_rad_s"] <= 6500.0
        k = int(np.flatnonzero(smap.speeds == p["centre_speed_rad_s"])[0])
        assert p["max_stable_depth_m"] == pytest.approx(min(smap.first_unstable_depth[k], smap.depth_max))
        assert p["mrr_gain"] == pytest.approx(p["safe_depth_m"] * p["centre_speed_rad_s"] / (depth * speed))
        assert p["centre_speed_rpm"] == pytest.approx(rad_s_to_rpm(p["centre_speed_rad_s"]))
    rpm_mm = ["--speed-unit", "rpm", "--depth-unit", "mm"]
    assert main(["check", str(path), "--speed", "24828", "--depth", "1.5", *rpm_mm]) == 1
    table = capsys.readouterr().out
    assert "rpm" in table and "MRR gain" in table and "rad/s" not in table
    assert main(["check", str(path), "--speed", "100", "--depth", "1.5", *rpm_mm]) == 2  # off the map
    err = capsys.readouterr().err
    assert "100 rpm is outside the map's range 4775 rpm" in err and err.count("\n") == 1


@pytest.mark.slow
def test_realistic_preset_is_a_shop_bar_with_pockets_of_a_few_mm():
    from chatter_monitor.stability.lobes import compute_map
    cfg = config_mod.load(ROOT / "config" / "cfrp_milling_bar_32mm.yaml", ["map.speed_points=120"])
    d = 2 * cfg.bar.tip_outer_radius / cfg.bar.taper_ratio
    assert 0.025 <= d <= 0.040 and 6 <= cfg.bar.length / d <= 10
    assert cfg.bar.tip_mass is not None and cfg.bar.tip_mass.mass > 0 and cfg.bar.tip_mass.polar_inertia > 0
    assert (cfg.spindle.min_rpm, cfg.spindle.max_rpm) == (0.0, 24000.0)
    smap = compute_map(cfg)
    assert smap.spindle_range == pytest.approx((0.0, rpm_to_rad_s(24000)))
    assert smap.speed_range[0] == pytest.approx(rpm_to_rad_s(240))
    deepest = max(p.peak_stable_depth_m for p in Evaluator(smap).best_pockets(smap.critical_depth, 5))
    assert deepest >= 2e-3, deepest               # a few millimetres somewhere in 0-24000 rpm
    assert 0.1e-3 < smap.critical_depth < deepest


def test_cli_numbers_are_si_unless_a_unit_flag_says_otherwise(tmp_path, capsys):
    """A number typed without a unit flag keeps the project's SI meaning (rad/s, m):
    the same point typed in SI and in rpm/mm gets the same verdict and limit."""
    path = lobe_map(spindle=(800.0, 6500.0)).save(tmp_path / "m.json")
    status_si = main(["check", str(path), "--speed", "2600", "--depth", "0.0015", "--json"])
    si = json.loads(capsys.readouterr().out)
    status_mm = main(["check", str(path), "--speed", f"{rad_s_to_rpm(2600.0)!r}", "--depth", "1.5",
                      "--speed-unit", "rpm", "--depth-unit", "mm", "--json"])
    mm = json.loads(capsys.readouterr().out)
    assert status_si == status_mm == 1
    assert si["spindle_speed_rad_s"] == pytest.approx(2600.0)
    assert si["depth_of_cut_m"] == pytest.approx(0.0015)
    assert si["limit_depth_m"] == pytest.approx(mm["limit_depth_m"])
