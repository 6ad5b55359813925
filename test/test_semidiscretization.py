"""Time-periodic stability (issue 8, model-notes 10): semi-discretisation with
Floquet multipliers (``map.method: sd``) against two independent methods --
the multi-frequency solution (Budak & Altintas 1998; frequency domain, tip
receptance, no time stepping) and the time-domain simulation -- at half and
low radial immersion, up- and down-milling, lumped and bar structures, below
and above the instability threshold; and the ``auto`` rule that picks the
zero-order method only where it agrees.

Reference numbers quoted from the issue (independent measurements): Example 4,
down-milling 160-180 deg, true critical depth 8.4 mm (a flip lobe at 600 rad/s)
where the zero-order map says 14.9 mm; from 640 to 920 rad/s chatter from
about 12 mm where the zero-order map is stable to 50 mm.

Worst disagreement measured in this module between the two independent periodic
methods (SD vs MF): 0.8 % (solid bar, half immersion, 1500 rad/s); SD at the
map's resolution (m = 8) vs MF: 2.4 % (Example 4, half immersion, 621 rad/s).
The zero-order method at half immersion with 8 teeth is within 1.5 % at most
speeds but 5.9 % optimistic at Example 4's flip-type dip near 621 rad/s -- which
is why ``auto`` checks it against SD before keeping it.
"""

from pathlib import Path

import numpy as np
import pytest

from chatter_monitor.model import config
from chatter_monitor.stability import multifrequency as mf
from chatter_monitor.stability import semidiscretization as sd
from chatter_monitor.stability.lobes import compute_map
from chatter_monitor.stability.method_choice import ZOA_HARMONIC_LIMIT, choose_method, harmonic_content
from chatter_monitor.stability.receptance import build_structure
from chatter_monitor.stability.stability_map import StabilityMap
from chatter_monitor.stability.timedomain import simulate

CONFIG = Path(__file__).parents[1] / "config"
EX4 = CONFIG / "example4_lumped.yaml"
SOLID = CONFIG / "example2_solid.yaml"
DOWN = ["cutting.entry_angle_deg=160", "cutting.exit_angle_deg=180"]
UP_LOW = ["cutting.entry_angle_deg=0", "cutting.exit_angle_deg=20"]


def sd_first(cfg, speed, depth_max, steps_in_cut=16, depth_points=60):
    st = build_structure(cfg)
    r = sd.stability_intervals(st, cfg.cutting, np.array([float(speed)]), depth_max,
                               steps_in_cut=steps_in_cut, depth_points=depth_points,
                               chatter_frequencies=np.ones(1))
    return r.intervals[0]


# --------------------------------------------------------------------------- flip lobe
def test_flip_lobe_example4_down_milling():
    cfg = config.load(EX4, DOWN)
    st = build_structure(cfg)
    iv = sd_first(cfg, 600.0, 0.05)
    b_sd = iv[0, 0]
    assert b_sd == pytest.approx(8.4e-3, rel=0.01)                 # the measurement
    b_mf = mf.boundaries(st, cfg.cutting, 600.0, 0.05, harmonics=2)[0]
    assert b_mf == pytest.approx(b_sd, rel=0.01)                  # independent method
    b_zoa = mf.boundaries(st, cfg.cutting, 600.0, 0.05, harmonics=0)[0]
    assert b_zoa == pytest.approx(14.9e-3, rel=0.01)              # zero-order: 1.77x optimistic
    # period doubling: the critical multiplier is real and negative, the chatter at
    # half the tooth-passing frequency
    mu = sd.floquet_multipliers(st, cfg.cutting, 600.0, 1.02 * b_sd, steps=40)
    assert abs(mu[0]) > 1 and mu[0].real < 0 and abs(mu[0].imag) < 1e-9 * abs(mu[0])
    disc = sd.discretise(st, cfg.cutting, 600.0, 40)
    w, _ = sd.chatter_frequency(disc, cfg.cutting, 1.02 * b_sd)
    assert w / (8 * 600.0) == pytest.approx(0.5, abs=1e-6)
    # time domain: 8 mm decays (issue: about -5 1/s), 9 mm grows
    res = simulate(st, cfg.cutting, 600.0, [8.0e-3, 9.0e-3], duration=1.0)
    assert res.growth_rate_per_s[0] == pytest.approx(-5.0, abs=1.0)
    assert res.growth_rate_per_s[1] > 0


