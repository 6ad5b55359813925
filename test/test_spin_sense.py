"""The bar spins the way its teeth advance (issue 8, model-notes 9): limit depths.

The two spin senses give measurably different limit depths on a speed-dependent
structure (solid Example 2 bar, half immersion, near the critical speed, where
the issue's independent measurement is +30 to +50 %).  Pinned against an
independent computation written here: the real (U_y, U_z) equations built from
the Galerkin pieces with the spin sign derived from eq. (16) (the tooth's
travel, test_rotor._tooth_rotation_sense), the tip receptance by a direct
solve of the 2N x 2N dynamic stiffness (no complex coordinate, no
pole-residue form), and a characteristic-root count by the argument principle
on det(I - b (K_t/2)(1 - e^(-i w T)) A_0 Phi(w)) just below and just above the
map's limit depth.  A_0 is the numerical average of eq. (16).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))

from chatter_monitor.model import config  # noqa: E402
from chatter_monitor.model.rotor import RotorModel  # noqa: E402
from chatter_monitor.stability.cutting import directional_matrix_numeric  # noqa: E402
from chatter_monitor.stability.lobes import compute_map  # noqa: E402
from test_rotor import _tooth_rotation_sense  # noqa: E402

SOLID = ROOT / "config" / "example2_solid.yaml"


def real_system(model: RotorModel, speed: float, sigma: int):
    """(M, C, K) in (U_y, U_z), spin sigma (+1: from +y toward +z), written from the
    rotating-frame damping -D^I (q' - Omega x q) and the gyroscopic coupling."""
    z = np.zeros_like(model.mass)
    d = model.internal + model.external
    w = sigma * speed
    m = np.block([[model.mass, z], [z, model.mass]])
    c = np.block([[d, w * model.gyro], [-w * model.gyro, d]])
    k = np.block([[model.stiffness, w * model.internal], [-w * model.internal, model.stiffness]])
    return m, c, k


def unstable_roots(model, cutting, speed, depth, sigma):
    """Roots of the zero-order characteristic equation in the right half-plane
    (argument principle on the imaginary axis; the structure is stable below the
    threshold, so det(I - ...) has no poles there)."""
    m, c, k = real_system(model, speed, sigma)
    n = model.n
    psi = np.zeros((2 * n, 2))
    psi[:n, 0] = model.tip
    psi[n:, 1] = model.tip
    lam = np.linalg.eigvals(np.block([[np.zeros_like(m), np.eye(2 * n)],
                                      [-np.linalg.solve(m, k), -np.linalg.solve(m, c)]]))
    assert np.all(lam.real < 0)
    wn, dn = np.abs(lam.imag), np.abs(lam.real)
    u = np.sinh(np.linspace(-np.arcsinh(3e3), np.arcsinh(3e3), 3001))
    period = 2 * np.pi / (cutting.teeth * speed)
    omega = np.unique(np.concatenate([np.geomspace(1e-2, 1e7, 60000),
                                      (wn[:, None] + dn[:, None] * u).ravel(),
                                      np.arange(1.0, 2e5, 0.05 * 2 * np.pi / period)]))
    omega = omega[omega > 0]
    dyn = k[None] - omega[:, None, None] ** 2 * m[None] + 1j * omega[:, None, None] * c[None]
    phi = np.einsum("ia,kib->kab", psi, np.linalg.solve(dyn, np.broadcast_to(psi, dyn.shape[:1] + psi.shape)))
    a0 = directional_matrix_numeric(cutting) * cutting.teeth / (2 * np.pi)
    g = depth * 0.5 * cutting.Kt * (1 - np.exp(-1j * omega * period))
    h = np.linalg.det(np.eye(2)[None] - g[:, None, None] * (a0[None] @ phi))
    dphi = np.unwrap(np.angle(h))
    return int(round(-(dphi[-1] - dphi[0]) / np.pi / 2)), int(round(-(dphi[-1] - dphi[0]) / np.pi))


def limit_depth(sense, speed):
    cfg = config.load(SOLID, [f"cutting.spin_sense={sense}", f"map.speed_min_rad_s={speed}",
                              f"map.speed_max_rad_s={speed + 1}", "map.speed_points=2"])
    smap = compute_map(cfg, verify_every=0)
    return cfg, float(smap.first_unstable_depth[0])


@pytest.mark.parametrize("speed", [1500.0, 2100.0])
def test_spin_sense_changes_limit_depth_and_the_physical_one_is_right(speed):
    tooth = _tooth_rotation_sense()                 # -1: the teeth turn from +z toward +y
    cfg_w, b_with = limit_depth("with_teeth", speed)
    cfg_a, b_against = limit_depth("against_teeth", speed)
    # measurably different: the issue measured +30 to +50 % at 1500-2400 rad/s
    assert 1.30 <= b_with / b_against <= 1.55
    model = RotorModel(cfg_w)
    # the bar spinning with its teeth, built independently, has its boundary where
    # the map's default (with_teeth) has it ...
    assert unstable_roots(model, cfg_w.cutting, speed, 0.98 * b_with, tooth)[1] == 0
    assert unstable_roots(model, cfg_w.cutting, speed, 1.02 * b_with, tooth)[1] > 0
    # ... and the old literal combination is the bar spinning against its teeth
    assert unstable_roots(model, cfg_a.cutting, speed, 0.98 * b_against, -tooth)[1] == 0
    assert unstable_roots(model, cfg_a.cutting, speed, 1.02 * b_against, -tooth)[1] > 0
    # the physical bar is stable at the old map's limit depth: the difference is real
    assert unstable_roots(model, cfg_w.cutting, speed, 1.05 * b_against, tooth)[1] == 0
