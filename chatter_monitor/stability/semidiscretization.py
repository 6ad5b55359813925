"""Semi-discretisation of the time-periodic cutting system with Floquet multipliers.

The regenerative milling system of eq. (29),

    M q'' + C(Omega) q' + K(Omega) q = Psi F(t),
    F(t) = (b K_t / 2) A(t) [tip(t) - tip(t - T)],   tip = Psi^T q,

is linear with T-periodic coefficients (T = 2 pi / (S Omega), the tooth period,
model-notes 1) and a delay equal to the period.  The zero-order method replaces
A(t) by its average (eq. 31) and so cannot show period-doubling (flip) or
secondary Hopf lobes (model-notes 10).  Here the period is kept:

* the period is split into m steps dt = T / m; the structure is propagated
  exactly over a step (matrix exponential, as in the full-discretisation of
  Ding et al. 2010), the force with a first-order hold between the nodes;
  the node value of A is its exact average over the cell around the node
  (closed-form antiderivative of eq. 16, so teeth entering and leaving the
  cut inside a step are accounted for), and the force at the step's end is
  taken implicitly (a 2 x 2 Woodbury solve per step);
* the delayed tip positions of the last period are part of the state, so one
  period maps the state z = (q, q', tip_{k-1} ... tip_{k-m}) linearly:
  z(T) = Phi(b) z(0).  Phi is the monodromy (Floquet transition) matrix; the
  cut is asymptotically stable iff every Floquet multiplier (eigenvalue of
  Phi) lies inside the unit circle (Insperger & Stepan).  A multiplier leaving
  through -1 is a flip lobe (chatter at odd multiples of half the
  tooth-passing frequency), a complex pair a (secondary) Hopf lobe.

The method is independent of the receptance and of eq. (31); the time-domain
simulation (:mod:`timedomain`) integrates the same equation forward in time
with an explicit predictor-corrector instead of forming the monodromy.

Cost per (speed, depth): m steps of O(n_s^2 (n_s + 2m)) to build Phi
(n_s = 2 x degrees of freedom), plus one real eigenvalue problem of size
n_s + 2m, which dominates; the stability map scans a geometric depth grid
per speed and refines every change of stability by regula falsi.

Units: SI, speeds and frequencies rad/s, depths m, time s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from chatter_monitor.model.config import CuttingConfig
from chatter_monitor.stability.cutting import _alpha, alpha_for

#: least steps per period of a structural mode that can chatter within the map's depths
STEPS_PER_CHATTER_PERIOD = 8
#: most steps per tooth period (the eigenvalue problem grows as n_s + 2 m)
MAX_STEPS = 80
#: boundary refinement stops when the bracket is this small (relative depth)
REFINE_TOL = 1e-3


@dataclass(frozen=True)
class Discretisation:
    """One speed's semi-discretised structure: x+ = E x + G0 u_k + G1 (u_{k+1} - u_k)."""

    speed: float          # rad/s
    steps: int            # m per tooth period
    dt: float             # s
    e: np.ndarray         # (n_s, n_s)
    g0: np.ndarray        # (n_s, 2)
    g1: np.ndarray        # (n_s, 2)
    ctip: np.ndarray      # (2, n_s)
    a_nodes: np.ndarray   # (m + 1, 2, 2) cell-averaged A at the nodes k = 0..m
    free_rate: float      # largest real part of the free structure's eigenvalues, 1/s


def cut_window_fraction(cutting: CuttingConfig) -> float:
    """Each tooth's time in the cut as a fraction of the tooth period, (exit - entry) S / 2 pi."""
    span = np.radians(cutting.exit_angle_deg - cutting.entry_angle_deg)
    return float(span * cutting.teeth / (2 * np.pi))