def test_sd_map_low_immersion_example4(tmp_path):
    """The sd map of the 160-180 deg cut: chatter from ~12 mm at 640-920 rad/s where
    the zero-order map is stable to 50 mm; checked against MF and the simulation."""
    over = DOWN + ["map.speed_min_rad_s=560", "map.speed_max_rad_s=960", "map.speed_points=21",
                   "map.depth_max_m=0.05"]
    zoa = compute_map(config.load(EX4, over + ["map.method=zoa"]))
    cfg = config.load(EX4, over)                     # auto -> sd (harmonic content 0.71)
    smap = compute_map(cfg)
    assert smap.method == "sd" and zoa.method == "zoa"
    assert smap.resolution["steps_per_tooth_period_min"] >= 18     # 8 steps in a 0.44 T window
    again = StabilityMap.load(smap.save(tmp_path / "sd.json.gz"))
    assert again.method == "sd" and again.resolution == smap.resolution
    first_sd, first_zoa = smap.first_unstable_depth, zoa.first_unstable_depth
    band = (smap.speeds >= 640) & (smap.speeds <= 920)
    assert np.all(first_sd[band] < 0.05) and np.all(first_sd[band] > 0.011)
    assert np.all(~np.isfinite(first_zoa[band]) | (first_zoa[band] > 1.9 * first_sd[band]))
    st = build_structure(cfg)
    for speed in (700.0, 880.0):
        i = int(np.argmin(abs(smap.speeds - speed)))
        b_mf = mf.boundaries(st, cfg.cutting, float(smap.speeds[i]), 0.05, harmonics=2)[0]
        assert first_sd[i] == pytest.approx(b_mf, rel=0.015)
    i = int(np.argmin(abs(smap.speeds - 800.0)))
    res = simulate(st, cfg.cutting, float(smap.speeds[i]), [0.9 * first_sd[i], 1.1 * first_sd[i]],
                   duration=0.6)
    assert res.stable.tolist() == [True, False], res.growth_rate_per_s
    assert zoa.is_stable(float(smap.speeds[i]), 1.1 * first_sd[i])   # the zero-order map is wrong


def test_island_and_flip_lobe_four_teeth():
    """Example 4 tool with 4 teeth, down-milling 150-180 deg, 1550 rad/s: an unstable
    island (secondary Hopf, ~2500 rad/s) at 22.9-31.0 mm, a stable pocket above it,
    then a flip lobe (chatter at w_T / 2) from 36.7 mm.  MF finds the same edges;
    the zero-order method has neither; the simulation confirms all three bands."""
    cfg = config.load(EX4, ["cutting.teeth=4", "cutting.entry_angle_deg=150", "cutting.exit_angle_deg=180"])
    st = build_structure(cfg)
    r = sd.stability_intervals(st, cfg.cutting, np.array([1550.0]), 0.05, steps_in_cut=16,
                               depth_points=60, chatter_frequencies=np.ones(1))
    iv = r.intervals[0]
    assert iv.shape == (2, 2) and iv[1, 1] == 0.05
    np.testing.assert_allclose(iv.ravel()[:3], [22.86e-3, 30.96e-3, 36.70e-3], rtol=0.005)
    edges_mf = mf.boundaries(st, cfg.cutting, 1550.0, 0.05, harmonics=2)
    for b in iv.ravel()[:3]:
        assert np.min(np.abs(edges_mf / b - 1)) < 0.015
    zoa = mf.boundaries(st, cfg.cutting, 1550.0, 0.05, harmonics=0)
    assert zoa.size and zoa[0] > 1.1 * iv[0, 0]          # the average shows no island
    flip = r.chatter_frequency[np.argmin(np.abs(r.depth - iv[1, 0]))]
    assert flip / (4 * 1550.0) == pytest.approx(0.5, abs=1e-6)
    res = simulate(st, cfg.cutting, 1550.0, [0.020, 0.027, 0.034], duration=0.6)
    assert res.stable.tolist() == [True, False, True], res.growth_rate_per_s


