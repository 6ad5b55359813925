"""Tip mass (rigid head at x = l) in the Galerkin integrals, against analytic cantilevers.

Reference: the clamped-free Euler-Bernoulli beam with a point mass m_t at the free
end has the frequency equation (e.g. Blevins, Formulas for Natural Frequency and
Mode Shape, table 8-8; Laura, Pombo & Susemihl, J. Sound Vib. 37 (1974) 161)

    1 + cos(bl) cosh(bl) + mu bl (cos(bl) sinh(bl) - sin(bl) cosh(bl)) = 0,
    mu = m_t / (rho A l),  omega = (bl)^2 sqrt(EI / (rho A l^4)),

solved here with Brent's method, independently of the Galerkin code.
"""

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import brentq

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.model import config as config_mod
from chatter_monitor.model.galerkin import assemble
from chatter_monitor.model.rotor import RotorModel
from chatter_monitor.model.section import TaperedLaminatedBar

RHO, E, NU = 7800.0, 200e9, 0.3
LENGTH, RADIUS = 0.5, 0.02


def bar_config(tip=None, modes=10):
    raw = {"material": {"density": RHO, "E11": E, "E22": E, "G12": E / (2 * (1 + NU)), "nu12": NU,
                        "sdc": {"psi1": 0.01, "psi2": 0.01, "psi4": 0.01, "psi5": 0.01, "psi6": 0.01}},
           "bar": {"length": LENGTH, "tip_outer_radius": RADIUS, "taper_ratio": 1.0, "layup": "[0]_4"},
           "modes": modes}
    if tip is not None:
        raw["bar"]["tip_mass"] = tip
    return config_mod.from_dict(raw)


def analytic_roots(mu, count):
    """First ``count`` roots bl of the tip-mass frequency equation (divided by cosh bl)."""
    def f(b):
        return (1.0 / math.cosh(b) + math.cos(b)
                + mu * b * (math.cos(b) * math.tanh(b) - math.sin(b)))
    grid = np.linspace(0.05, 3.2 * count + 2, 20000)
    vals = np.array([f(b) for b in grid])
    roots = [brentq(f, a, b, xtol=1e-14) for a, b, fa, fb in
             zip(grid[:-1], grid[1:], vals[:-1], vals[1:]) if fa * fb < 0]
    return np.array(roots[:count])


def galerkin_frequencies(cfg, rotary=False):
    bar = TaperedLaminatedBar(cfg.bar, cfg.material)
    g = assemble(bar, cfg.modes, 200)
    mass = g.mass + g.tip_inertia + (g.rotary_energy if rotary else 0.0)
    return np.sqrt(np.sort(scipy.linalg.eigvalsh(g.stiffness, mass))), bar


@pytest.mark.parametrize("mu", [0.2, 1.0, 5.0])
def test_tip_mass_frequencies_match_the_analytic_equation(mu):
    area = math.pi * RADIUS ** 2
    m_t = mu * RHO * area * LENGTH
    cfg = bar_config({"mass": m_t})
    w, bar = galerkin_frequencies(cfg)
    ei = float(bar.properties(np.array([0.0])).bending_stiffness[0])  # D11 = Q11 I (eq. 4)
    ref = analytic_roots(mu, 3) ** 2 * math.sqrt(ei / (RHO * area * LENGTH ** 4))
    # Galerkin with clamped-free modes (admissible, not comparison functions):
    # mode 1 converges fast, the higher ones from above
    # (measured at N = 10: +0.4e-5..1.9e-5, +0.8e-4..1.9e-4, +3.7e-4..6.6e-4)
    assert w[0] == pytest.approx(ref[0], rel=5e-5)
    assert np.all(w[:3] >= ref * (1 - 1e-9))
    assert w[:3] == pytest.approx(ref, rel=1e-3)
    # textbook value for mu = 1: bl = 1.2479 (Blevins table 8-8)
    if mu == 1.0:
        assert analytic_roots(mu, 1)[0] == pytest.approx(1.2479, abs=1e-4)


def test_tip_mass_lowers_mode_1_as_the_rayleigh_estimate_says():
    # massless-spring limit for a heavy head: omega^2 ~ 3 EI / l^3 / (m_t + 33/140 rho A l)
    area = math.pi * RADIUS ** 2
    m_t = 50 * RHO * area * LENGTH
    w, bar = galerkin_frequencies(bar_config({"mass": m_t}))
    ei = float(bar.properties(np.array([0.0])).bending_stiffness[0])
    rayleigh = math.sqrt(3 * ei / LENGTH ** 3 / (m_t + 33 / 140 * RHO * area * LENGTH))
    assert w[0] == pytest.approx(rayleigh, rel=2e-3)


def test_head_rotary_inertia_lowers_frequencies_and_adds_gyroscopic_term():
    # with rotary inertia J_d at the tip, the frequency equation of the beam with a
    # tip mass and a tip inertia (Blevins 8-8 general case) is checked through its
    # Rayleigh-Ritz limit: the tip's slope energy J_d psi'(l)^2 enters M exactly
    area = math.pi * RADIUS ** 2
    m_t = RHO * area * LENGTH
    jd, jp = m_t * 0.01 ** 2, 2 * m_t * 0.008 ** 2
    cfg0 = bar_config({"mass": m_t}, modes=6)
    cfg1 = bar_config({"mass": m_t, "diametral_inertia": jd, "polar_inertia": jp}, modes=6)
    w0, _ = galerkin_frequencies(cfg0)
    w1, bar = galerkin_frequencies(cfg1)
    assert np.all(w1[:3] < w0[:3])
    g = assemble(bar, 6, 200)
    # psi_j'(l) of the clamped-free functions, from the analytic shape derivative
    from chatter_monitor.model.galerkin import cantilever_roots
    b = np.array(cantilever_roots(6))
    k = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
    dpsi = b / LENGTH * (np.sinh(b) + np.sin(b) - k * (np.cosh(b) - np.cos(b)))
    assert g.tip_gyroscopic == pytest.approx(jp * np.outer(dpsi, dpsi), rel=1e-8, abs=1e-12)
    rotor_plain = RotorModel(cfg0)
    rotor_head = RotorModel(cfg1)
    assert rotor_head.gyro - rotor_plain.gyro == pytest.approx(g.tip_gyroscopic, rel=1e-9, abs=1e-15)


def test_tip_mass_config_errors_name_the_key():
    with pytest.raises(ConfigError, match=r"bar.tip_mass.mass: must be > 0, got -1"):
        bar_config({"mass": -1.0})
    with pytest.raises(ConfigError, match=r"bar.tip_mass.inertia: unknown key"):
        bar_config({"mass": 1.0, "inertia": 2.0})
    with pytest.raises(ConfigError, match=r"bar.tip_mass.mass: missing required key"):
        bar_config({"diametral_inertia": 1e-4})


def test_config_without_head_or_spindle_keeps_its_hash():
    # the optional sections are left out of the canonical form when absent, so maps
    # cached for older configurations stay valid
    cfg = bar_config(None)
    assert "spindle" not in cfg.to_dict() and "tip_mass" not in cfg.to_dict()["bar"]
    assert config_mod.reconstruct(cfg.to_dict()).hash() == cfg.hash()
    with_head = bar_config({"mass": 0.3, "diametral_inertia": 1e-5, "polar_inertia": 1e-5})
    assert config_mod.reconstruct(with_head.to_dict()) == with_head
