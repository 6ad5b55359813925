"""Tip receptance Phi(omega, Omega) of the cutting structure (eq. 37 reduced).

Because [Z] = psi(l) psi(l)^T has rank one per plane, eq. (40) only needs the
2 x 2 tip receptance (yy, yz, zy, zz), model-notes 7.  Three structures:

* :class:`BarStructure` - the rotating composite bar (Galerkin model).  In the
  complex coordinate r = u_y + i u_z the tip transfer is the scalar
  H(s) = psi^T (M s^2 + C_c s + K_c)^-1 psi, evaluated in pole-residue form
  from one eigen-decomposition per spindle speed; with H+ = H(i w) and
  H- = conj(H(-i w)):  Phi_yy = Phi_zz = (H+ + H-)/2,
  Phi_yz = -Phi_zy = i (H+ - H-)/2.
* :class:`LumpedStructure` - modal tap-test data (no rotation effects).
* :class:`FrfStructure` - a measured FRF table, interpolated.

Units: omega, Omega in rad/s; receptance in m/N.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chatter_monitor.model.config import ModelConfig
from chatter_monitor.core import yamlio
from chatter_monitor.core.errors import ConfigError


@dataclass
class Receptance:
    """The four tip receptance components, arrays of equal shape (m/N)."""

    yy: np.ndarray
    yz: np.ndarray
    zy: np.ndarray
    zz: np.ndarray


class Structure:
    """Interface of a cutting structure for the stability solver."""

    speed_dependent: bool = False

    def receptance(self, omega: np.ndarray, speeds: np.ndarray) -> Receptance:
        """Phi at chatter frequencies ``omega`` and spindle speeds ``speeds`` (broadcast)."""
        raise NotImplementedError

    def resonances(self, speeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(frequencies rad/s, |decay| 1/s) of the lightly damped poles, each (len(speeds), K)."""
        raise NotImplementedError

    def unstable_free_modes(self, speeds: np.ndarray) -> np.ndarray:
        """Number of unstable free-structure modes (conjugate pairs) at each speed."""
        return np.zeros(np.atleast_1d(speeds).shape, dtype=int)

    def real_system(self, speed: float):
        """(M, C, K, Psi) real second-order model for the time-domain solver; Psi is (n, 2)."""
        raise NotImplementedError


class BarStructure(Structure):
    """Rotating composite bar: speed-dependent pole-residue tip receptance."""

    speed_dependent = True

    def __init__(self, model, rotating: bool = True):
        self.model = model
        self.rotating = rotating
        self.speed_dependent = rotating
        self._cache_key = None
        self._cache = None

    def poles_residues(self, speeds: np.ndarray):
        """Poles (len, 2N) and residues (len, 2N) of H(s) at each speed."""
        speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
        key = (speeds.shape, speeds.tobytes())
        if self._cache_key == key:
            return self._cache
        m = self.model
        n = m.n
        a = m.state_matrices(speeds if self.rotating else np.zeros_like(speeds))
        lam, vec = np.linalg.eig(a)
        b = np.zeros((2 * n,), dtype=complex)
        b[n:] = m._minv @ m.tip
        right = np.linalg.solve(vec, np.broadcast_to(b, (speeds.size, 2 * n))[..., None])[..., 0]
        left = np.einsum("i,kij->kj", m.tip.astype(complex), vec[:, :n, :])
        res = left * right
        self._cache_key, self._cache = key, (lam, res)
        return lam, res

    def receptance(self, omega, speeds, *, speed_index=None) -> Receptance:
        omega = np.asarray(omega, dtype=float)
        if speed_index is None:
            lam, res = self.poles_residues(speeds)       # rows: speeds
            lam = lam.reshape(lam.shape[:1] + (1,) * (omega.ndim - 1) + lam.shape[1:])
            res = res.reshape(lam.shape)
        else:  # pairs (speed_index[k], omega[k]) with poles of a precomputed speed grid
            lam, res = self.poles_residues(speeds)
            lam, res = lam[speed_index], res[speed_index]
        s = 1j * omega[..., None]
        hp = np.sum(res / (s - lam), axis=-1)
        hm = np.sum(np.conj(res) / (s - np.conj(lam)), axis=-1)
        p = 0.5 * (hp + hm)
        q = 0.5j * (hp - hm)
        return Receptance(yy=p, yz=q, zy=-q, zz=p)

    def resonances(self, speeds):
        lam, _ = self.poles_residues(speeds)
        # forward poles show at +Im (H+), backward poles at -Im, i.e. +Im of conj (H-)
        return np.abs(lam.imag), np.abs(lam.real)

    def unstable_free_modes(self, speeds):
        lam, _ = self.poles_residues(speeds)
        return np.sum(lam.real > 0, axis=-1)

    def real_system(self, speed):
        m, c, k = self.model.real_matrices(speed if self.rotating else 0.0)
        n = self.model.n
        psi = np.zeros((2 * n, 2))
        psi[:n, 0] = self.model.tip
        psi[n:, 1] = self.model.tip
        return m, c, k, psi


