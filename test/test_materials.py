"""Ply stiffness and damping (Appendix, eqs. A.1-A.3, 27) and the Table 7 ratio.

Table 7 of the seed paper prints the ratio X^T C-hat X / X^T K-hat X of eq. (25)
without its 1/(2 pi) (model-notes 3): 0.4500 / 1.1236 / 4.2200 % for a [±θ]_8
bar at 0 / 45 / 90 deg, and Fig. 6 puts the maximum, about 4.28 %, near 81 deg.
"""

import math

import numpy as np
import pytest

from chatter_monitor.model import config
from chatter_monitor.model.config import MaterialConfig, SpecificDampingCapacities
from chatter_monitor.model.materials import (damping_stiffness_11, off_axis_damping,
                                       off_axis_stiffness, qbar11, reduced_stiffness)
from chatter_monitor.model.rotor import RotorModel

T2 = MaterialConfig()  # Table 2 ply


def jones_qbar(mat, theta_deg):
    """Textbook closed forms of the off-axis reduced stiffness (Jones, eq. 2.85)."""
    nu21 = mat.nu12 * mat.E22 / mat.E11
    d = 1 - mat.nu12 * nu21
    q11, q22, q12, q66 = mat.E11 / d, mat.E22 / d, mat.nu12 * mat.E22 / d, mat.G12
    c, s = math.cos(math.radians(theta_deg)), math.sin(math.radians(theta_deg))
    return np.array([
        [q11 * c**4 + 2 * (q12 + 2 * q66) * s**2 * c**2 + q22 * s**4,
         (q11 + q22 - 4 * q66) * s**2 * c**2 + q12 * (s**4 + c**4),
         (q11 - q12 - 2 * q66) * s * c**3 + (q12 - q22 + 2 * q66) * s**3 * c],
        [0, q11 * s**4 + 2 * (q12 + 2 * q66) * s**2 * c**2 + q22 * c**4,
         (q11 - q12 - 2 * q66) * s**3 * c + (q12 - q22 + 2 * q66) * s * c**3],
        [0, 0, (q11 + q22 - 2 * q12 - 2 * q66) * s**2 * c**2 + q66 * (s**4 + c**4)],
    ])


def test_reduced_stiffness_table2():
    q = reduced_stiffness(T2)
    d = 1 - 0.3 * 0.3 * 7.2 / 172.7
    assert q[0, 0] == pytest.approx(172.7e9 / d, rel=1e-12)
    assert q[1, 1] == pytest.approx(7.2e9 / d, rel=1e-12)
    assert q[0, 1] == q[1, 0] == pytest.approx(0.3 * 7.2e9 / d, rel=1e-12)
    assert q[2, 2] == 3.76e9 and q[0, 2] == q[1, 2] == 0.0


@pytest.mark.parametrize("theta", [0, 15, 30, 45, 60, 75, 81, 90, -30, -45, 135])
def test_off_axis_stiffness_matches_textbook_forms(theta):
    qb = off_axis_stiffness(T2, theta)
    ref = jones_qbar(T2, theta)
    assert np.allclose(qb, qb.T, rtol=0, atol=1e-6 * qb[0, 0])
    iu = np.triu_indices(3)
    assert np.allclose(qb[iu], ref[iu], rtol=1e-10, atol=1e-6)
    assert qbar11(T2, theta) == pytest.approx(ref[0, 0], rel=1e-12)     # eq. (A.1)


def test_off_axis_stiffness_invariants():
    q = reduced_stiffness(T2)
    for theta in np.linspace(0, 180, 13):
        qb = off_axis_stiffness(T2, theta)
        assert qb[0, 0] + qb[1, 1] + 2 * qb[0, 1] == pytest.approx(q[0, 0] + q[1, 1] + 2 * q[0, 1])
        assert qb[2, 2] - qb[0, 1] == pytest.approx(q[2, 2] - q[0, 1])
    assert off_axis_stiffness(T2, 90)[0, 0] == pytest.approx(q[1, 1])


def test_isotropic_ply_is_angle_independent():
    e, nu = 70e9, 0.33
    iso = MaterialConfig(density=2700, E11=e, E22=e, G12=e / (2 * (1 + nu)), nu12=nu)
    q0 = off_axis_stiffness(iso, 0)
    for theta in (10, 33, 45, 72, 90):
        assert np.allclose(off_axis_stiffness(iso, theta), q0, rtol=0, atol=1e-6 * q0[0, 0])
    assert q0[0, 0] == pytest.approx(e / (1 - nu**2))