# --------------------------------------------------------------------------- half immersion
@pytest.mark.parametrize("speed", [640.0, 1000.0, 1300.0, 2000.0])
def test_half_immersion_lumped_three_methods(speed):
    """Half immersion, 8 teeth (auto -> zoa): zero-order within 1.5 % of SD and MF."""
    cfg = config.load(EX4)
    st = build_structure(cfg)
    b_sd = sd_first(cfg, speed, 0.05, steps_in_cut=32)[0, 0]
    b_mf = mf.boundaries(st, cfg.cutting, speed, 0.05, harmonics=2)[0]
    b_zoa = mf.boundaries(st, cfg.cutting, speed, 0.05, harmonics=0)[0]
    assert b_sd == pytest.approx(b_mf, rel=0.005)
    assert b_zoa == pytest.approx(b_sd, rel=0.015)


def test_sd_converges_with_the_step():
    """Example 4, half immersion, 640 rad/s: the boundary converges at second order
    in the steps per tooth period, to the multi-frequency value (H = 2; H = 3 moves
    it by < 1e-4)."""
    cfg = config.load(EX4)
    st = build_structure(cfg)
    b = [sd_first(cfg, 640.0, 0.02, steps_in_cut=m, depth_points=30)[0, 0] for m in (8, 16, 32, 64)]
    d = np.abs(np.diff(b))
    assert d[0] > 2.5 * d[1] and d[1] > 2.5 * d[2]
    ref = mf.boundaries(st, cfg.cutting, 640.0, 0.02, harmonics=2)[0]
    assert b[-1] == pytest.approx(ref, rel=2e-3)
    assert b[0] == pytest.approx(ref, rel=0.015)        # the map's default m = 8


@pytest.mark.parametrize("sense", ["with_teeth", "against_teeth"])
@pytest.mark.parametrize("speed", [1500.0, 2100.0])
def test_half_immersion_bar_sd_vs_mf(sense, speed):
    """Rotating solid bar (speed-dependent, gyroscopic and internal damping cross
    terms), both spin senses: SD against MF (H = 2) and the zero-order method."""
    cfg = config.load(SOLID, [f"cutting.spin_sense={sense}"])
    st = build_structure(cfg)
    b_sd = sd_first(cfg, speed, 0.01)[0, 0]
    b_mf = mf.boundaries(st, cfg.cutting, speed, 0.01, harmonics=2)[0]
    b_zoa = mf.boundaries(st, cfg.cutting, speed, 0.01, harmonics=0)[0]
    assert b_sd == pytest.approx(b_mf, rel=0.01)
    assert b_zoa == pytest.approx(b_sd, rel=0.015)


# --------------------------------------------------------------------------- low immersion, bar
def test_up_milling_low_immersion_bar():
    """Solid bar, up-milling 0-20 deg, 500 rad/s: SD and MF agree, the zero-order
    limit is ~2.9x too optimistic; the simulation confirms SD below and above."""
    cfg = config.load(SOLID, UP_LOW)
    st = build_structure(cfg)
    b_sd = sd_first(cfg, 500.0, 0.01)[0, 0]
    b_mf = mf.boundaries(st, cfg.cutting, 500.0, 0.01, harmonics=2)[0]
    b_zoa = mf.boundaries(st, cfg.cutting, 500.0, 0.01, harmonics=0)[0]
    assert b_sd == pytest.approx(b_mf, rel=0.01)
    assert b_zoa > 2.5 * b_sd
    res = simulate(st, cfg.cutting, 500.0, [0.8 * b_sd, 1.25 * b_sd], duration=1.5)
    assert res.stable.tolist() == [True, False], res.growth_rate_per_s