class LumpedStructure(Structure):
    """Modal model: Phi_yy = sum 1 / (k (1 - r^2 + 2 i zeta r)), r = omega / omega_n."""

    def __init__(self, lumped):
        self.modes = {"y": lumped.y, "z": lumped.z}

    def _axis(self, axis, omega):
        out = np.zeros(np.shape(omega), dtype=complex)
        for md in self.modes[axis]:
            wn = 2 * np.pi * md.frequency_hz
            r = omega / wn
            out += 1.0 / (md.stiffness * (1 - r * r + 2j * md.damping_ratio * r))
        return out

    def receptance(self, omega, speeds, *, speed_index=None) -> Receptance:
        omega = np.asarray(omega, dtype=float)
        yy, zz = self._axis("y", omega), self._axis("z", omega)
        zero = np.zeros_like(yy)
        return Receptance(yy=yy, yz=zero, zy=zero.copy(), zz=zz)

    def resonances(self, speeds):
        speeds = np.atleast_1d(speeds)
        f, d = [], []
        for axis in ("y", "z"):
            for md in self.modes[axis]:
                wn = 2 * np.pi * md.frequency_hz
                f.append(wn * np.sqrt(1 - md.damping_ratio ** 2))
                d.append(md.damping_ratio * wn)
        return (np.broadcast_to(np.array(f), (speeds.size, len(f))),
                np.broadcast_to(np.array(d), (speeds.size, len(d))))

    def real_system(self, speed):
        ms, cs, ks, cols = [], [], [], []
        for ai, axis in enumerate(("y", "z")):
            for md in self.modes[axis]:
                wn = 2 * np.pi * md.frequency_hz
                mass = md.stiffness / wn ** 2
                ms.append(mass)
                cs.append(2 * md.damping_ratio * np.sqrt(md.stiffness * mass))
                ks.append(md.stiffness)
                cols.append(ai)
        psi = np.zeros((len(ms), 2))
        psi[np.arange(len(ms)), cols] = 1.0
        return np.diag(ms), np.diag(cs), np.diag(ks), psi


#: Largest FRF file read, bytes (a 100 000-line measurement is about 15 MB).
MAX_FRF_BYTES = 32 << 20
#: the largest tip compliance an FRF may have, m/N (a slender bar is 1e-6..1e-4; values in
#: um/N or mm/N read as m/N land above it)
MAX_COMPLIANCE_M_PER_N = 1e-2


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


FRF_COLUMNS = ("frequency_hz", "yy_re", "yy_im", "yz_re", "yz_im", "zy_re", "zy_im", "zz_re", "zz_im")


