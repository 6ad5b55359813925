"""Time-domain simulation (eq. 29 with the full A(t)) against the frequency-domain map.

The simulation uses neither the zero-order average nor the receptance, so
agreement at points well inside and outside each region type is an
independent check of the map.
"""

from pathlib import Path

import numpy as np
import pytest

from chatter_monitor.model import config
from chatter_monitor.stability.lobes import compute_map
from chatter_monitor.stability.receptance import build_structure
from chatter_monitor.model.rotor import RotorModel
from chatter_monitor.stability.timedomain import simulate

CONFIG = Path(__file__).parents[1] / "config"


@pytest.fixture(scope="module")
def lumped():
    cfg = config.load(CONFIG / "example4_lumped.yaml")
    return cfg, compute_map(cfg)


@pytest.fixture(scope="module")
def bar():
    cfg = config.load(CONFIG / "example2_sigma05.yaml")
    return cfg, compute_map(cfg)


def test_lumped_lobe_and_pocket(lumped):
    cfg, smap = lumped
    first = smap.first_unstable_depth
    i_lobe = int(np.argmin(first))
    i_pocket = int(np.argmax(np.where(np.isfinite(first), first, 0)))
    st = build_structure(cfg)
    lobe = simulate(st, cfg.cutting, smap.speeds[i_lobe], [0.5 * first[i_lobe], 1.5 * first[i_lobe]],
                    duration=0.4)
    assert lobe.stable.tolist() == [True, False]
    pocket_depth = 0.8 * min(first[i_pocket], smap.depth_max)
    assert pocket_depth > 1.5 * first[i_lobe]          # a depth that chatters in the lobe...
    pocket = simulate(st, cfg.cutting, smap.speeds[i_pocket], [pocket_depth], duration=0.4)
    assert pocket.stable.tolist() == [True]            # ...is stable in the pocket
    assert smap.is_stable(smap.speeds[i_pocket], pocket_depth)


def test_a_rescaled_growing_run_stays_continuous(lumped):
    """A strongly growing run is rescaled (per depth) whenever it passes 1e20, the factor
    kept in log_scale.  Every stored tip must be in the scale log_scale gives it: the
    step-by-step loop stored one tip per rescale unscaled, a jump of e^47 in the log
    envelope here (and 219 instead of 221 1/s at 30000 rad/s, 8 mm, Example 2)."""
    cfg, smap = lumped
    first = smap.first_unstable_depth
    i = int(np.argmin(first))
    res = simulate(build_structure(cfg), cfg.cutting, smap.speeds[i], [4 * first[i]], duration=0.4)
    assert res.log_scale.max() > 100                 # rescaled several times
    log_tip = np.log(np.linalg.norm(res.tip[:, :, 0], axis=1)) + res.log_scale[:, 0]
    # the largest change of the log amplitude over one step: a fraction of the growth
    # over one period of the highest mode, nowhere a jump
    assert np.max(np.abs(np.diff(log_tip[1:]))) < 0.5


def test_step_matrices_formed_on_the_fly_give_the_same_run(lumped, monkeypatch):
    """Where the per-phase step matrices would not fit in LMAT_CACHE_BYTES (a low speed
    with many modes) each is formed when used: the same run as with them all kept."""
    from chatter_monitor.stability import timedomain
    cfg, smap = lumped
    st = build_structure(cfg)
    i = int(np.argmin(smap.first_unstable_depth))
    depths = [0.5 * smap.first_unstable_depth[i], 1.5 * smap.first_unstable_depth[i]]
    kept = simulate(st, cfg.cutting, smap.speeds[i], depths, duration=0.05)
    monkeypatch.setattr(timedomain, "LMAT_CACHE_BYTES", 0)
    formed = simulate(st, cfg.cutting, smap.speeds[i], depths, duration=0.05)
    np.testing.assert_allclose(formed.tip, kept.tip, rtol=1e-10, atol=1e-12 * np.abs(kept.tip).max())
    np.testing.assert_array_equal(formed.log_scale, kept.log_scale)


