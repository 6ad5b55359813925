"""Orthotropic ply: off-axis reduced stiffness and off-axis damping (Appendix).

All moduli in Pa; angles in degrees at the public edge, radians inside.
"""

from __future__ import annotations

import numpy as np

from chatter_monitor.model.config import MaterialConfig

#: in-plane Voigt indices (1, 2, 6) inside the 6 x 6 ordering (1..6)
_INPLANE = [0, 1, 5]


def reduced_stiffness(mat: MaterialConfig) -> np.ndarray:
    """On-axis plane-stress reduced stiffness Q (3 x 3, order 1, 2, 6), Pa."""
    nu21 = mat.nu12 * mat.E22 / mat.E11
    d = 1.0 - mat.nu12 * nu21
    return np.array([
        [mat.E11 / d, mat.nu12 * mat.E22 / d, 0.0],
        [mat.nu12 * mat.E22 / d, mat.E22 / d, 0.0],
        [0.0, 0.0, mat.G12],
    ])


def transformation_6(theta_rad: float) -> np.ndarray:
    """The 6 x 6 stress transformation matrix [T] of eq. (A.3)."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.array([
        [c * c, s * s, 0, 0, 0, 2 * c * s],
        [s * s, c * c, 0, 0, 0, -2 * c * s],
        [0, 0, 1, 0, 0, 0],
        [0, 0, 0, c, -s, 0],
        [0, 0, 0, s, c, 0],
        [-c * s, c * s, 0, 0, 0, c * c - s * s],
    ])


def off_axis_stiffness(mat: MaterialConfig, theta_deg: float) -> np.ndarray:
    """Off-axis reduced stiffness Q-bar (3 x 3, order 1, 2, 6), Pa.

    Q-bar = T^-1 Q T^-T with the in-plane part of [T]; Q-bar[0, 0] is eq. (A.1).
    """
    t = transformation_6(np.radians(theta_deg))[np.ix_(_INPLANE, _INPLANE)]
    ti = np.linalg.inv(t)
    return ti @ reduced_stiffness(mat) @ ti.T


def qbar11(mat: MaterialConfig, theta_deg: float) -> float:
    """Eq. (A.1): Q-bar_11 = C11 c^4 + C22 s^4 + 2 (C12 + 2 C66) s^2 c^2, Pa."""
    q = reduced_stiffness(mat)
    c, s = np.cos(np.radians(theta_deg)), np.sin(np.radians(theta_deg))
    return float(q[0, 0] * c ** 4 + q[1, 1] * s ** 4 + 2 * (q[0, 1] + 2 * q[2, 2]) * s * s * c * c)


def off_axis_damping(mat: MaterialConfig, theta_deg: float) -> np.ndarray:
    """Off-axis damping factors eta-bar (eqs. A.2-A.3), in-plane 3 x 3 (1, 2, 6).

    eta-bar = T^-1 diag(psi1, psi2, 0, psi4, psi5, psi6) T with the specific
    damping capacities of the ply (model-notes 3: Table 2's eta are psi).
    """
    t = transformation_6(np.radians(theta_deg))
    p = mat.sdc
    eta = np.linalg.inv(t) @ np.diag([p.psi1, p.psi2, 0.0, p.psi4, p.psi5, p.psi6]) @ t
    return eta[np.ix_(_INPLANE, _INPLANE)]


def damping_stiffness_11(mat: MaterialConfig, theta_deg: float) -> float:
    """Ply term of eq. (27): sum over s in (1, 2, 6) of eta-bar_1s Q-bar_s1, Pa."""
    eta = off_axis_damping(mat, theta_deg)
    qb = off_axis_stiffness(mat, theta_deg)
    return float(eta[0, :] @ qb[:, 0])