class FrfStructure(Structure):
    """Measured tip FRF (m/N) from a CSV, linearly interpolated in frequency."""

    def __init__(self, path: str | Path):
        p = Path(path)
        # a regular file of at most MAX_FRF_BYTES (not /dev/zero, not a FIFO); messages
        # never echo the file's content (it may be any file the config points at)
        try:
            text = yamlio.read_text(p, what="an FRF CSV file", limit=MAX_FRF_BYTES)
        except ConfigError as exc:
            raise ConfigError(f"frf_csv: {exc}") from None
        try:
            reader = csv.reader(io.StringIO(text.lstrip("\ufeff"), newline=""))   # (Excel's BOM)
            numbered = [(reader.line_num, r) for r in reader]
        except csv.Error:
            raise ConfigError(f"frf_csv: {p}: not a CSV file") from None
        # (each row keeps its own line number: comments no longer shift the ones reported)
        numbered = [(n, r) for n, r in numbered if r and not r[0].lstrip().startswith("#")]
        if not numbered:
            raise ConfigError(f"frf_csv: {p}: empty file")
        lines = [n for n, _ in numbered]
        rows = [r for _, r in numbered]
        header = tuple(h.strip() for h in rows[0])
        if header != FRF_COLUMNS:
            raise ConfigError(f"frf_csv: {p}: header must be {','.join(FRF_COLUMNS)} "
                              f"(the first line has {len(header)} other columns)")
        data = []
        for i, r in zip(lines[1:], rows[1:]):
            if len(r) != len(FRF_COLUMNS):
                raise ConfigError(f"frf_csv: {p}: line {i}: expected {len(FRF_COLUMNS)} columns, got {len(r)}")
            try:
                vals = [float(v) for v in r]
            except ValueError:
                bad = next(k for k, v in enumerate(r) if not _is_float(v))
                raise ConfigError(f"frf_csv: {p}: line {i}: column {FRF_COLUMNS[bad]} "
                                  f"is not a number") from None
            if not all(np.isfinite(vals)):
                raise ConfigError(f"frf_csv: {p}: line {i}: non-finite value")
            data.append(vals)
        if len(data) < 4:
            raise ConfigError(f"frf_csv: {p}: needs at least 4 frequency rows, got {len(data)}")
        a = np.array(data)
        if np.any(a[:, 0] < 0):
            bad = lines[1 + int(np.argmax(a[:, 0] < 0))]
            raise ConfigError(f"frf_csv: {p}: frequency_hz must be non-negative (line {bad})")
        if np.any(np.diff(a[:, 0]) <= 0):
            bad = lines[2 + int(np.argmax(np.diff(a[:, 0]) <= 0))]
            raise ConfigError(f"frf_csv: {p}: frequency_hz must be strictly increasing (line {bad})")
        mags = np.hypot(a[:, 1::2], a[:, 2::2])          # |H| of yy, yz, zy, zz, m/N
        if not np.any(mags > 0):
            raise ConfigError(f"frf_csv: {p}: the FRF is zero at every frequency (no structure)")
        if mags.max() > MAX_COMPLIANCE_M_PER_N:
            row, col = np.unravel_index(int(np.argmax(mags)), mags.shape)
            raise ConfigError(f"frf_csv: {p}: line {lines[1 + row]}: |{('yy', 'yz', 'zy', 'zz')[col]}| "
                              f"= {mags[row, col]:.3g} m/N, more than any tool's compliance "
                              f"({MAX_COMPLIANCE_M_PER_N:g} m/N): the file is read in m/N "
                              f"(are the values in um/N or mm/N?)")
        self.omega = 2 * np.pi * a[:, 0]
        self.values = {k: a[:, 1 + 2 * i] + 1j * a[:, 2 + 2 * i]
                       for i, k in enumerate(("yy", "yz", "zy", "zz"))}
        mag = np.abs(self.values["yy"]) + np.abs(self.values["zz"])
        self._peaks = self.omega[_peak_indices(mag)]

    def _interp(self, key, omega):
        v = self.values[key]
        re = np.interp(omega, self.omega, v.real, left=0.0, right=0.0)
        im = np.interp(omega, self.omega, v.imag, left=0.0, right=0.0)
        return re + 1j * im

    def receptance(self, omega, speeds, *, speed_index=None) -> Receptance:
        omega = np.asarray(omega, dtype=float)
        return Receptance(**{k: self._interp(k, omega) for k in ("yy", "yz", "zy", "zz")})

    def resonances(self, speeds):
        speeds = np.atleast_1d(speeds)
        spacing = np.median(np.diff(self.omega))
        f = self._peaks
        return (np.broadcast_to(f, (speeds.size, f.size)),
                np.broadcast_to(np.full(f.size, 5 * spacing), (speeds.size, f.size)))


def _peak_indices(mag: np.ndarray) -> np.ndarray:
    idx = np.nonzero((mag[1:-1] > mag[:-2]) & (mag[1:-1] >= mag[2:]))[0] + 1
    if idx.size == 0:
        idx = np.array([int(np.argmax(mag))])
    order = np.argsort(mag[idx])[::-1]
    return np.sort(idx[order[:6]])


def build_structure(cfg: ModelConfig) -> Structure:
    """The structure described by a configuration (bar, lumped or frf_csv)."""
    kind = cfg.structure_kind
    if kind == "bar":
        from chatter_monitor.model.rotor import RotorModel
        return BarStructure(RotorModel(cfg), rotating=cfg.map.rotating_structure)
    if kind == "lumped":
        return LumpedStructure(cfg.lumped)
    return FrfStructure(cfg.frf_csv)