def test_off_axis_damping_is_a_similarity_transform():
    p = T2.sdc
    assert off_axis_damping(T2, 0) == pytest.approx(np.diag([p.psi1, p.psi2, p.psi6]))
    assert off_axis_damping(T2, 90) == pytest.approx(np.diag([p.psi2, p.psi1, p.psi6]), abs=1e-15)
    for theta in (20, 45, 81):
        eta = off_axis_damping(T2, theta)
        assert np.sort(np.linalg.eigvals(eta).real) == pytest.approx(
            np.sort([p.psi1, p.psi2, p.psi6]), rel=1e-12)


def test_damping_stiffness_on_axis():
    q = reduced_stiffness(T2)
    assert damping_stiffness_11(T2, 0) == pytest.approx(0.0045 * q[0, 0], rel=1e-12)
    assert damping_stiffness_11(T2, 90) == pytest.approx(0.0422 * q[1, 1], rel=1e-12)
    # even in theta: a +theta / -theta pair dissipates alike
    assert damping_stiffness_11(T2, 37) == pytest.approx(damping_stiffness_11(T2, -37), rel=1e-12)


def test_uniform_sdc_gives_uniform_ratio():
    # if every psi is the same the material dissipates psi of any stored energy
    mat = MaterialConfig(sdc=SpecificDampingCapacities(0.02, 0.02, 0.02, 0.02, 0.02))
    for theta in (0, 30, 45, 81, 90):
        assert damping_stiffness_11(mat, theta) / qbar11(mat, theta) == pytest.approx(0.02, rel=1e-12)


# --------------------------------------------------------------------------- Table 7
TABLE7_BAR = {"length": 0.6, "tip_outer_radius": 0.03, "taper_ratio": 1.0, "layup": "[±0]_8"}


def sdc(theta, modes=3, **bar):
    raw = {"bar": dict(TABLE7_BAR, layup=f"[±{theta:g}]_8", **bar), "modes": modes}
    return RotorModel(config.from_dict(raw)).damping.specific_damping_capacity


@pytest.mark.parametrize("theta, percent", [(0, 0.4500), (45, 1.1236), (90, 4.2200)])
@pytest.mark.parametrize("modes", [2, 3, 4])
def test_table7_ratio_four_digits(theta, percent, modes):
    # Table 7 rows N = 2, 3, 4 (L/d = 10, sigma = 1); every printed digit must match
    assert abs(100 * sdc(theta, modes) - percent) < 5e-5


def test_table7_ratio_is_the_ply_ratio_for_any_N():
    # For a [±θ] bar D11^I(x) = (ply ratio) D11(x) exactly, so the eq. (25) ratio
    # is the same for every N.  (The paper's N = 1 row, 0.4506 / 1.1241 / 4.2203 %,
    # differs in the last digits; ours is the exact ply ratio even at N = 1.)
    for theta in (0, 45, 90):
        ply = damping_stiffness_11(T2, theta) / qbar11(T2, theta)
        for n in (1, 2, 6):
            assert sdc(theta, n) == pytest.approx(ply, rel=1e-10)


def test_fig6_maximum_near_81_degrees():
    angles = np.arange(0.0, 90.0001, 0.25)
    ratios = np.array([sdc(a, modes=1) for a in angles])
    i = int(np.argmax(ratios))
    assert 80.0 <= angles[i] <= 82.0
    assert 4.27 <= 100 * ratios[i] <= 4.29
    # rises monotonically from 0 deg to the maximum, then falls slightly to 4.22 % at 90 deg
    assert np.all(np.diff(ratios[: i + 1]) > 0)
    assert np.all(np.diff(ratios[i:]) < 0)
    assert 100 * (ratios[i] - ratios[-1]) == pytest.approx(4.28 - 4.22, abs=0.01)  # Fig. 6 text


@pytest.mark.parametrize("theta", [0, 45, 90])
def test_ratio_independent_of_taper_and_aspect_ratio(theta):
    # Figs. 7-8: aspect ratio and taper ratio have no effect on the modal loss factor
    ref = sdc(theta)
    for sigma in (0.25, 0.5, 0.75, 1.0):
        assert sdc(theta, tip_outer_radius=0.03 * sigma, taper_ratio=sigma) == pytest.approx(ref, rel=1e-9)
    for ld in (5, 10, 15, 20, 30):
        assert sdc(theta, length=0.06 * ld) == pytest.approx(ref, rel=1e-9)
    # a tube of the same layup too
    assert sdc(theta, wall_thickness=0.005) == pytest.approx(ref, rel=1e-9)


def test_loss_factor_and_internal_ratio_from_table7_ratio():
    m = RotorModel(config.from_dict({"bar": dict(TABLE7_BAR, layup="[±45]_8")}))
    d = m.damping
    assert d.loss_factor == pytest.approx(d.specific_damping_capacity / (2 * math.pi), rel=1e-14)  # eq. 25
    assert d.internal_ratio == pytest.approx(d.loss_factor / 2, rel=1e-14)                        # eq. 24
    assert d.internal_ratio + d.external_ratio == pytest.approx(0.01, rel=1e-14)