def test_zero_depth_growth_rate_is_the_free_decay(lumped):
    """At b = 0 the response is the free structure: the slowest mode decays at zeta omega_n."""
    cfg, _ = lumped
    res = simulate(build_structure(cfg), cfg.cutting, 2000.0, [0.0], duration=0.3)
    assert res.growth_rate_per_s[0] == pytest.approx(-0.04 * 2 * np.pi * 389, rel=0.02)


def test_zero_depth_growth_rate_is_the_rotor_eigenvalue(bar):
    """Above the threshold at b = 0 the simulation is the free rotating bar whirling
    unstably: its growth rate is the real part of the unstable whirl eigenvalue."""
    cfg, smap = bar
    model = RotorModel(cfg)
    speed = 26000.0
    assert speed > smap.system_threshold
    fw, bw = model.whirl_eigenvalues([speed])
    expected = max(fw.real.max(), bw.real.max())
    assert expected > 0
    # the unstable second mode starts small: give it time to dominate the envelope
    res = simulate(build_structure(cfg), cfg.cutting, speed, [0.0], duration=1.0)
    assert res.growth_rate_per_s[0] == pytest.approx(expected, rel=0.005)


@pytest.mark.slow
@pytest.mark.parametrize("speed,depths", [
    (1500.0, (0.02e-3,      # below the classical lobe
              0.10e-3)),    # inside the classical lobe
    (15000.0, (0.5e-3,      # high speed, below the threshold: stable band
               3.0e-3)),    # ... lobe above it
    (30000.0, (2.0e-3,      # above the threshold: the new region (unstable at small depth)
               8.0e-3)),    # ... and, deeper, the fourth bending mode's lobe (N >= 4 only)
    (25000.0, (1.0e-3,)),   # ... stabilised by the cut at larger depth
])
def test_bar_time_domain_agrees_with_map(bar, speed, depths):
    """One simulation per speed for all its depths (the depths are independent cuts
    integrated side by side: about the cost of one)."""
    cfg, smap = bar
    res = simulate(build_structure(cfg), cfg.cutting, speed, list(depths), duration=0.8)
    expected = [smap.is_stable(speed, d) for d in depths]
    assert res.stable.tolist() == expected, (depths, res.growth_rate_per_s)


# Table 15 points (rad/s, m) and the paper's verdicts (Fig. 20: 1 and 3 stable, 2 and 4 chatter)
TABLE15 = [(1500.0, 0.05e-3, True), (1500.0, 0.8e-3, False), (50000.0, 0.8e-3, True),
           (50000.0, 0.05e-3, False)]
SPEED_3_4 = 50000.0


@pytest.mark.slow
@pytest.mark.parametrize("modes", [1, 3])
def test_table15_points_paper_reading(modes):
    """Fig. 20 / Table 15 with the paper's reading.  At every point the time-domain
    simulation (full A(t), no receptance) agrees with the map -- above the threshold
    too.  Points 1 and 2 (1500 rad/s) get the paper's verdicts for any N.  Points 3
    and 4 (50000 rad/s) depend on where the threshold lies (model-notes 6), and each
    departure from the paper is checked against its cause, the free bar's whirl
    eigenvalues at 50000 rad/s (b = 0), an independent computation:
    N = 1: the first whirl mode is still stable there (threshold ~61000 rad/s), so
    the small-depth point 4 is stable, against the paper;
    N = 3: the second whirl mode is unstable there (threshold ~21600 rad/s), which the
    0.8 mm cut does not cure, so point 3 chatters, against the paper."""
    cfg = config.load(CONFIG / "example2_sigma05_paper.yaml", [f"modes={modes}"])
    st = build_structure(cfg)
    smap = compute_map(cfg)
    fw, bw = RotorModel(cfg).whirl_eigenvalues([SPEED_3_4])
    free_bar_unstable = max(fw.real.max(), bw.real.max()) > 0
    departures = {1: {4}, 3: {3}}[modes]
    assert free_bar_unstable == (modes == 3)
    for speed in sorted({p[0] for p in TABLE15}):
        # the points at one speed in one simulation (independent cuts side by side)
        points = [(no, d, paper) for no, (w, d, paper) in enumerate(TABLE15, start=1) if w == speed]
        res = simulate(st, cfg.cutting, speed, [d for _, d, _ in points],
                       duration=1.5 if speed < 5000 else 0.3)
        for (no, depth, paper), stable in zip(points, res.stable.tolist()):
            assert stable == smap.is_stable(speed, depth), (no, res.growth_rate_per_s)
            assert stable == (paper if no not in departures else not paper), (no, stable)