def cell_averaged_directional_matrix(speed: float, steps: int, cutting: CuttingConfig) -> np.ndarray:
    """(1/dt) * integral of A(t) of eq. (16) over [t_k - dt/2, t_k + dt/2], k = 0..steps.

    Exact: each tooth's window [entry, exit] is intersected with the cell in
    rotation angle and eq. (16) integrated in closed form (its antiderivative
    is the bracket of eq. 32).  (steps + 1, 2, 2).
    """
    s = cutting.teeth
    entry, exit_ = np.radians(cutting.entry_angle_deg), np.radians(cutting.exit_angle_deg)
    dphi = 2 * np.pi / (s * steps)              # rotation per step (speed cancels)
    out = np.zeros((steps + 1, 2, 2))
    for k in range(steps + 1):
        lo_c, hi_c = (k - 0.5) * dphi, (k + 0.5) * dphi
        acc = np.zeros((2, 2))
        for j in range(s):
            off = 2 * np.pi * j / s
            lo, hi = lo_c + off, hi_c + off
            # shift the window by whole turns to overlap the cell
            for turn in (-1, 0, 1, 2):
                a, b = max(lo, entry + 2 * np.pi * turn), min(hi, exit_ + 2 * np.pi * turn)
                if b > a:
                    acc += _alpha(b - 2 * np.pi * turn, cutting.Kr) - _alpha(a - 2 * np.pi * turn, cutting.Kr)
        out[k] = acc / dphi
    return out


def relevant_frequency(structure, cutting: CuttingConfig, speeds: np.ndarray, depth_max: float) -> np.ndarray:
    """Highest resonance (rad/s) per speed whose peak receptance can make the
    zero-order gain b S K_t |alpha| |Phi| / (2 pi) reach 0.25 within depth_max:
    the modes that can chatter on the map (the step must resolve them)."""
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    freq, _ = structure.resonances(speeds)
    freq = np.asarray(freq, dtype=float)
    r = structure.receptance(freq, speeds)
    peak = np.max(np.abs(np.stack([r.yy, r.yz, r.zy, r.zz])), axis=0)    # (len, K)
    gain = depth_max * cutting.teeth * cutting.Kt * np.linalg.norm(alpha_for(cutting), 2) / (2 * np.pi)
    ok = gain * peak >= 0.25
    return np.max(np.where(ok, freq, 0.0), axis=1)


def steps_for(cutting: CuttingConfig, speed, steps_in_cut: int, chatter_frequency) -> np.ndarray:
    """Steps per tooth period: at least ``steps_in_cut`` inside each tooth's cut
    window and STEPS_PER_CHATTER_PERIOD per period of the relevant chatter
    frequency (rad/s), at most MAX_STEPS."""
    speed = np.asarray(speed, dtype=float)
    period = 2 * np.pi / (cutting.teeth * speed)
    w = min(cut_window_fraction(cutting), 1.0)
    m_cut = int(np.ceil(steps_in_cut / w))
    m_wave = np.ceil(STEPS_PER_CHATTER_PERIOD * np.asarray(chatter_frequency) * period / (2 * np.pi))
    return np.clip(np.maximum(m_cut, m_wave), 2, MAX_STEPS).astype(int)


def state_space(structure, speed: float):
    """First-order form x' = A x + B f of the structure at ``speed`` (rad/s), x = (q, q'),
    f the tip force (y, z): A (2n x 2n), B (2n x 2), and the stiffness and tip-shape
    matrices K (n x n) and psi (n x 2) of eq. (29)."""
    mass, damp, stiff, psi = structure.real_system(speed)
    n = mass.shape[0]
    minv = np.linalg.inv(mass)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ stiff, -minv @ damp]])
    bmat = np.vstack([np.zeros((n, 2)), minv @ psi])
    return a, bmat, stiff, psi


