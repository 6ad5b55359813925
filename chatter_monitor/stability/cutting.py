"""Regenerative milling force: directional coefficients (eqs. 15-17, 31-32).

Angles in radians inside (degrees only in the configuration), K_t in N/m^2.
The off-diagonal terms of eq. (32) carry the corrected ``K_r cos 2 phi``
(model-notes 2); :func:`directional_matrix_numeric` averages eq. (16)
numerically as an independent check.
"""

from __future__ import annotations

import numpy as np

from chatter_monitor.model.config import CuttingConfig


def _alpha(phi: float, kr: float) -> np.ndarray:
    """Antiderivative of the eq. (16) single-tooth matrix, the bracket of eq. (32)."""
    s2, c2 = np.sin(2 * phi), np.cos(2 * phi)
    return 0.5 * np.array([
        [c2 - 2 * kr * phi + kr * s2, -s2 - 2 * phi + kr * c2],
        [-s2 + 2 * phi + kr * c2, -c2 - 2 * kr * phi - kr * s2],
    ])


def directional_coefficients(kr: float, entry_rad: float, exit_rad: float) -> np.ndarray:
    """alpha_yy, alpha_yz, alpha_zy, alpha_zz of eq. (32) as a 2 x 2 array.

    The average directional matrix of eq. (31) is A_0 = (S / 2 pi) * alpha.
    """
    return _alpha(exit_rad, kr) - _alpha(entry_rad, kr)


def tooth_matrix(phi: np.ndarray, kr: float) -> np.ndarray:
    """Eq. (16) bracket for one tooth at immersion angles ``phi`` (without g), (..., 2, 2)."""
    phi = np.asarray(phi, dtype=float)
    s2, c2 = np.sin(2 * phi), np.cos(2 * phi)
    out = np.empty(phi.shape + (2, 2))
    out[..., 0, 0] = -(s2 + kr * (1 - c2))
    out[..., 0, 1] = -((1 + c2) + kr * s2)
    out[..., 1, 0] = (1 - c2) - kr * s2
    out[..., 1, 1] = s2 - kr * (1 + c2)
    return out


def in_cut(phi: np.ndarray, entry_rad: float, exit_rad: float) -> np.ndarray:
    """Window function g of eq. (17): 1 where entry < phi (mod 2 pi) < exit."""
    p = np.mod(phi, 2 * np.pi)
    return ((p > entry_rad) & (p < exit_rad)).astype(float)


def directional_matrix(rotation_angle: np.ndarray | float, cutting: CuttingConfig) -> np.ndarray:
    """Time-varying [A(t)] of eq. (16) at cutter rotation angle(s) Omega t, (..., 2, 2)."""
    entry, exit_ = np.radians(cutting.entry_angle_deg), np.radians(cutting.exit_angle_deg)
    theta = np.asarray(rotation_angle, dtype=float)[..., None]
    phi = theta + 2 * np.pi * np.arange(cutting.teeth) / cutting.teeth   # phi_j
    g = in_cut(phi, entry, exit_)
    return np.einsum("...j,...jab->...ab", g, tooth_matrix(phi, cutting.Kr))


def directional_matrix_numeric(cutting: CuttingConfig, samples: int = 200000) -> np.ndarray:
    """Numerical average of eq. (16) over one revolution, times 2 pi / S (= alpha)."""
    theta = (np.arange(samples) + 0.5) * (2 * np.pi / samples)
    a = directional_matrix(theta, cutting).mean(axis=0)
    return a * 2 * np.pi / cutting.teeth


def alpha_for(cutting: CuttingConfig) -> np.ndarray:
    """Closed-form alpha (eq. 32, corrected) for a cutting configuration."""
    return directional_coefficients(cutting.Kr, np.radians(cutting.entry_angle_deg),
                                    np.radians(cutting.exit_angle_deg))
