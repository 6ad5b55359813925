"""Stability lobes: the Altintas-Budak zero-order method extended to a
speed-dependent structure (section 2.4, eqs. 36-50), and the stability map
(by this method or, ``map.method: sd``, by semi-discretisation).

At a fixed spindle speed Omega (tooth period T = 2 pi / (S Omega), model-notes 1)
the structure is fixed, and eq. (40) with the rank-one tip reduction reads

    h(omega, b) = det(I - b g(omega) alpha Phi(omega, Omega)) = 0,
    g = S K_t (1 - exp(-i omega T)) / (4 pi),

i.e. b = 4 pi / (S K_t mu (1 - exp(-i omega T))) for each eigenvalue mu of the
2 x 2 matrix alpha Phi (the paper's Lambda = -1/mu, eqs. 40-44).  A boundary
point is a chatter frequency where b is real and positive (eqs. 46-47); this
"direct root-find at fixed Omega" covers every lobe j at once and is checked
against the paper's iteration (:func:`paper_iteration_point`) in the tests.

Region membership is not assumed from the curve: at every boundary point the
direction in which the characteristic root crosses the imaginary axis,
sign Re(ds/db) = sign Im(h_b / h_omega), is computed, and the number of
unstable roots at depth b is the number of unstable free-bar modes (from the
eigen-analysis) plus the signed crossings below b.  Above the system threshold
the free bar is unstable at b = 0, and the first (stabilising) crossing is the
lower edge of the paper's new high-speed region (model-notes 7).
:func:`count_unstable_roots` is an independent argument-principle count used
to verify the map.

Units: rad/s for Omega and omega, m for depths, N/m^2 for K_t.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from chatter_monitor import __version__
from chatter_monitor.model.config import CuttingConfig, ModelConfig, require_damped
from chatter_monitor.stability.cutting import alpha_for
from chatter_monitor.stability.receptance import Structure, build_structure
from chatter_monitor.stability.method_choice import choose_method
from chatter_monitor.stability import work_budget
from chatter_monitor.stability.stability_map import LobeCurve, StabilityMap

SOLVER_VERSION = f"chatter_monitor {__version__} / direct-zero-order 2 (spin with teeth) / semi-discretisation 1"

Progress = Callable[[float, str], None]


@dataclass
class Boundaries:
    """Boundary points of eq. (50): one row per (speed, chatter frequency) root."""

    speed_index: np.ndarray      # index into the speed grid
    depth: np.ndarray            # b_lim, m
    chatter_frequency: np.ndarray  # omega_c, rad/s
    direction: np.ndarray        # +1: a root pair enters the RHP as depth increases; -1: leaves


# ---------------------------------------------------------------------------
# The 2 x 2 characteristic quantities
# ---------------------------------------------------------------------------

def _trace_det(alpha: np.ndarray, r) -> tuple[np.ndarray, np.ndarray]:
    """tr(alpha Phi) and det(alpha Phi)."""
    tr = alpha[0, 0] * r.yy + alpha[0, 1] * r.zy + alpha[1, 0] * r.yz + alpha[1, 1] * r.zz
    det = np.linalg.det(alpha) * (r.yy * r.zz - r.yz * r.zy)
    return tr, det


def regenerative_gain(omega, period, cutting: CuttingConfig):
    """g(omega) = S K_t (1 - exp(-i omega T)) / (4 pi), so that Lambda = -b g (eq. 41)."""
    return cutting.teeth * cutting.Kt * (1.0 - np.exp(-1j * omega * period)) / (4.0 * np.pi)


def characteristic(tr, det, g, b):
    """h = det(I - b g alpha Phi) = 1 - b g tr + (b g)^2 det (eq. 40 on the tip)."""
    bg = b * g
    return 1.0 - bg * tr + bg * bg * det


def _depths(tr, det, omega, period, cutting: CuttingConfig, sq=None):
    """Both branches of b (eq. 44 rearranged); ``sq`` overrides the square root."""
    if sq is None:
        sq = np.sqrt(tr * tr - 4.0 * det)
    g = regenerative_gain(omega, period, cutting)
    with np.errstate(divide="ignore", invalid="ignore"):
        b1 = 1.0 / (0.5 * (tr + sq) * g)
        b2 = 1.0 / (0.5 * (tr - sq) * g)
    return b1, b2, sq


def _continuous_sqrt(sq: np.ndarray) -> np.ndarray:
    """Flip signs along the last axis so the square-root branch is continuous."""
    flip = np.ones(sq.shape, dtype=float)
    same = np.abs(sq[..., 1:] - sq[..., :-1]) <= np.abs(sq[..., 1:] + sq[..., :-1])
    flip[..., 1:] = np.where(same, 1.0, -1.0)
    return sq * np.cumprod(flip, axis=-1)


def _frequency_grid(structure: Structure, speeds: np.ndarray, base_points: int = 500,
                    cluster_points: int = 121) -> np.ndarray:
    """Chatter-frequency grid per speed (rows sorted): a log grid plus points
    clustered around every lightly damped pole, spaced by its decay rate."""
    freq, decay = structure.resonances(speeds)
    freq = np.asarray(freq, dtype=float)
    decay = np.maximum(np.asarray(decay, dtype=float), 1e-5 * freq + 1e-6)
    lo = 0.2 * float(freq.min())
    hi = 3.0 * float(freq.max())
    base = np.geomspace(lo, hi, base_points)
    u = np.sinh(np.linspace(-np.arcsinh(200.0), np.arcsinh(200.0), cluster_points))
    clustered = freq[..., None] + decay[..., None] * u
    clustered = clustered.reshape(freq.shape[0], -1)
    clustered = np.clip(clustered, lo, hi)
    grid = np.concatenate([np.broadcast_to(base, (freq.shape[0], base.size)), clustered], axis=1)
    return np.sort(grid, axis=1)


# ---------------------------------------------------------------------------
# Boundary search
# ---------------------------------------------------------------------------

def find_boundaries(structure: Structure, cutting: CuttingConfig, speeds: np.ndarray,
                    depth_max: float, *, chunk: int = 100,
                    progress: Progress | None = None) -> Boundaries:
    """All boundary depths in (0, depth_max] at each speed, with crossing directions."""
    speeds = np.asarray(speeds, dtype=float)
    alpha = alpha_for(cutting)
    out = {k: [] for k in ("i", "b", "w", "d")}
    for start in range(0, speeds.size, chunk):
        idx = np.arange(start, min(start + chunk, speeds.size))
        sp = speeds[idx]
        period = (2 * np.pi / (cutting.teeth * sp))[:, None]
        omega = _frequency_grid(structure, sp)
        r = structure.receptance(omega, sp)
        tr, det = _trace_det(alpha, r)
        sq = _continuous_sqrt(np.sqrt(tr * tr - 4.0 * det))
        branches = _depths(tr, det, omega, period, cutting, sq=sq)[:2]
        for b in branches:
            im, re = b.imag, b.real
            ok = np.isfinite(b[:, :-1]) & np.isfinite(b[:, 1:])
            cross = ok & (np.sign(im[:, :-1]) != np.sign(im[:, 1:])) & (re[:, :-1] > 0) & (re[:, 1:] > 0)
            rows, cols = np.nonzero(cross)
            if rows.size == 0:
                continue
            w, bb, good = _refine(structure, cutting, alpha, sp, rows,
                                  omega[rows, cols], omega[rows, cols + 1],
                                  b[rows, cols], b[rows, cols + 1])
            keep = good & (bb > 0) & (bb <= depth_max)
            if not np.any(keep):
                continue
            rows, w, bb = rows[keep], w[keep], bb[keep]
            d = _crossing_direction(structure, cutting, alpha, sp, rows, w, bb)
            out["i"].append(idx[rows]); out["b"].append(bb); out["w"].append(w); out["d"].append(d)
        if progress is not None:
            progress(min(1.0, (start + idx.size) / speeds.size),
                     f"stability boundaries: {start + idx.size}/{speeds.size} speeds")
    cat = lambda k, t: np.concatenate(out[k]).astype(t) if out[k] else np.zeros(0, t)  # noqa: E731
    return Boundaries(speed_index=cat("i", int), depth=cat("b", float),
                      chatter_frequency=cat("w", float), direction=cat("d", int))


def _eval_b(structure, cutting, alpha, speeds, rows, omega):
    r = structure.receptance(omega, speeds, speed_index=rows)
    tr, det = _trace_det(alpha, r)
    period = 2 * np.pi / (cutting.teeth * speeds[rows])
    b1, b2, _ = _depths(tr, det, omega, period, cutting)
    return b1, b2


def _refine(structure, cutting, alpha, speeds, rows, wa, wb, ba, bb, iterations: int = 14):
    """Illinois regula falsi on Im b = 0, following the branch nearest the bracket."""
    fa, fb = ba.imag.copy(), bb.imag.copy()
    wa, wb = wa.copy(), wb.copy()
    ref = 0.5 * (ba + bb)
    w = wb - fb * (wb - wa) / (fb - fa)
    b = ref
    side = np.zeros(w.shape, dtype=int)
    for _ in range(iterations):
        w = wb - fb * (wb - wa) / (fb - fa)
        b1, b2 = _eval_b(structure, cutting, alpha, speeds, rows, w)
        b = np.where(np.abs(b1 - ref) <= np.abs(b2 - ref), b1, b2)
        ref = b
        f = b.imag
        left = np.sign(f) == np.sign(fa)
        # Illinois: halve the retained end's value when the same side is kept twice
        fb = np.where(left & (side == -1), 0.5 * fb, fb)
        fa = np.where(~left & (side == 1), 0.5 * fa, fa)
        wa = np.where(left, w, wa); fa = np.where(left, f, fa)
        wb = np.where(~left, w, wb); fb = np.where(~left, f, fb)
        side = np.where(left, -1, 1)
    good = np.isfinite(b) & (np.abs(b.imag) <= 1e-6 * np.abs(b) + 1e-15)
    return w, b.real, good


def _crossing_direction(structure, cutting, alpha, speeds, rows, w, b):
    """sign Re(ds/db) at boundary points, = sign Im(h_b / h_omega)."""
    period = 2 * np.pi / (cutting.teeth * speeds[rows])

    def parts(om):
        tr, det = _trace_det(alpha, structure.receptance(om, speeds, speed_index=rows))
        return tr, det, regenerative_gain(om, period, cutting)

    tr, det, g = parts(w)
    h_b = -g * tr + 2 * b * g * g * det
    dw = 1e-7 * w
    h_w = (characteristic(*parts(w + dw), b) - characteristic(*parts(w - dw), b)) / (2 * dw)
    return np.where(np.imag(h_b / h_w) > 0, 1, -1)


# ---------------------------------------------------------------------------
# From boundaries to unstable intervals
# ---------------------------------------------------------------------------

def unstable_intervals(bounds: Boundaries, free_unstable: np.ndarray, depth_max: float):
    """Unstable depth intervals per speed from signed crossings; and a count of
    speeds where the root count went negative (a missed crossing)."""
    n = free_unstable.size
    order = np.lexsort((bounds.depth, bounds.speed_index))
    si, dep, dirs = bounds.speed_index[order], bounds.depth[order], bounds.direction[order]
    splits = np.searchsorted(si, np.arange(n + 1))
    intervals, inconsistent = [], 0
    for i in range(n):
        count = int(free_unstable[i])
        start = 0.0 if count > 0 else None
        ivs = []
        bad = False
        for k in range(splits[i], splits[i + 1]):
            prev = count
            count += int(dirs[k])
            if count < 0:
                bad, count = True, 0
            if prev <= 0 < count:
                start = float(dep[k])
            elif prev > 0 >= count and start is not None:
                ivs.append((start, float(dep[k])))
                start = None
        if count > 0 and start is not None:
            ivs.append((start, float(depth_max)))
        inconsistent += bad
        intervals.append(np.array(ivs, dtype=float).reshape(-1, 2))
    return intervals, inconsistent


def _lobe_curves(bounds: Boundaries, speeds, intervals, cutting: CuttingConfig, structure) -> list[LobeCurve]:
    if bounds.depth.size == 0:
        return []
    sp = speeds[bounds.speed_index]
    j = np.floor(bounds.chatter_frequency / (cutting.teeth * sp)).astype(int)
    freq, _ = structure.resonances(speeds)
    f_rows = np.asarray(freq)[bounds.speed_index]
    mode = np.argmin(np.abs(f_rows - bounds.chatter_frequency[:, None]), axis=1)
    high = np.zeros(bounds.depth.size, dtype=bool)
    for k, (i, b) in enumerate(zip(bounds.speed_index, bounds.depth)):
        iv = intervals[i]
        high[k] = bool(np.any((iv[:, 0] == 0.0) & np.isclose(iv[:, 1], b)))
    curves = []
    for key in sorted(set(zip(high.tolist(), j.tolist(), mode.tolist(), bounds.direction.tolist()))):
        h, jj, mm, dd = key
        sel = (high == h) & (j == jj) & (mode == mm) & (bounds.direction == dd)
        o = np.argsort(bounds.chatter_frequency[sel])
        curves.append(LobeCurve(kind="high_speed" if h else "lobe", index=int(jj),
                                speeds_rad_s=sp[sel][o], depths_m=bounds.depth[sel][o],
                                chatter_frequencies_rad_s=bounds.chatter_frequency[sel][o]))
    return curves


def compute_map(cfg: ModelConfig, progress: Progress | None = None,
                verify_every: int = 50) -> StabilityMap:
    """The stability map of a configuration over its ``map:`` grid.

    ``map.method`` (issue 8, :mod:`~chatter_monitor.stability.method_choice`):
    ``zoa`` -- the zero-order boundaries of this module; ``sd`` -- the
    intervals from the Floquet multipliers of
    :mod:`~chatter_monitor.stability.semidiscretization` (the zero-order pass
    still runs first: its edge chatter frequencies set the step and its edges
    seed the depth scan); ``auto`` -- zoa where the harmonic content of A(t)
    shows it agrees, else sd.  The map records the method and its resolution.

    Every ``verify_every``-th speed (0: none) each stable band and unstable
    interval of a zoa map is re-checked with :func:`count_unstable_roots`; the
    result is recorded in the map's notes (a disagreement is a warning there).
    An undamped bar (both damping switches off) is refused up front
    (:func:`~chatter_monitor.model.config.require_damped`).
    """
    require_damped(cfg)
    t0 = time.perf_counter()
    structure = build_structure(cfg)
    grid = cfg.map
    method, reason = choose_method(cfg)
    work_budget.check(cfg, "zoa" if method == "check" else method, verify_every)   # refuse up front what would run for hours
    speeds = np.linspace(grid.speed_min_rad_s, grid.speed_max_rad_s, grid.speed_points)
    zoa_progress = progress if method == "zoa" or progress is None else \
        (lambda f, text: progress(0.15 * f, "zero-order pass (step choice): " + text))
    bounds = find_boundaries(structure, cfg.cutting, speeds, grid.depth_max_m, progress=zoa_progress)
    free = structure.unstable_free_modes(speeds)
    intervals, inconsistent = unstable_intervals(bounds, free, grid.depth_max_m)
    resolution = {"zero_order_frequency_grid": "500 log points + 121 per pole"}
    if method == "check":      # auto: keep the zero-order map only where it is shown to agree
        from chatter_monitor.stability.method_choice import CHECK_TOLERANCE, zoa_agrees
        if progress is not None:
            progress(0.9, "auto: checking the zero-order map against semi-discretisation")
        ok, worst, at, n_checked = zoa_agrees(structure, cfg, speeds, bounds, intervals)
        verdict = "agrees" if ok else "does NOT agree"
        reason += (f"; zero-order {verdict} with semi-discretisation within "
                   f"{100 * CHECK_TOLERANCE:g} % at {n_checked} speeds (worst zoa/sd "
                   f"{worst:.4f} at {at:.1f} rad/s)")
        method = "zoa" if ok else "sd"
        resolution["auto_check"] = {"speeds": n_checked, "worst_zoa_over_sd": worst,
                                    "at_rad_s": at, "tolerance": CHECK_TOLERANCE}
        if not ok:
            reason += ": semi-discretisation map"
    if method == "sd":
        from chatter_monitor.stability.semidiscretization import stability_intervals
        sd_progress = None if progress is None else (lambda f, text: progress(0.15 + 0.85 * f, text))
        sdb = stability_intervals(structure, cfg.cutting, speeds, grid.depth_max_m,
                                  steps_in_cut=grid.steps_in_cut, depth_points=grid.depth_points,
                                  chatter_frequencies=edge_chatter_frequencies(
                                      structure, bounds, intervals, speeds),
                                  seed_depths=[iv[(iv > 0) & (iv < grid.depth_max_m)] for iv in intervals],
                                  progress=sd_progress)
        intervals, inconsistent = sdb.intervals, 0
        resolution = {k: v for k, v in resolution.items() if k == "auto_check"} | {
                      "steps_in_cut": grid.steps_in_cut, "depth_points": grid.depth_points,
                      "depth_grid_min_m": 1e-4 * grid.depth_max_m,
                      "steps_per_tooth_period_min": int(sdb.steps.min()),
                      "steps_per_tooth_period_max": int(sdb.steps.max())}

    critical_speed, mode_thr, system_thr = None, [], None
    if cfg.structure_kind == "bar":
        thr = structure.model.run_thresholds()
        critical_speed, mode_thr, system_thr = thr.critical_speed, thr.mode_thresholds, thr.system_threshold

    onset = None
    for i, iv in enumerate(intervals):
        if iv.size and iv[0, 0] == 0.0:
            onset = float(speeds[i])
            break
    below = speeds < (system_thr if system_thr is not None else np.inf)
    firsts = [iv[iv[:, 0] > 0, 0].min() for iv, ok in zip(intervals, below)
              if ok and iv.size and np.any(iv[:, 0] > 0)]
    critical_depth = float(min(firsts)) if firsts else None
    notes = [reason]
    if method == "sd":
        notes.append(f"semi-discretisation: {resolution['steps_per_tooth_period_min']}-"
                     f"{resolution['steps_per_tooth_period_max']} steps per tooth period, "
                     f"{grid.depth_points} depths per speed from {1e-4 * grid.depth_max_m:.3g} m")
    if verify_every and method == "zoa":
        checked, disagree = verify_intervals(structure, cfg.cutting, speeds, intervals,
                                             grid.depth_max_m, range(0, speeds.size, verify_every))
        notes.append(f"argument-principle check: {checked - len(disagree)}/{checked} bands agree")
        for speed, depth in disagree[:5]:
            notes.append(f"WARNING: root count disagrees with the map at {speed:.1f} rad/s, "
                         f"depth {depth:.4g} m")
    if inconsistent:
        notes.append(f"{inconsistent} speeds had a negative root count (a boundary crossing "
                     f"was missed); their intervals may be incomplete")
    notes.append(f"computed in {time.perf_counter() - t0:.2f} s")
    return StabilityMap(
        speeds=speeds, depth_max=grid.depth_max_m, intervals=intervals,
        critical_speed=critical_speed, mode_thresholds=list(mode_thr),
        system_threshold=system_thr, high_speed_region_onset=onset,
        critical_depth=critical_depth,
        lobes=(_lobe_curves(bounds, speeds, intervals, cfg.cutting, structure) if method == "zoa"
               else _sd_lobe_curves(sdb, speeds, cfg.cutting, structure)),
        config=cfg.to_dict(), config_hash=cfg.hash(), solver_version=SOLVER_VERSION, notes=notes,
        method=method, resolution=resolution)


def edge_chatter_frequencies(structure, bounds: Boundaries, intervals, speeds) -> np.ndarray:
    """Per speed, the highest zero-order chatter frequency (rad/s) among the boundary
    points that are stability edges (interval ends); the lowest resonance where none."""
    freq, _ = structure.resonances(speeds)
    out = np.asarray(freq, dtype=float).min(axis=1).copy()
    for k, (i, b, w) in enumerate(zip(bounds.speed_index, bounds.depth, bounds.chatter_frequency)):
        iv = intervals[i]
        if iv.size and np.any(np.isclose(iv, b, rtol=1e-9, atol=0.0)):
            out[i] = max(out[i], w)
    return out


def _sd_lobe_curves(sdb, speeds, cutting: CuttingConfig, structure) -> list[LobeCurve]:
    """Boundary curves of a semi-discretisation map, grouped by kind, lobe number
    j = floor(omega_c / (S Omega)) and nearest mode; one point per speed."""
    if sdb.depth.size == 0:
        return []
    sp = speeds[sdb.speed_index]
    j = np.floor(sdb.chatter_frequency / (cutting.teeth * sp)).astype(int)
    freq, _ = structure.resonances(speeds)
    mode = np.argmin(np.abs(np.asarray(freq)[sdb.speed_index] - sdb.chatter_frequency[:, None]), axis=1)
    curves = []
    for key in sorted(set(zip(sdb.kind.tolist(), j.tolist(), mode.tolist()))):
        kind, jj, mm = key
        sel = np.nonzero((sdb.kind == kind) & (j == jj) & (mode == mm))[0]
        sel = sel[np.lexsort((sdb.depth[sel], sp[sel]))]
        first = np.concatenate([[True], np.diff(sp[sel]) > 0])
        sel = sel[first]
        curves.append(LobeCurve(kind=kind, index=int(jj), speeds_rad_s=sp[sel], depths_m=sdb.depth[sel],
                                chatter_frequencies_rad_s=sdb.chatter_frequency[sel]))
    return curves


# ---------------------------------------------------------------------------
# Independent checks
# ---------------------------------------------------------------------------

def verify_intervals(structure, cutting, speeds, intervals, depth_max, indices):
    """Check the middle of every band at the given speed indices by root count.

    Returns (number of bands checked, list of (speed, depth) that disagree).
    """
    checked, disagree = 0, []
    for i in indices:
        iv = intervals[i]
        edges = np.unique(np.concatenate([[0.0], iv.ravel(), [depth_max]]))
        for lo, hi in zip(edges[:-1], edges[1:]):
            if hi - lo <= 1e-9 * depth_max:
                continue
            mid = 0.5 * (lo + hi)
            unstable_map = bool(np.any((iv[:, 0] <= mid) & (mid <= iv[:, 1])))
            unstable_roots = count_unstable_roots(structure, cutting, float(speeds[i]), mid) > 0
            checked += 1
            if unstable_map != unstable_roots:
                disagree.append((float(speeds[i]), float(mid)))
    return checked, disagree

def count_unstable_roots(structure: Structure, cutting: CuttingConfig, speed: float,
                         depth: float, points: int = 40000) -> int:
    """Number of unstable characteristic root pairs at (speed, depth) by the
    argument principle on h(i omega) = det(I - b g alpha Phi) (eq. 39).

    Z = P - (1/pi) * (change of arg h over omega in (0, inf)), with P the
    unstable poles of h, i.e. twice the unstable free modes; returns Z / 2.
    """
    alpha = alpha_for(cutting)
    sp = np.array([float(speed)])
    freq, decay = structure.resonances(sp)
    lo, hi = 1e-3 * float(freq.min()), 1e2 * float(freq.max())
    base = np.geomspace(lo, hi, points)
    d = np.maximum(decay[0], 1e-7 * freq[0])
    u = np.sinh(np.linspace(-np.arcsinh(1e4), np.arcsinh(1e4), 4001))
    extra = (freq[0][:, None] + d[:, None] * u).ravel()
    # the regenerative factor oscillates with period 2 pi / T in omega
    period = 2 * np.pi / (cutting.teeth * speed)
    omega = np.unique(np.concatenate([base, extra[extra > lo], np.arange(lo, hi, 0.04 * 2 * np.pi / period)
                                      if hi / (0.04 * 2 * np.pi / period) < 2e6 else []]))
    r = structure.receptance(omega[None, :], sp)
    tr, det = _trace_det(alpha, r)
    h = characteristic(tr, det, regenerative_gain(omega, period, cutting), depth)[0]
    phase = np.unwrap(np.angle(h))
    dphi = phase[-1] - phase[0]
    p = 2 * int(structure.unstable_free_modes(sp)[0])
    z = p - dphi / np.pi
    return int(round(z / 2))


def paper_iteration_point(structure: Structure, cutting: CuttingConfig, chatter_frequency: float,
                          lobe: int, speed_guess: float, tol: float = 1e-10, max_iter: int = 200):
    """The paper's iterative scheme (section 2.4, steps 2-6) for one chatter frequency.

    For the structure at speed Omega_k: Lambda from eq. (40), kappa (47),
    psi = atan(kappa), eps = pi - 2 psi, T = (eps + 2 j pi)/omega_c (49),
    Omega_{k+1} = 2 pi / (S T); b_lim from eq. (50).  Returns a list of
    (Omega, b_lim) for the branches with b_lim > 0 (None where not converged).
    """
    alpha = alpha_for(cutting)
    w = np.array([float(chatter_frequency)])
    results = []
    for branch in (0, 1):
        om = float(speed_guess)
        b = None
        for _ in range(max_iter):
            r = structure.receptance(w[None, :], np.array([om]))
            tr, det = _trace_det(alpha, r)
            sq = np.sqrt(tr * tr - 4 * det)
            mu = (0.5 * (tr + sq) if branch == 0 else 0.5 * (tr - sq))[0, 0]
            lam = -1.0 / mu
            kappa = lam.imag / lam.real
            psi = np.arctan(kappa)
            eps = np.pi - 2 * psi
            period = (eps + 2 * np.pi * lobe) / w[0]
            new = 2 * np.pi / (cutting.teeth * period)
            b = -2 * np.pi * lam.real / (cutting.teeth * cutting.Kt) * (1 + kappa ** 2)
            if abs(new - om) <= tol * om:
                om = new
                break
            om = new
        else:
            results.append(None)
            continue
        results.append((om, float(b)) if b is not None and b > 0 else None)
    return results