@pytest.mark.parametrize("kwargs,fragment", [
    ({"speed": -1.0}, "speed_rad_s: must be > 0, got -1.0"),
    ({"depths": [-1e-3]}, "depths_m: must be >= 0"),
    ({"duration": 0.0}, "duration_s: must be > 0"),
])
def test_bad_physics_input_is_a_solver_error_in_physics_names(lumped, kwargs, fragment):
    from chatter_monitor.core.errors import SolverError
    cfg, _ = lumped
    args = {"speed": 2000.0, "depths": [0.0], "duration": 0.1, **kwargs}
    with pytest.raises(SolverError, match=fragment.replace("[", r"\[")) as info:
        simulate(build_structure(cfg), cfg.cutting, args["speed"], args["depths"],
                 duration=args["duration"])
    assert "--" not in str(info.value)
    flag = info.value.for_option({"speed_rad_s": "--speed", "depths_m": "--depth",
                                  "duration_s": "--duration"})
    assert str(flag).startswith(("--speed: must", "--depth: must", "--duration: must"))


# --------------------------------------------------------------------------- step from the cut (issue 8)
EX4 = CONFIG / "example4_lumped.yaml"


@pytest.mark.parametrize("over,speed,depth,converged", [
    ([], 640.0, 3.55e-3, 7.4),                                   # issue: about +7 1/s (chatter)
    (["cutting.entry_angle_deg=160", "cutting.exit_angle_deg=180"], 600.0, 8.0e-3, -5.0),  # about -5
])
def test_growth_rate_converges_with_the_step(over, speed, depth, converged):
    """Example 4 near a boundary: the growth rate converges as the step shrinks
    (differences fall by >= 2.5x per halving) to the issue's independent value and
    to the semi-discretisation's Floquet rate log|mu|/T (an implicit monodromy, not
    this explicit integrator); the default step (>= 32 steps in each tooth's cut
    window) is within 0.6 1/s and has the right sign, where the old 16 steps per
    tooth period gave -4.5 and +1.0 1/s."""
    from chatter_monitor.stability import semidiscretization as sd
    cfg = config.load(EX4, over)
    st = build_structure(cfg)
    window = min(sd.cut_window_fraction(cfg.cutting), 1.0)
    base = int(np.ceil(8 / window))
    rates = [simulate(st, cfg.cutting, speed, [depth], duration=0.6, steps_per_tooth=m).growth_rate_per_s[0]
             for m in (base, 2 * base, 4 * base)]
    d = np.abs(np.diff(rates))
    assert d[0] > 2.5 * d[1]
    assert rates[-1] == pytest.approx(converged, abs=0.5)
    period = 2 * np.pi / (cfg.cutting.teeth * speed)
    mu = abs(sd.floquet_multipliers(st, cfg.cutting, speed, depth, steps=64)[0])
    assert rates[-1] == pytest.approx(np.log(mu) / period, abs=0.4)
    auto = simulate(st, cfg.cutting, speed, [depth], duration=0.6)
    assert auto.steps_in_cut >= 32
    assert auto.growth_rate_per_s[0] == pytest.approx(rates[-1], abs=0.6)
    assert np.sign(auto.growth_rate_per_s[0]) == np.sign(converged)