def discretise(structure, cutting: CuttingConfig, speed: float, steps: int) -> Discretisation:
    """Exact step matrices of the structure at ``speed`` (rad/s) for ``steps`` per tooth period."""
    a, bmat, _, psi = state_space(structure, speed)
    n = psi.shape[0]
    period = 2 * np.pi / (cutting.teeth * speed)
    dt = period / steps
    ns = 2 * n
    lam, vec = np.linalg.eig(a)
    ctip = np.hstack([psi.T, np.zeros((2, n))])
    free_rate = float(np.max(lam.real))
    e, g0, g1 = None, None, None
    if np.linalg.cond(vec) < 1e8:
        # diagonal form: E = V e^(L dt) V^-1, G0 = V (e^(L dt) - 1)/L V^-1 B,
        # G1 = V (e^(L dt) - 1 - L dt)/(L^2 dt) V^-1 B  (first-order hold)
        x = lam * dt
        ex = np.exp(x)
        small = np.abs(x) < 1e-4
        xs = np.where(small, 1.0, x)
        phi1 = np.where(small, 1 + x / 2 + x * x / 6, np.expm1(xs) / xs)
        phi2 = np.where(small, 0.5 + x / 6 + x * x / 24, (np.expm1(xs) - xs) / (xs * xs))
        vinv_b = np.linalg.solve(vec, bmat.astype(complex))
        e = ((vec * ex) @ np.linalg.inv(vec)).real
        g0 = ((vec * (phi1 * dt)) @ vinv_b).real
        g1 = ((vec * (phi2 * dt)) @ vinv_b).real
    else:   # defective or nearly so: the augmented matrix exponential
        big = np.zeros((ns + 4, ns + 4))
        big[:ns, :ns] = a * dt
        big[:ns, ns:ns + 2] = bmat * dt
        big[ns:ns + 2, ns + 2:] = np.eye(2)
        exm = scipy.linalg.expm(big)
        e, g0, g1 = exm[:ns, :ns], exm[:ns, ns:ns + 2], exm[:ns, ns + 2:]
    return Discretisation(speed=float(speed), steps=int(steps), dt=dt, e=e,
                          g0=g0, g1=g1, ctip=ctip,
                          a_nodes=cell_averaged_directional_matrix(speed, steps, cutting),
                          free_rate=free_rate)


def monodromy(discs: list[Discretisation], cutting: CuttingConfig, depths: np.ndarray) -> np.ndarray:
    """Monodromy matrices Phi(b), shape (len(discs), len(depths), D, D), D = n_s + 2 m.

    All discretisations must share the step count m.
    """
    m = discs[0].steps
    assert all(d.steps == m for d in discs)
    if m < 2:
        raise ValueError("semi-discretisation needs at least 2 steps per period")
    depths = np.asarray(depths, dtype=float)
    nsp = len(discs)
    depths = np.broadcast_to(depths, (nsp, depths.shape[-1])) if depths.ndim <= 1 else depths
    nd = depths.shape[1]
    ns = discs[0].e.shape[0]
    dim = ns + 2 * m
    e = np.stack([d.e for d in discs])                          # (S,ns,ns)
    g0 = np.stack([d.g0 for d in discs])                        # (S,ns,2)
    g1 = np.stack([d.g1 for d in discs])
    ct = discs[0].ctip                                          # (2, ns), same for all speeds
    anodes = discs[0].a_nodes                                   # (m+1,2,2), speed-independent
    beta = 0.5 * cutting.Kt * depths                            # (S,P)
    bq = beta[:, None, :, None]                                 # (S,1,P,1)
    # layout (S, rows, P, D): the matrix products run over all depths at once
    x = np.zeros((nsp, ns, nd, dim))
    x[:, np.arange(ns), :, np.arange(ns)] = 1.0
    pd_ = nd * dim

    def delayed(j):
        """beta-free columns of the initial history entry d_j = tip_{-j} (a selector)."""
        sel = np.zeros((2, dim))
        sel[0, ns + 2 * (j - 1)] = 1.0
        sel[1, ns + 2 * (j - 1) + 1] = 1.0
        return sel[None, :, None, :]

    g01 = g0 - g1
    tips = []
    xs = x.reshape(nsp, ns, pd_)
    rhs = np.empty_like(xs)
    tmp = np.empty_like(xs)
    for k in range(m):
        tip = (ct @ xs).reshape(nsp, 2, nd, dim)                # tip_k
        tips.append(tip)
        # delayed tip of step k is tip_{k-m} = d_{m-k} of the initial history
        du = (anodes[k] @ (tip - delayed(m - k)).reshape(nsp, 2, pd_)).reshape(nsp, 2, nd, dim) * bq
        np.matmul(e, xs, out=rhs)
        rhs += np.matmul(g01, du.reshape(nsp, 2, pd_), out=tmp)
        # the step's end: u_{k+1} = beta A_{k+1} (tip_{k+1} - tip_{k+1-m}), taken implicitly:
        # (I - U C) x+ = rhs - U tip_{k+1-m},  U = beta G1 A_{k+1}
        ga = g1 @ anodes[k + 1]                                  # (S,ns,2)
        back = (tips[0] if k == m - 1 else delayed(m - 1 - k)) * bq
        back = np.broadcast_to(back, (nsp, 2, nd, dim)).reshape(nsp, 2, pd_)
        rhs -= np.matmul(ga, back, out=tmp)
        cga = ct @ ga                                           # (S,2,2)
        cu = beta[:, :, None, None] * cga[:, None]              # (S,P,2,2)
        crhs = (ct @ rhs).reshape(nsp, 2, nd, dim)
        # (I - C U)^-1 in closed form (2 x 2)
        a11, a12 = 1.0 - cu[..., 0, 0], -cu[..., 0, 1]          # (S,P)
        a21, a22 = -cu[..., 1, 0], 1.0 - cu[..., 1, 1]
        det = a11 * a22 - a12 * a21
        sol = np.empty_like(crhs)
        sol[:, 0] = ((a22 / det)[..., None] * crhs[:, 0] - (a12 / det)[..., None] * crhs[:, 1])
        sol[:, 1] = ((a11 / det)[..., None] * crhs[:, 1] - (a21 / det)[..., None] * crhs[:, 0])
        sol *= bq
        rhs += np.matmul(ga, sol.reshape(nsp, 2, pd_), out=tmp)
        xs, rhs = rhs, xs
    x = xs.reshape(nsp, ns, nd, dim)
    # new history d_j = tip_{m-j}, j = 1..m
    hist = np.stack(tips[::-1], axis=1).reshape(nsp, 2 * m, nd, dim)
    phi = np.concatenate([x, hist], axis=1).transpose(0, 2, 1, 3)
    return phi


