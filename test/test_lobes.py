"""Stability lobes and the stability map (section 2.4, model-notes 7).

Checked against: the classical two-degree-of-freedom zero-order solution
(Example 4), an equivalent lumped model of a single-mode bar, the paper's own
iteration (section 2.4), an argument-principle root count, and the rotor
eigen-analysis (the high-speed region starts at the system threshold).
"""

import numpy as np
import pytest

from chatter_monitor.model import config
from chatter_monitor.model.config import LumpedMode
from chatter_monitor.stability.lobes import (compute_map, count_unstable_roots, find_boundaries,
                                   paper_iteration_point)
from chatter_monitor.stability.receptance import build_structure
from chatter_monitor.model.rotor import RotorModel


def classical_zero_order(modes_y, modes_z, teeth, kt, kr, entry, exit_):
    """Altintas & Budak (1995), written out independently: b_lim,crit and omega_c."""
    def phi(w, modes):
        return sum(1 / (k * (1 - (w / (2 * np.pi * f)) ** 2 + 2j * z * w / (2 * np.pi * f)))
                   for f, k, z in modes)
    w = np.linspace(2 * np.pi * 50, 2 * np.pi * 1500, 600001)
    pyy, pzz = phi(w, modes_y), phi(w, modes_z)

    def bracket(p):
        return 0.5 * np.array([[np.cos(2 * p) - 2 * kr * p + kr * np.sin(2 * p),
                                -np.sin(2 * p) - 2 * p + kr * np.cos(2 * p)],
                               [-np.sin(2 * p) + 2 * p + kr * np.cos(2 * p),
                                -np.cos(2 * p) - 2 * kr * p - kr * np.sin(2 * p)]])
    a = bracket(exit_) - bracket(entry)
    a0 = pyy * pzz * (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0])
    a1 = a[0, 0] * pyy + a[1, 1] * pzz
    best, wc = np.inf, None
    for sign in (1, -1):
        lam = -(a1 + sign * np.sqrt(a1 ** 2 - 4 * a0)) / (2 * a0)
        kappa = lam.imag / lam.real
        b = -2 * np.pi * lam.real * (1 + kappa ** 2) / (teeth * kt)
        b[b <= 0] = np.inf
        i = int(np.argmin(b))
        if b[i] < best:
            best, wc = b[i], w[i]
    return best, wc


@pytest.fixture(scope="module")
def bar_cfg():
    from pathlib import Path
    return config.load(Path(__file__).parents[1] / "config" / "example2_sigma05.yaml")


@pytest.fixture(scope="module")
def bar_map(bar_cfg):
    return compute_map(bar_cfg)


def test_example4_equals_classical_two_dof(config_dir):
    # the zero-order method itself (auto picks sd for Example 4: a flip-type dip at
    # 621 rad/s makes the zero-order map 6 % optimistic there, test_semidiscretization)
    cfg = config.load(config_dir / "example4_lumped.yaml", ["map.method=zoa"])
    smap = compute_map(cfg)
    ref_b, ref_w = classical_zero_order([(389, 5.54e7, 0.04)], [(348, 2.14e7, 0.1)],
                                        8, 1.5e9, 0.3, 0.0, np.pi / 2)
    assert smap.critical_depth == pytest.approx(ref_b, rel=0.01)
    bd = find_boundaries(build_structure(cfg), cfg.cutting, smap.speeds, cfg.map.depth_max_m)
    i = int(np.argmin(bd.depth))
    assert bd.chatter_frequency[i] == pytest.approx(ref_w, rel=0.01)
    # the lumped model has no threshold and no high-speed region
    assert smap.system_threshold is None and smap.high_speed_region_onset is None


