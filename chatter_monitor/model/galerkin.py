"""Galerkin discretisation with cantilever beam modes (eqs. 18, 21).

The trial functions psi_j are the mode shapes of a uniform clamped-free
Euler-Bernoulli beam, written in an overflow-free form so that N up to 12 is
accurate.  Integrals use Gauss-Legendre quadrature over [0, l].
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq

from chatter_monitor.model.section import SectionProperties, TaperedLaminatedBar


@lru_cache(maxsize=None)
def cantilever_roots(n: int) -> tuple[float, ...]:
    """First n roots (beta l) of 1 + cos(b) cosh(b) = 0: 1.8751, 4.6941, 7.8548, ..."""
    f = lambda b: np.cos(b) + 1.0 / np.cosh(b)  # noqa: E731 - same roots, no overflow
    roots = []
    for j in range(1, n + 1):
        guess = (2 * j - 1) * np.pi / 2
        roots.append(brentq(f, guess - 1.2, guess + 1.2) if j == 1 else
                     brentq(f, guess - 0.5, guess + 0.5, xtol=1e-15))
    return tuple(roots)


def mode_shapes(n: int, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """psi_j(xi) and its first two derivatives with respect to xi = x/l.

    Returns three arrays of shape (n, len(xi)); psi_j(1) = +-2.
    psi = cosh z - cos z - k (sinh z - sin z), z = beta xi, written as
    a e^z + c e^-z - cos z + k sin z with a = (1 - k)/2 computed without cancellation.
    """
    xi = np.asarray(xi, dtype=float)
    betas = np.array(cantilever_roots(n))
    psi = np.empty((n, xi.size))
    d1 = np.empty_like(psi)
    d2 = np.empty_like(psi)
    for j, b in enumerate(betas):
        denom = np.sinh(b) + np.sin(b)
        k = (np.cosh(b) + np.cos(b)) / denom
        one_minus_k = (-np.exp(-b) + np.sin(b) - np.cos(b)) / denom
        a = 0.5 * one_minus_k
        c = 0.5 * (1.0 + k)
        z = b * xi
        ep = a * np.exp(z)
        em = c * np.exp(-z)
        psi[j] = ep + em - np.cos(z) + k * np.sin(z)
        d1[j] = b * (ep - em + np.sin(z) + k * np.cos(z))
        d2[j] = b * b * (ep + em + np.cos(z) - k * np.sin(z))
    return psi, d1, d2


@dataclass(frozen=True)
class GalerkinMatrices:
    """The N x N integrals of eq. (21) and eq. (27) (SI units).

    mass:  M-bar_ij = int m psi_i psi_j                      kg
    rotary_energy:  J_ij = int I_m psi_i' psi_j'              kg (energy reading)
    rotary_paper:   I-bar_m,ij = int I_m psi_i psi_j''        kg (paper's eq. 21)
    stiffness:  D-bar_ij = int D11 psi_i'' psi_j''            N/m
    damping_stiffness:  D^I_ij = int D11^I psi_i'' psi_j''    N/m (eq. 27)
    area_moment:  int I psi_i'' psi_j''                       m (times C_I: eq. 21)
    overlap:  int psi_i psi_j                                 m (times C_E: eq. 21)
    tip:  psi_j(l)                                            -
    tip_inertia:  m_t psi_i(l) psi_j(l) + I_d psi_i'(l) psi_j'(l)   kg
        (a rigid head at x = l: its translational and rotary kinetic energy
        1/2 m_t u(l)'^2 + 1/2 I_d (du/dx)(l)'^2 add to the mass matrix, i.e.
        m(x) and I_m(x) of eq. (21) with a Dirac term at x = l; zero without a head)
    tip_gyroscopic:  I_p psi_i'(l) psi_j'(l)                  kg
        (the head's gyroscopic coupling, times Omega; the bar's own is 2 int I_m
        psi' psi' since its polar inertia per length is 2 I_m)
    """

    mass: np.ndarray
    rotary_energy: np.ndarray
    rotary_paper: np.ndarray
    stiffness: np.ndarray
    damping_stiffness: np.ndarray
    area_moment: np.ndarray
    overlap: np.ndarray
    tip: np.ndarray
    tip_inertia: np.ndarray | None = None
    tip_gyroscopic: np.ndarray | None = None

    def __post_init__(self):
        n = self.mass.shape[0]
        if self.tip_inertia is None:
            object.__setattr__(self, "tip_inertia", np.zeros((n, n)))
        if self.tip_gyroscopic is None:
            object.__setattr__(self, "tip_gyroscopic", np.zeros((n, n)))


def assemble(bar: TaperedLaminatedBar, n: int, quadrature_points: int = 96) -> GalerkinMatrices:
    """Build the Galerkin matrices for N = n trial functions."""
    l = bar.length
    nodes, weights = np.polynomial.legendre.leggauss(quadrature_points)
    xi = 0.5 * (nodes + 1.0)
    w = 0.5 * weights * l          # dx weights
    p: SectionProperties = bar.properties(xi * l)
    psi, d1, d2 = mode_shapes(n, xi)
    d1 = d1 / l                    # d/dx
    d2 = d2 / l ** 2               # d2/dx2

    def integral(f, a, b):
        return (a * (f * w)) @ b.T

    tip_psi, tip_d1, _ = mode_shapes(n, np.array([1.0]))
    tip_psi, tip_slope = tip_psi[:, 0], tip_d1[:, 0] / l      # psi_j(l), dpsi_j/dx (l)
    head = getattr(bar.bar, "tip_mass", None)
    if head is not None:
        tip_inertia = (head.mass * np.outer(tip_psi, tip_psi)
                       + head.diametral_inertia * np.outer(tip_slope, tip_slope))
        tip_gyroscopic = head.polar_inertia * np.outer(tip_slope, tip_slope)
    else:
        tip_inertia = tip_gyroscopic = np.zeros((n, n))
    return GalerkinMatrices(
        mass=integral(p.mass_per_length, psi, psi),
        rotary_energy=integral(p.rotary_inertia, d1, d1),
        rotary_paper=integral(p.rotary_inertia, psi, d2),
        stiffness=integral(p.bending_stiffness, d2, d2),
        damping_stiffness=integral(p.damping_stiffness, d2, d2),
        area_moment=integral(p.area_moment, d2, d2),
        overlap=integral(np.ones_like(xi), psi, psi),
        tip=tip_psi,
        tip_inertia=tip_inertia,
        tip_gyroscopic=tip_gyroscopic,
    )