def spectral_radius(discs: list[Discretisation], cutting: CuttingConfig, depths) -> np.ndarray:
    """Largest |Floquet multiplier| per (speed, depth), (len(discs), P).

    ``depths`` (m): (P,) for every speed, or (len(discs), P) per speed."""
    phi = monodromy(discs, cutting, depths)
    return np.max(np.abs(np.linalg.eigvals(phi)), axis=-1)


def dominant_chatter_frequencies(discs: list[Discretisation], cutting: CuttingConfig,
                        depths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(chatter frequencies rad/s, |multiplier|) of the dominant Floquet mode, one
    depth (m) per discretisation (all with the same m).

    The dominant multiplier mu = exp(s T) fixes the frequency only modulo the
    tooth-passing frequency; the harmonic is the strongest DFT component of
    the eigenvector's tip samples over the period with exp(s t) removed.
    """
    m = discs[0].steps
    ns = discs[0].e.shape[0]
    phi = monodromy(discs, cutting, np.asarray(depths, dtype=float)[:, None])[:, 0]
    mu, vec = np.linalg.eig(phi)
    i = np.argmax(np.abs(mu), axis=-1)
    rows = np.arange(len(discs))
    mu_i = mu[rows, i]
    period = np.array([m * d.dt for d in discs])
    s = np.log(mu_i + 0j) / period
    tips = vec[rows, ns:, i].reshape(len(discs), m, 2)[:, ::-1]     # one period, in time order
    t = discs[0].dt * np.arange(m) / discs[0].dt                    # step index
    q = tips * np.exp(-s[:, None] * (t[None, :] * (period / m)[:, None]))[..., None]
    spec = np.sum(np.abs(np.fft.fft(q, axis=1)) ** 2, axis=2)
    k = np.fft.fftfreq(m, d=1.0 / m)[np.argmax(spec, axis=1)]
    omega = np.abs(s.imag + 2 * np.pi * k / period)
    return omega, np.abs(mu_i)


def chatter_frequency(disc: Discretisation, cutting: CuttingConfig, depth: float) -> tuple[float, float]:
    """(chatter frequency rad/s, |multiplier|) of the dominant Floquet mode at one depth (m)."""
    w, r = dominant_chatter_frequencies([disc], cutting, np.array([float(depth)]))
    return float(w[0]), float(r[0])


@dataclass
class SdBoundaries:
    """Unstable intervals per speed from the Floquet multipliers, and boundary points."""

    intervals: list           # per speed, (k, 2) arrays of m
    speed_index: np.ndarray   # boundary points: grid index
    depth: np.ndarray         # m
    chatter_frequency: np.ndarray   # rad/s
    kind: np.ndarray          # 'lobe' (unstable above) or 'high_speed' (unstable below)
    steps: np.ndarray         # m per speed


def stability_intervals(structure, cutting: CuttingConfig, speeds: np.ndarray, depth_max: float,
                        *, steps_in_cut: int = 8, depth_points: int = 16, refine: int = 14,
                        chatter_frequencies: np.ndarray | None = None,
                        seed_depths: list | None = None,
                        chunk: int = 16, progress=None) -> SdBoundaries:
    """Unstable depth intervals in [0, depth_max] at each speed (rad/s).

    Per speed: the spectral radius on a geometric depth grid from 1e-4
    depth_max to depth_max (``depth_points``) and at b = 0 (the free
    structure), every change of stability refined by Illinois regula falsi on
    log |mu|_max (in log b; in b on the first cell).  Intervals narrower than a
    grid cell (a factor (1e4)^(1/(depth_points - 1)) in depth) can be missed,
    unless ``seed_depths`` (per speed, m) puts points next to them: the map
    seeds every zero-order stability edge b_z with b_z (1 -+ 3 %) and the
    geometric middle of each band between edges, so every pocket and island
    the zero-order method sees is sampled inside and bracketed; flip islands,
    which it cannot see, rely on the grid.

    The step resolves the cut (``steps_in_cut``) and the chatter frequencies
    (rad/s, per speed) given in ``chatter_frequencies`` -- the map passes those
    of the zero-order boundaries that are stability edges at that speed, since
    a mode whose lobes lie inside an already unstable region cannot change the
    map -- or, if None, every resonance that :func:`relevant_frequency` finds.
    """
    speeds = np.asarray(speeds, dtype=float)
    if chatter_frequencies is None:
        rel = relevant_frequency(structure, cutting, speeds, depth_max)
    else:
        rel = np.asarray(chatter_frequencies, dtype=float)
    steps = steps_for(cutting, speeds, steps_in_cut, rel)
    grid = depth_max * np.geomspace(1e-4, 1.0, depth_points)
    rows_d = [grid]
    if seed_depths is not None:
        rows_d = []
        for sd_ in seed_depths:
            sd_ = np.sort(np.asarray(sd_, dtype=float).ravel())
            mids = np.sqrt(sd_[1:] * sd_[:-1])           # inside every band between seeds
            extra = np.concatenate([sd_ * 0.97, sd_ * 1.03, mids])
            extra = extra[(extra > 0) & (extra < depth_max)]
            rows_d.append(np.unique(np.concatenate([grid, extra])))
    width = max(r.size for r in rows_d)
    depth_rows = np.full((speeds.size, width), depth_max)
    sizes = np.zeros(speeds.size, dtype=int)
    for i in range(speeds.size):
        r = rows_d[i if len(rows_d) > 1 else 0]
        depth_rows[i, :r.size] = r
        sizes[i] = r.size
    npts = width
    logrho = np.zeros((speeds.size, npts + 1))
    discs: list[Discretisation | None] = [None] * speeds.size
    done = 0
    total_work = float(np.sum((steps * 2 + 24.0) ** 3)) or 1.0
    work = 0.0
    for m, size in sorted(set(zip(steps.tolist(), sizes.tolist()))):
        idx = np.nonzero((steps == m) & (sizes == size))[0]
        for start in range(0, idx.size, chunk):
            sel = idx[start:start + chunk]
            ds = [discretise(structure, cutting, float(speeds[i]), int(m)) for i in sel]
            for i, d in zip(sel, ds):
                discs[i] = d
            rho = spectral_radius(ds, cutting, depth_rows[sel, :size])
            period = 2 * np.pi / (cutting.teeth * speeds[sel])
            logrho[sel, 0] = np.array([d.free_rate for d in ds]) * period
            logrho[sel, 1:size + 1] = np.log(rho)
            logrho[sel, size + 1:] = logrho[sel, size:size + 1]
            done += sel.size
            work += sel.size * (2.0 * m + 24.0) ** 3
            if progress is not None:
                progress(0.85 * work / total_work, f"semi-discretisation: {done}/{speeds.size} speeds")
    status = logrho > 0.0
    # brackets of every stability change
    rows, cols = np.nonzero(status[:, 1:] != status[:, :-1])
    depths_all = np.concatenate([np.zeros((speeds.size, 1)), depth_rows], axis=1)
    lo, hi = depths_all[rows, cols], depths_all[rows, cols + 1]
    flo, fhi = logrho[rows, cols], logrho[rows, cols + 1]
    first = cols == 0
    xlo = np.where(first, lo, np.log(np.maximum(lo, 1e-300)))
    xhi = np.where(first, hi, np.log(hi))
    side = np.zeros(rows.size, dtype=int)
    x = 0.5 * (xlo + xhi)
    # Illinois regula falsi until the bracket is below REFINE_TOL (relative depth)
    active = np.ones(rows.size, dtype=bool)
    for it in range(refine if rows.size else 0):
        width = np.abs(xhi - xlo) / np.where(first, np.maximum(np.abs(xhi), 1e-300), 1.0)
        active &= width > REFINE_TOL
        if not np.any(active):
            break
        xa = xhi - fhi * (xhi - xlo) / (fhi - flo)
        x = np.where(active, xa, x)
        b = np.where(first, x, np.exp(x))
        f = np.zeros(rows.size)
        act = np.nonzero(active)[0]
        for m in np.unique(steps[rows[act]]):
            k = act[steps[rows[act]] == m]
            for start in range(0, k.size, 16 * chunk):      # one depth each: wide batches
                kk = k[start:start + 16 * chunk]
                f[kk] = np.log(spectral_radius([discs[r] for r in rows[kk]], cutting,
                                               b[kk][:, None])[:, 0])
        left = np.sign(f) == np.sign(flo)
        upd_l, upd_r = active & left, active & ~left
        fhi = np.where(upd_l & (side == -1), 0.5 * fhi, fhi)
        flo = np.where(upd_r & (side == 1), 0.5 * flo, flo)
        xlo = np.where(upd_l, x, xlo); flo = np.where(upd_l, f, flo)
        xhi = np.where(upd_r, x, xhi); fhi = np.where(upd_r, f, fhi)
        side = np.where(upd_l, -1, np.where(upd_r, 1, side))
        if progress is not None:
            progress(0.85 + 0.1 * (it + 1) / refine,
                     f"semi-discretisation: refining {int(active.sum())}/{rows.size} boundaries")
    # the final estimate: the secant through the last bracket
    x = np.where(fhi != flo, xhi - fhi * (xhi - xlo) / np.where(fhi != flo, fhi - flo, 1.0), x)
    bnd = np.where(first, x, np.exp(x)) if rows.size else np.zeros(0)
    # intervals from the status sequence and the refined boundaries
    intervals = []
    for i in range(speeds.size):
        k = np.nonzero(rows == i)[0]
        k = k[np.argsort(cols[k])]
        ivs, start_b = [], (0.0 if status[i, 0] else None)
        for kk in k:
            if not status[i, cols[kk]] and status[i, cols[kk] + 1]:
                start_b = float(bnd[kk])
            elif start_b is not None:
                ivs.append((start_b, float(bnd[kk])))
                start_b = None
        if start_b is not None:
            ivs.append((start_b, float(depth_max)))
        intervals.append(np.array(ivs, dtype=float).reshape(-1, 2))
    kinds = np.where(status[rows, cols], "high_speed", "lobe") if rows.size else np.zeros(0, dtype=str)
    freqs = np.zeros(rows.size)
    for m in np.unique(steps[rows]) if rows.size else []:
        k = np.nonzero(steps[rows] == m)[0]
        for start in range(0, k.size, 8 * chunk):
            kk = k[start:start + 8 * chunk]
            freqs[kk] = dominant_chatter_frequencies([discs[r] for r in rows[kk]], cutting, bnd[kk])[0]
    if progress is not None:
        progress(1.0, f"semi-discretisation: {speeds.size} speeds, {rows.size} boundaries")
    return SdBoundaries(intervals=intervals, speed_index=rows, depth=bnd, chatter_frequency=freqs,
                        kind=kinds, steps=steps)


def floquet_multipliers(structure, cutting: CuttingConfig, speed: float, depth: float,
                        steps: int) -> np.ndarray:
    """All Floquet multipliers at one (speed rad/s, depth m), sorted by modulus (descending)."""
    disc = discretise(structure, cutting, speed, steps)
    mu = np.linalg.eigvals(monodromy([disc], cutting, np.array([depth]))[0, 0])
    return mu[np.argsort(-np.abs(mu))]