def test_single_mode_bar_equals_lumped_model(config_dir):
    """N = 1, non-rotating: the bar is an isotropic one-mode oscillator at the tip,
    so its map must equal the lumped model with the same modal parameters."""
    cfg = config.load(config_dir / "example2_sigma05.yaml",
                      ["modes=1", "map.rotating_structure=false", "map.speed_min_rad_s=300",
                       "map.speed_max_rad_s=3000", "map.speed_points=600", "map.method=zoa"])
    model = RotorModel(cfg)
    k = model.stiffness[0, 0] / model.tip[0] ** 2
    wn = np.sqrt(model.stiffness[0, 0] / model.mass[0, 0])
    zeta = (model.internal[0, 0] + model.external[0, 0]) / (2 * np.sqrt(model.stiffness[0, 0] * model.mass[0, 0]))
    assert zeta == pytest.approx(0.01, rel=1e-9)          # eq. (22) calibration
    mode = LumpedMode(frequency_hz=wn / (2 * np.pi), stiffness=k, damping_ratio=zeta)
    lumped = config.from_dict({"lumped": {"y": [vars(mode)], "z": [vars(mode)]},
                               "map": vars(cfg.map) | {"rotating_structure": True}})
    a, b = compute_map(cfg), compute_map(lumped)
    assert a.critical_depth == pytest.approx(b.critical_depth, rel=1e-6)
    for i in range(0, 600, 37):
        np.testing.assert_allclose(a.intervals[i], b.intervals[i], rtol=1e-6)


def test_direct_root_find_matches_paper_iteration(bar_cfg):
    """Section 2.4's iteration (Omega updated until it reproduces itself) and the
    direct root-find at fixed Omega give the same boundary within 0.5 %."""
    st = build_structure(bar_cfg)
    checked = 0
    for wc in (2150.0, 2250.0, 2400.0, 8950.0, 9100.0):
        for j in (0, 1, 3):
            for res in paper_iteration_point(st, bar_cfg.cutting, wc, j, 2000.0):
                if res is None or not (300 < res[0] < 60000) or res[1] > 0.01:
                    continue
                speed, b = res
                bd = find_boundaries(st, bar_cfg.cutting, np.array([speed]), 0.01)
                assert bd.depth.size, (wc, j, res)
                rel = np.min(np.abs(bd.depth - b)) / b
                assert rel < 0.005, (wc, j, res, bd.depth)
                checked += 1
    assert checked >= 10


def test_high_speed_region_onset_is_the_system_threshold(bar_map):
    thr = bar_map.system_threshold
    assert thr is not None
    assert bar_map.high_speed_region_onset == pytest.approx(thr, rel=0.005)
    # independent of the eigen-analysis: the lower boundary of the new region
    # (eq. 50 roots with a stabilising crossing) tends to zero at the threshold
    sp, b = [], []
    for i, s in enumerate(bar_map.speeds):
        iv = bar_map.intervals[i]
        if s > thr and iv.size and iv[0, 0] == 0.0 and iv[0, 1] < bar_map.depth_max:
            sp.append(s); b.append(iv[0, 1])
        if len(sp) == 6:
            break
    sp, b = np.array(sp), np.array(b)
    assert np.all(np.diff(b) > 0) and b[0] < 1e-4
    slope, intercept = np.polyfit(b, sp, 1)        # speed where b -> 0
    assert intercept == pytest.approx(thr, rel=0.005)


def test_no_internal_damping_no_high_speed_region(bar_cfg, bar_map):
    thr = bar_map.system_threshold
    cfg = config.load(bar_cfg.source, ["damping.internal=false", f"map.speed_max_rad_s={5.2 * thr}",
                                       "map.speed_points=1500"])
    smap = compute_map(cfg)
    assert smap.system_threshold is None
    assert smap.high_speed_region_onset is None
    assert not any(iv.size and iv[0, 0] == 0.0 for iv in smap.intervals)


def test_no_external_damping_onset_equals_that_threshold(bar_cfg):
    cfg = config.load(bar_cfg.source, ["damping.external=false", "map.speed_max_rad_s=8000",
                                       "map.speed_points=2000"])
    smap = compute_map(cfg)
    assert smap.system_threshold is not None
    assert smap.high_speed_region_onset == pytest.approx(smap.system_threshold, rel=0.005)
    # without external damping the threshold is where the first forward whirl
    # frequency equals the spin speed (model-notes 6)
    model = RotorModel(cfg)
    fw = model.run_campbell([smap.system_threshold]).forward_frequency[0, 0]
    assert fw == pytest.approx(smap.system_threshold, rel=0.01)


