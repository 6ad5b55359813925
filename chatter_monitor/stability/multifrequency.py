"""Multi-frequency solution (Budak & Altintas 1998) at one spindle speed.

An independent check of the semi-discretisation map: frequency domain, tip
receptance, no time stepping.  With the tooth-passing frequency w_T = S Omega
and the Fourier coefficients A_r of the T-periodic A(t) of eq. (16), a Floquet
solution tip(t) = e^(i w t) sum_k P_k e^(i k w_T t) of eq. (29) satisfies

    P_k = Phi(w + k w_T) (b K_t / 2) (1 - e^(-i w T)) sum_r A_(k-r) P_r ,

(tip(t - T) = e^(-i w T) tip(t) because e^(i k w_T T) = 1), so a boundary
point is a frequency w and a real depth b > 0 with

    det(I - (b K_t / 2) (1 - e^(-i w T)) Phi_H(w) A_H) = 0,           (MF)

Phi_H = blockdiag(Phi(w + k w_T)), A_H the block-Toeplitz matrix [A_(k-r)],
k, r = -H..H.  H = 0 is the zero-order method (A_H = A_0 = S alpha / 2 pi,
eq. 31).  For each eigenvalue nu of Phi_H A_H, b = 2 / (K_t (1 - e^(-i w T)) nu);
boundaries are where b is real and positive.  A Floquet exponent is only
defined modulo i w_T, so w is scanned over one window of width w_T around each
resonance (as Budak and Altintas do around the dominant mode); a flip lobe is
a root at w = w_T / 2 (mod w_T).

Units: rad/s, m, N/m^2.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from chatter_monitor.model.config import CuttingConfig
from chatter_monitor.stability.cutting import directional_matrix


def fourier_coefficients(cutting: CuttingConfig, harmonics: int, samples: int = 8192) -> np.ndarray:
    """A_r, r = -2H..2H, of the tooth-periodic A(t) (eq. 16), shape (4H + 1, 2, 2).

    A(t) = sum_r A_r exp(i r w_T t); computed from the exact average of A over
    ``samples`` cells (the discontinuities make the coefficients decay as 1/r)."""
    theta = (np.arange(samples) + 0.5) * (2 * np.pi / cutting.teeth / samples)
    coef = np.fft.fft(directional_matrix(theta, cutting), axis=0) / samples
    # the sample at theta_j = (j + 1/2) d: shift the phase to t = 0
    r = np.arange(-2 * harmonics, 2 * harmonics + 1)
    shift = np.exp(-1j * np.pi * r / samples)
    return coef[r % samples] * shift[:, None, None]


def _system(structure, cutting, speed, omega, harmonics, a_r):
    """Phi_H(w) A_H for frequencies ``omega`` (n,), shape (n, 2(2H+1), 2(2H+1))."""
    wt = cutting.teeth * speed
    ks = np.arange(-harmonics, harmonics + 1)
    nh = ks.size
    w = omega[:, None] + wt * ks[None, :]                        # (n, nh)
    r = structure.receptance(w.ravel()[None, :], np.array([speed]))
    phi = np.empty((omega.size, nh, 2, 2), dtype=complex)
    phi[..., 0, 0] = r.yy.reshape(omega.size, nh)
    phi[..., 0, 1] = r.yz.reshape(omega.size, nh)
    phi[..., 1, 0] = r.zy.reshape(omega.size, nh)
    phi[..., 1, 1] = r.zz.reshape(omega.size, nh)
    big_a = np.empty((nh, 2, nh, 2), dtype=complex)
    for i, k in enumerate(ks):
        for j, q in enumerate(ks):
            big_a[i, :, j, :] = a_r[k - q + 2 * harmonics]
    big_a = big_a.reshape(2 * nh, 2 * nh)
    out = np.einsum("nkab,kbc->nkac", phi, big_a.reshape(nh, 2, 2 * nh))
    return out.reshape(omega.size, 2 * nh, 2 * nh)


def _depth(nu, omega, period, cutting):
    with np.errstate(divide="ignore", invalid="ignore"):
        return 2.0 / (cutting.Kt * (1.0 - np.exp(-1j * omega * period))[..., None] * nu)


def _window_grid(structure, speed, centre, wt, harmonics, coarse=400, cluster=81):
    freq, decay = structure.resonances(np.array([speed]))
    freq, decay = np.asarray(freq)[0], np.maximum(np.asarray(decay)[0], 1e-6 * np.asarray(freq)[0])
    lo, hi = centre - 0.5 * wt, centre + 0.5 * wt
    pts = [np.linspace(lo, hi, coarse)]
    u = np.sinh(np.linspace(-np.arcsinh(100.0), np.arcsinh(100.0), cluster))
    for f, d in zip(freq, decay):
        for k in range(-harmonics, harmonics + 1):
            for c in (f - k * wt, -f - k * wt):
                if lo - 100 * d < c < hi + 100 * d:
                    pts.append(c + d * u)
    g = np.unique(np.concatenate(pts))
    g = g[(g > lo) & (g < hi) & (np.abs(g) > 1e-9)]
    return g


def _track(mats):
    """Eigenvalues along the grid with branches kept continuous (assignment by distance)."""
    nu = np.linalg.eigvals(mats)
    for i in range(1, nu.shape[0]):
        cost = np.abs(nu[i][None, :] - nu[i - 1][:, None])
        _, col = linear_sum_assignment(cost)
        nu[i] = nu[i][col]
    return nu


def boundaries(structure, cutting: CuttingConfig, speed: float, depth_max: float,
               harmonics: int = 3, refine: int = 40) -> np.ndarray:
    """Sorted boundary depths (m) in (0, depth_max] of the MF characteristic equation
    at ``speed`` (rad/s), one window of width w_T around every resonance."""
    wt = cutting.teeth * speed
    period = 2 * np.pi / wt
    a_r = fourier_coefficients(cutting, harmonics)
    freq, _ = structure.resonances(np.array([speed]))
    # one window per group of resonances closer than w_T / 4 (a whirl pair shares one)
    centres = []
    for f in np.sort(np.asarray(freq)[0]):
        if not centres or f - centres[-1][-1] > 0.25 * wt:
            centres.append([f])
        else:
            centres[-1].append(f)
    centres = [float(np.mean(c)) for c in centres]
    found = []
    for c in centres:
        grid = _window_grid(structure, speed, c, wt, harmonics)
        nu = _track(_system(structure, cutting, speed, grid, harmonics, a_r))
        b = _depth(nu, grid, period, cutting)                  # (n, branches)
        im, re = b.imag, b.real
        ok = np.isfinite(b[:-1]) & np.isfinite(b[1:]) & (re[:-1] > 0) & (re[1:] > 0)
        rows, cols = np.nonzero(ok & (np.sign(im[:-1]) != np.sign(im[1:])))
        for i, j in zip(rows, cols):
            wa, wb, fa = grid[i], grid[i + 1], im[i, j]
            ref = b[i, j]
            val = ref
            for _ in range(refine):
                wm = 0.5 * (wa + wb)
                nm = np.linalg.eigvals(_system(structure, cutting, speed, np.array([wm]), harmonics, a_r))[0]
                bm = _depth(nm, np.array([wm]), period, cutting).ravel()
                val = bm[np.argmin(np.abs(bm - ref))]
                ref = val
                if np.sign(val.imag) == np.sign(fa):
                    wa, fa = wm, val.imag
                else:
                    wb = wm
            if abs(val.imag) <= 1e-6 * abs(val) and 0 < val.real <= depth_max:
                found.append(float(val.real))
    if not found:
        return np.zeros(0)
    found = np.sort(np.array(found))
    keep = np.concatenate([[True], np.diff(found) > 1e-6 * found[1:]])
    return found[keep]
