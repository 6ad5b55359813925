"""Rotating composite cutter bar: system matrices, whirl eigen-analysis,
Campbell data, critical speed and internal-damping instability thresholds
(sections 2.1 and 2.3; eqs. 19-28).

Because the bar is axisymmetric, the two bending planes combine exactly into
the complex coordinate r = u_y + i u_z.  The 2N real equations of eq. (19)
become N complex ones,

    M r'' + (D - i s Omega G) r' + (K-bar - i s Omega D^I) r = 0,

where s is the spin sign.  The bar spins the way its teeth advance
(model-notes 9): eq. (16) puts tooth j at (sin phi_j, cos phi_j) in (y, z),
i.e. at r = i exp(-i phi_j), turning as exp(-i Omega t), so by default
(``cutting.spin_sense: with_teeth``) s = -1 -- the rotor matrices at -Omega in
the real (U_y, U_z) form.  ``against_teeth`` (s = +1, the bar turning from +y
toward +z) is the old literal combination, kept to compare with the paper's
printed figures.  Forward whirl modes turn with the spin, e^(s i omega t);
:meth:`RotorModel.whirl_eigenvalues` returns them with Im > 0 whatever s is,
backward ones conjugated likewise (|Im| is the whirl frequency).  Reversing
the spin conjugates the spectrum, so frequencies, decay rates, the critical
speed and every threshold are the same for both senses; what changes is how
the whirl modes meet the cutting force.  The union of
these eigenvalues and their conjugates is exactly the spectrum of eq. (28);
:meth:`RotorModel.real_matrices` builds eq. (20) for the time-domain solver
and for the test that checks the equivalence.

Units: rad/s for speeds and frequencies, 1/s for decay rates.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from chatter_monitor.model.config import ModelConfig
from chatter_monitor.model.damping import DampingCalibration, calibrate
from chatter_monitor.core.errors import ConfigError
from chatter_monitor.model.galerkin import GalerkinMatrices, assemble
from chatter_monitor.model.section import TaperedLaminatedBar


@dataclass(frozen=True)
class CampbellResults:
    """Whirl frequencies (rad/s) and decay rates (1/s) over spindle speeds (rad/s).

    Arrays have shape (len(speeds), N); column n is whirl mode n + 1, tracked
    across speed by direction (forward/backward) and frequency order.
    """

    speeds: np.ndarray
    forward_frequency: np.ndarray
    backward_frequency: np.ndarray
    forward_decay: np.ndarray
    backward_decay: np.ndarray

    def to_csv_rows(self):
        """Rows for a CSV: speed, then FW/BW frequency (Hz) and decay per mode."""
        n = self.forward_frequency.shape[1]
        header = ["speed_rad_s"]
        for j in range(1, n + 1):
            header += [f"fw{j}_hz", f"bw{j}_hz", f"fw{j}_decay_per_s", f"bw{j}_decay_per_s"]
        rows = [header]
        for i, w in enumerate(self.speeds):
            row = [f"{w:.10g}"]
            for j in range(n):
                row += [f"{self.forward_frequency[i, j] / (2 * np.pi):.8g}",
                        f"{self.backward_frequency[i, j] / (2 * np.pi):.8g}",
                        f"{self.forward_decay[i, j]:.8g}", f"{self.backward_decay[i, j]:.8g}"]
            rows.append(row)
        return rows


@dataclass(frozen=True)
class ThresholdResults:
    """Critical speed and instability thresholds (rad/s; None where none found).

    critical_speed: lowest Omega with omega_BW1(Omega) = Omega.
    mode_thresholds: per forward whirl mode, the speed where its decay rate
        crosses zero (None if it stays negative up to ``search_limit``).
    system_threshold: the lowest of the mode thresholds.
    """

    critical_speed: float | None
    mode_thresholds: list[float | None]
    system_threshold: float | None
    search_limit: float
    governing_mode: int | None = field(default=None)  # 1-based whirl mode number


class RotorModel:
    """Galerkin model of the rotating tapered composite bar (one configuration)."""

    def __init__(self, cfg: ModelConfig):
        if cfg.bar is None:
            raise ConfigError("bar: the rotor model needs a 'bar:' section")
        self.cfg = cfg
        self.bar = TaperedLaminatedBar(cfg.bar, cfg.material)
        self.n = cfg.modes
        g: GalerkinMatrices = assemble(self.bar, self.n, cfg.galerkin.quadrature_points)
        self.galerkin = g
        if cfg.galerkin.rotary_inertia == "energy":
            self.mass = g.mass + g.rotary_energy        # M = M-bar + int I_m psi' psi'
            self.gyro = 2.0 * g.rotary_energy            # real form: C_yz = +Omega G
        else:
            self.mass = g.mass - g.rotary_paper         # eq. (20): M-bar - I-bar_m
            self.gyro = -2.0 * g.rotary_paper            # eq. (20): C_yz = -2 Omega I-bar_m
        self.mass = self.mass + g.tip_inertia            # head at x = l (zero without one)
        self.gyro = self.gyro + g.tip_gyroscopic
        self.stiffness = g.stiffness
        self.damping: DampingCalibration = calibrate(
            stiffness=g.stiffness, mass=self.mass, damping_stiffness=g.damping_stiffness,
            area_moment=g.area_moment, overlap=g.overlap, damping=cfg.damping)
        self.internal = self.damping.c_internal * g.area_moment     # D-bar^I of eq. (21)
        self.external = self.damping.c_external * g.overlap         # D-bar^E of eq. (21)
        self.tip = g.tip
        self._minv = np.linalg.inv(self.mass)
        #: spin sign s: -1 spins as exp(-i Omega t) with the teeth (model-notes 9)
        self.spin = -1.0 if cfg.cutting.spin_sense == "with_teeth" else 1.0

    # ------------------------------------------------------------------ matrices
    def complex_matrices(self, speed: float):
        """(M, C_c, K_c) of the complex-coordinate equation at speed Omega (rad/s)."""
        speed = self.spin * speed
        c = self.internal + self.external - 1j * speed * self.gyro
        k = self.stiffness - 1j * speed * self.internal
        return self.mass.astype(complex), c, k

    def real_matrices(self, speed: float):
        """(M, C(Omega), K(Omega)) of eq. (20), 2N x 2N real, order (U_y, U_z).

        Evaluated at s Omega (s = spin sign, -1 by default: model-notes 9)."""
        speed = self.spin * speed
        z = np.zeros_like(self.mass)
        d = self.internal + self.external
        m = np.block([[self.mass, z], [z, self.mass]])
        c = np.block([[d, speed * self.gyro], [-speed * self.gyro, d]])
        k = np.block([[self.stiffness, speed * self.internal],
                      [-speed * self.internal, self.stiffness]])
        return m, c, k

    def state_matrices(self, speeds: np.ndarray) -> np.ndarray:
        """Complex first-order matrices A(s Omega), shape (len(speeds), 2N, 2N) (s: spin sign)."""
        speeds = self.spin * np.atleast_1d(np.asarray(speeds, dtype=float))
        n = self.n
        mk = self._minv @ self.stiffness
        mki = self._minv @ self.internal
        md = self._minv @ (self.internal + self.external)
        mg = self._minv @ self.gyro
        a = np.zeros((speeds.size, 2 * n, 2 * n), dtype=complex)
        a[:, :n, n:] = np.eye(n)
        a[:, n:, :n] = -(mk[None] - 1j * speeds[:, None, None] * mki[None])
        a[:, n:, n:] = -(md[None] - 1j * speeds[:, None, None] * mg[None])
        return a

    # ------------------------------------------------------------------ eigen
    def whirl_eigenvalues(self, speeds: np.ndarray):
        """Forward and backward eigenvalues, each (len(speeds), N), sorted by frequency.

        Forward (whirl in the spin sense, e^(s i omega t)) and backward,
        both returned with positive imaginary part (the frequency).
        """
        lam = np.linalg.eigvals(self.state_matrices(speeds))
        if self.spin < 0:
            lam = np.conj(lam)     # whirl measured in the spin sense
        order = np.argsort(lam.imag, axis=1)
        lam = np.take_along_axis(lam, order, axis=1)
        n = self.n
        backward = np.conj(lam[:, :n][:, ::-1])
        forward = lam[:, n:]
        return forward, backward

    def natural_frequencies(self) -> np.ndarray:
        """Undamped non-rotating natural frequencies of one plane, rad/s, ascending."""
        w2 = scipy.linalg.eigvals(self.stiffness, self.mass)
        return np.sort(np.sqrt(np.abs(w2.real)))

    def run_campbell(self, speeds: np.ndarray) -> CampbellResults:
        """Campbell diagram and decay-rate data at the given speeds (rad/s)."""
        speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
        fw, bw = self.whirl_eigenvalues(speeds)
        return CampbellResults(speeds=speeds, forward_frequency=fw.imag,
                               backward_frequency=bw.imag, forward_decay=fw.real,
                               backward_decay=bw.real)

    def search_limit(self) -> float:
        """Upper speed of the threshold search, rad/s (default 100 omega_1)."""
        lim = self.cfg.analysis.speed_max_rad_s
        return float(lim) if lim is not None else 100.0 * float(self.natural_frequencies()[0])

    def run_thresholds(self, campbell: CampbellResults | None = None) -> ThresholdResults:
        """Critical speed and per-mode / system instability thresholds (rad/s).

        Sign changes are bracketed on the Campbell grid and refined with Brent's
        method on the exact eigenvalues (not read off the grid).
        """
        limit = self.search_limit()
        if campbell is None or campbell.speeds[-1] < limit:
            campbell = self.run_campbell(np.linspace(0.0, limit, self.cfg.analysis.campbell_points))
        speeds = campbell.speeds

        def fw(j):
            return lambda w: float(self.whirl_eigenvalues([w])[0][0, j].real)

        def bw1(w):
            return float(self.whirl_eigenvalues([w])[1][0, 0].imag) - w

        critical = _first_root(bw1, speeds, campbell.backward_frequency[:, 0] - speeds)
        thresholds: list[float | None] = []
        for j in range(self.n):
            if self.damping.c_internal == 0.0:
                # no circulatory term: a damped gyroscopic system cannot lose stability
                thresholds.append(None)
                continue
            thresholds.append(_first_root(fw(j), speeds, campbell.forward_decay[:, j]))
        found = [(t, j) for j, t in enumerate(thresholds) if t is not None]
        system, governing = (min(found) if found else (None, None))
        return ThresholdResults(critical_speed=critical, mode_thresholds=thresholds,
                                system_threshold=system, search_limit=limit,
                                governing_mode=None if governing is None else governing + 1)


def _first_root(func, grid: np.ndarray, values: np.ndarray) -> float | None:
    """First sign change of ``values`` (negative/positive -> other) on ``grid``, refined."""
    s = np.sign(values)
    idx = np.nonzero(s[:-1] * s[1:] <= 0)[0]
    for i in idx:
        if values[i] == 0.0:
            return float(grid[i])
        try:
            return float(brentq(func, grid[i], grid[i + 1], xtol=1e-9, rtol=1e-12))
        except ValueError:
            continue
    return None