def test_region_membership_by_argument_principle(bar_cfg, bar_map):
    """Every band of the map, at speeds below and above the threshold, has the
    stability that an independent root count gives."""
    st = build_structure(bar_cfg)
    checked = 0
    for speed_index in range(0, bar_map.speeds.size, 97):
        speed = float(bar_map.speeds[speed_index])
        iv = bar_map.intervals[speed_index]
        edges = np.unique(np.concatenate([[0.0], iv.ravel(), [bar_map.depth_max]]))
        for lo, hi in zip(edges[:-1], edges[1:]):
            if hi - lo < 1e-7:
                continue
            mid = np.sqrt(max(lo, 1e-7) * hi) if lo < 1e-7 * 10 else 0.5 * (lo + hi)
            mid = min(max(mid, lo + 0.1 * (hi - lo)), hi - 0.1 * (hi - lo))
            unstable = count_unstable_roots(st, bar_cfg.cutting, speed, mid) > 0
            assert unstable == (not bar_map.is_stable(speed, mid)), (speed, lo, hi, mid)
            checked += 1
    assert checked >= 40


def test_map_has_classical_lobes_and_the_new_region(bar_map):
    thr = bar_map.system_threshold
    kinds = {c.kind for c in bar_map.lobes}
    assert kinds == {"lobe", "high_speed"}
    below = [iv for s, iv in zip(bar_map.speeds, bar_map.intervals) if s < 0.95 * thr]
    assert all(iv.size == 0 or iv[0, 0] > 0 for iv in below)      # stable at small depths
    above = [iv for s, iv in zip(bar_map.speeds, bar_map.intervals) if s > 1.01 * thr]
    assert all(iv.size and iv[0, 0] == 0.0 for iv in above)       # unstable at small depths
    assert bar_map.critical_depth == pytest.approx(
        min(iv[0, 0] for iv in below if iv.size), rel=1e-12)
    assert not any("negative root count" in n for n in bar_map.notes)


def test_table16_convergence_in_n(config_dir):
    """Table 16 (non-rotating uniform bar, theta = 45 deg): the paper reports
    0.01891 mm for N = 1 and 0.01453 mm for N >= 2.  Our model converges already
    at N = 1: the first Galerkin function is the exact first mode of a uniform
    cantilever, and with mass- and stiffness-proportional damping the higher
    functions only add their small residual flexibility near omega_1, so
    b_lim,crit changes by < 0.1 % from N = 1 to 4 (a 30 % drop is not
    explained by the model; README, validation table)."""
    values = []
    for n in (1, 2, 3, 4):
        cfg = config.load(config_dir / "example2_solid.yaml",
                          [f"modes={n}", "bar.taper_ratio=1", "bar.tip_outer_radius=0.03",
                           "bar.layup=[±45]_8", "map.rotating_structure=false",
                           "map.speed_min_rad_s=20", "map.speed_max_rad_s=400",
                           "map.speed_points=4000", "map.method=zoa"])   # the paper's method
        values.append(compute_map(cfg, verify_every=0).critical_depth)
    values = np.array(values)
    assert np.all(np.abs(values / values[-1] - 1) < 1e-3)
    # (the N = 4 value itself is a self-pin: test_regression_pins.py)


def test_interpolation_never_invents_stability(bar_map):
    i = next(k for k in range(bar_map.speeds.size - 1)
             if bar_map.intervals[k].size and bar_map.intervals[k + 1].size
             and bar_map.intervals[k][0, 0] != bar_map.intervals[k + 1][0, 0])
    lo = min(bar_map.intervals[i][0, 0], bar_map.intervals[i + 1][0, 0])
    hi = max(bar_map.intervals[i][0, 0], bar_map.intervals[i + 1][0, 0])
    depth = 0.5 * (lo + hi)          # stable at one neighbour, unstable at the other
    mid = 0.5 * (bar_map.speeds[i] + bar_map.speeds[i + 1])
    assert not bar_map.is_stable(mid, depth)
    assert bar_map.is_stable(mid, 0.5 * lo)
