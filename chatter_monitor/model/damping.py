"""Modal loss factor by the energy approach and damping calibration (eqs. 22-27).

Following model-notes 3: the ratio X^T C-hat X / X^T K-hat X of eq. (25) is the
specific damping capacity of the bar's first mode (Table 7 prints it); the loss
factor is eta_I = ratio / (2 pi), the internal damping ratio zeta_I = eta_I / 2
(eq. 24), and C_I, C_E follow from the total ratio zeta of mode 1 (eqs. 22-23).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from chatter_monitor.model.config import DampingConfig
from chatter_monitor.core.errors import ConfigError


@dataclass(frozen=True)
class DampingCalibration:
    """Result of the eq. (22)-(27) calibration.

    specific_damping_capacity: Table 7 ratio (fraction), mode 1
    loss_factor: eta_I = ratio / 2 pi
    internal_ratio, external_ratio: zeta_I, zeta_E of mode 1 (after switches)
    c_internal: C_I, Kelvin-Voigt coefficient, Pa s
    c_external: C_E, viscous coefficient per length, N s / m^2
    """

    specific_damping_capacity: float
    loss_factor: float
    internal_ratio: float
    external_ratio: float
    c_internal: float
    c_external: float


def first_mode(stiffness: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Undamped first mode X of the non-rotating bar (K X = w^2 M X), real vector."""
    w2, vecs = scipy.linalg.eig(stiffness, mass)
    order = np.argsort(w2.real)
    return np.real_if_close(vecs[:, order[0]], tol=1e6).real


def calibrate(*, stiffness: np.ndarray, mass: np.ndarray, damping_stiffness: np.ndarray,
              area_moment: np.ndarray, overlap: np.ndarray,
              damping: DampingConfig) -> DampingCalibration:
    """Calibrate C_I and C_E on the first Galerkin term (eqs. 22-25).

    ``mass`` is the system mass matrix of one plane (M-bar plus the rotary
    term of the chosen reading); ``stiffness`` is D-bar; ``damping_stiffness``
    the eq. (27) matrix; ``area_moment`` int I psi'' psi''; ``overlap`` int psi psi.
    """
    x = first_mode(stiffness, mass)
    ratio = float(x @ damping_stiffness @ x / (x @ stiffness @ x))      # eq. (25) w/o 1/2pi
    eta = ratio / (2.0 * np.pi)                                       # eq. (25)
    zeta_i = 0.5 * eta                                                # eq. (24)
    zeta = damping.total_ratio
    if zeta_i > zeta:
        raise ConfigError(
            f"damping.total_ratio: {zeta:g} is below the internal damping ratio of the "
            f"laminate ({zeta_i:.4g}); the external damping would be negative")
    zeta_e = zeta - zeta_i
    scale = 2.0 * np.sqrt(stiffness[0, 0] * mass[0, 0])
    d_i = scale * zeta_i                                              # eq. (23)
    d_e = scale * zeta_e                                              # eq. (22) minus (23)
    if not damping.internal:
        zeta_i, d_i = 0.0, 0.0
    if not damping.external:
        zeta_e, d_e = 0.0, 0.0
    return DampingCalibration(
        specific_damping_capacity=ratio, loss_factor=eta,
        internal_ratio=zeta_i, external_ratio=zeta_e,
        c_internal=d_i / area_moment[0, 0], c_external=d_e / overlap[0, 0])