# --------------------------------------------------------------------------- above the threshold
def test_above_threshold_island_default_bar():
    """Default bar (N = 6) above its system threshold (22012 rad/s), half immersion:
    unstable from zero depth, stabilised by the cut, then a narrow island (mode 1,
    ~2100 rad/s) -- the zero-order map (auto) and SD give the same intervals.  (The
    island's speed extent differs slightly: at 26157 rad/s only a fine SD scan and
    the argument-principle count see it; the zero-order boundary search does not.)"""
    over = ["map.speed_min_rad_s=26187.1", "map.speed_max_rad_s=26210", "map.speed_points=2"]
    cfg = config.load(CONFIG / "example2_sigma05.yaml", over)
    zoa = compute_map(cfg, verify_every=0)
    assert zoa.method == "zoa"
    sdm = compute_map(config.load(CONFIG / "example2_sigma05.yaml", over + ["map.method=sd"]))
    for a, b in zip(zoa.intervals, sdm.intervals):
        assert a.shape == b.shape and a.shape[0] >= 3 and a[0, 0] == 0.0
        np.testing.assert_allclose(a[:, 1], b[:, 1], rtol=0.01)
        np.testing.assert_allclose(a[1:, 0], b[1:, 0], rtol=0.01)


@pytest.mark.parametrize("cut", [UP_LOW, DOWN])
def test_above_threshold_low_immersion_bar(cut):
    """Solid bar above its system threshold (18406 rad/s), 0-20 and 160-180 deg at
    20000 rad/s: unstable from zero depth (the free bar whirls), stabilised by the
    cut, then a lobe -- SD and MF give the same edges; at b -> 0 the Floquet rate
    log|mu|/T is the free bar's whirl eigenvalue (the rotor's eigen-analysis)."""
    from chatter_monitor.model.rotor import RotorModel
    cfg = config.load(SOLID, cut)
    st = build_structure(cfg)
    iv = sd_first(cfg, 20000.0, 0.01)
    assert iv[0, 0] == 0.0 and iv.shape[0] == 2
    edges = mf.boundaries(st, cfg.cutting, 20000.0, 0.01, harmonics=2)
    for b in (iv[0, 1], iv[1, 0]):
        assert np.min(np.abs(edges / b - 1)) < 0.005
    fw, bw = RotorModel(cfg).whirl_eigenvalues([20000.0])
    rate = max(fw.real.max(), bw.real.max())
    assert rate > 0
    period = 2 * np.pi / (8 * 20000.0)
    mu = abs(sd.floquet_multipliers(st, cfg.cutting, 20000.0, 1e-12, steps=16)[0])
    assert np.log(mu) / period == pytest.approx(rate, rel=1e-6)


# --------------------------------------------------------------------------- the auto rule
@pytest.mark.parametrize("teeth,entry,exit_,method", [
    (8, 0, 90, "check"), (8, 90, 180, "check"), (8, 0, 180, "zoa"), (6, 0, 90, "check"), (8, 0, 45, "sd"),
    (8, 0, 20, "sd"), (8, 160, 180, "sd"), (4, 0, 90, "sd"), (2, 0, 90, "sd")])
def test_auto_rule(teeth, entry, exit_, method):
    cfg = config.load(EX4, [f"cutting.teeth={teeth}", f"cutting.entry_angle_deg={entry}",
                            f"cutting.exit_angle_deg={exit_}"])
    assert choose_method(cfg)[0] == method
    h = harmonic_content(cfg.cutting)
    assert (h <= ZOA_HARMONIC_LIMIT) == (method in ("zoa", "check"))
    if (teeth, entry, exit_) == (8, 0, 180):
        assert h < 1e-12          # full immersion, equal pitch: A(t) is constant


def test_auto_check_keeps_zoa_only_where_it_agrees():
    """auto with a low harmonic content computes the zero-order map and checks it
    against semi-discretisation at flip/secondary-Hopf candidate speeds: the default
    bar passes (zoa kept), Example 4 at half immersion fails (a flip-type dip at
    621 rad/s: SD and MF 3.22 mm, zero-order 3.41 mm), and so does half immersion
    with 6 teeth -- same harmonic content 0.130, zero-order off by a third."""
    bar = compute_map(config.load(CONFIG / "example2_sigma05.yaml", ["map.speed_points=300"]),
                      verify_every=0)
    assert bar.method == "zoa"
    chk = bar.resolution["auto_check"]
    assert abs(chk["worst_zoa_over_sd"] - 1) <= 0.025 and chk["speeds"] >= 6
    lumped = compute_map(config.load(EX4, ["map.speed_min_rad_s=560", "map.speed_max_rad_s=700",
                                           "map.speed_points=141"]))
    assert lumped.method == "sd" and lumped.resolution["auto_check"]["worst_zoa_over_sd"] > 1.04
    st = build_structure(config.load(EX4))
    i = int(np.argmin(np.abs(lumped.speeds - 621.0)))
    b_mf = mf.boundaries(st, config.load(EX4).cutting, float(lumped.speeds[i]), 0.05, harmonics=2)[0]
    b_zoa = mf.boundaries(st, config.load(EX4).cutting, float(lumped.speeds[i]), 0.05, harmonics=0)[0]
    assert lumped.first_unstable_depth[i] == pytest.approx(b_mf, rel=0.03)   # SD at m = 8: +2.4 %
    assert b_zoa > 1.04 * b_mf
    six = compute_map(config.load(EX4, ["cutting.teeth=6", "map.speed_min_rad_s=650",
                                        "map.speed_max_rad_s=800", "map.speed_points=76"]))
    assert six.method == "sd" and abs(six.resolution["auto_check"]["worst_zoa_over_sd"] - 1) > 0.2


def test_cell_average_of_A_is_exact():
    """The node values of A are exact cell averages: their mean over a period equals
    the closed-form average of eq. (31) for any step count and immersion."""
    from chatter_monitor.stability.cutting import alpha_for
    for entry, exit_ in ((0, 90), (160, 180), (13, 37)):
        cfg = config.load(EX4, [f"cutting.entry_angle_deg={entry}", f"cutting.exit_angle_deg={exit_}"])
        for m in (7, 20):
            a = sd.cell_averaged_directional_matrix(600.0, m, cfg.cutting)
            mean = a[:m].mean(axis=0)            # m cells of width dt cover one period
            np.testing.assert_allclose(mean * 2 * np.pi / 8, alpha_for(cfg.cutting), atol=1e-12)


def test_measured_frf_cannot_use_sd(tmp_path):
    """A measured FRF has no time-domain model: sd is refused with a one-line error,
    auto falls back to zoa and says so in the map's notes."""
    from chatter_monitor.core.errors import ConfigError
    rows = "".join(f"{f},0,{-1e-6},0,0,0,0,0,{-1e-6}\n" for f in (100, 200, 300, 400))
    (tmp_path / "frf.csv").write_text("frequency_hz,yy_re,yy_im,yz_re,yz_im,zy_re,zy_im,zz_re,zz_im\n"
                                      + rows)
    (tmp_path / "c.yaml").write_text("frf_csv: frf.csv\ncutting: {entry_angle_deg: 160, "
                                     "exit_angle_deg: 180}\n")
    with pytest.raises(ConfigError, match="map.method: sd needs a modal model"):
        choose_method(config.load(tmp_path / "c.yaml", ["map.method=sd"]))
    method, reason = choose_method(config.load(tmp_path / "c.yaml"))
    assert method == "zoa" and reason.startswith("WARNING") and "flip" in reason
