"""Time-domain simulation of the regenerative cutting process (eq. 29).

    M q'' + C(Omega) q' + K(Omega) q = Psi F(t),
    F(t) = (b K_t / 2) A(t) [tip(t) - tip(t - tau)],   tip = Psi^T q,

with the full time-varying directional matrix A(t) of eq. (16) (teeth entering
and leaving the cut through g, eq. 17) and the delay tau = 2 pi / (S Omega)
kept in a history buffer.  The step is dt = tau / m (m integer, so delayed
samples fall on the grid), m chosen from the highest natural frequency (20
steps per period) and from the cut (at least STEPS_IN_CUT steps inside each
tooth's cut window); A(t) enters as its exact average over each step's
cell; the linear structural part is integrated exactly (matrix exponential)
and the cutting force with a first-order hold and an explicit
predictor-corrector step.  Several depths can be simulated at once (columns).

This is the independent check of the frequency-domain map: it uses neither
the zero-order averaging nor the receptance.  Units: SI, rad/s, s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from chatter_monitor.model.config import CuttingConfig
from chatter_monitor.core.errors import SolverError
from chatter_monitor.stability.receptance import FrfStructure, Structure
from chatter_monitor.stability.semidiscretization import (cell_averaged_directional_matrix,
                                                          cut_window_fraction, state_space)

#: least time steps inside each tooth's cut window (growth rate within ~2 % of the
#: converged value on Example 4 at half immersion and at 160-180 deg, test_timedomain)
STEPS_IN_CUT = 32
#: Most time steps of one simulation (about 7 us each with N = 12: ~30 s) and per tooth
#: period (the history buffer); a near-zero speed or a huge duration is refused up front.
MAX_STEPS = 4_000_000
MAX_STEPS_PER_TOOTH = 1_000_000
#: the per-phase step matrices L_j (P x m x 2n x 2n) are kept when they fit in this
LMAT_CACHE_BYTES = 256 * 2 ** 20


@dataclass(frozen=True)
class SimulationResult:
    """Tip response and its growth rate.

    times: s, shape (n,); tip: m, shape (n, 2, P) (y, z for P depths);
    growth_rate_per_s: slope of the log envelope over the second part, (P,);
    stable: growth_rate_per_s < 0, (P,).
    """

    speed_rad_s: float
    depths_m: np.ndarray
    times: np.ndarray
    tip: np.ndarray
    log_scale: np.ndarray
    growth_rate_per_s: np.ndarray
    stable: np.ndarray
    time_step_s: float
    steps_per_tooth: int
    steps_in_cut: int = 0       # steps inside each tooth's cut window


def _discretise(a: np.ndarray, b: np.ndarray, dt: float):
    """E = e^{A dt}, G0, G1 for x+ = E x + G0 u_k + G1 (u_{k+1} - u_k) (first-order hold)."""
    n, m = a.shape[0], b.shape[1]
    big = np.zeros((n + 2 * m, n + 2 * m))
    big[:n, :n] = a * dt
    big[:n, n:n + m] = b * dt
    big[n:n + m, n + m:] = np.eye(m)
    e = scipy.linalg.expm(big)
    return e[:n, :n], e[:n, n:n + m], e[:n, n + m:]


def simulate(structure: Structure, cutting: CuttingConfig, speed: float, depths,
             duration: float = 0.3, *, steps_per_tooth: int | None = None,
             max_step: float | None = None, initial_tip_displacement: float = 1e-6,
             progress=None) -> SimulationResult:
    """Integrate eq. (29) at spindle speed ``speed`` (rad/s) for each depth (m)."""
    if isinstance(structure, FrfStructure):
        raise SolverError("structure: a measured FRF has no time-domain model; use bar: or lumped:",
                          parameter="structure")
    if not (np.isfinite(speed) and speed > 0):
        raise SolverError(f"speed_rad_s: must be > 0, got {speed}", parameter="speed_rad_s")
    depths = np.atleast_1d(np.asarray(depths, dtype=float))
    if np.any(~np.isfinite(depths)) or np.any(depths < 0):
        raise SolverError(f"depths_m: must be >= 0, got {depths.tolist()}", parameter="depths_m")
    if not (np.isfinite(duration) and duration > 0):
        raise SolverError(f"duration_s: must be > 0, got {duration}", parameter="duration_s")
    a, bmat, stiff, psi = state_space(structure, speed)
    n = psi.shape[0]
    tau = 2 * np.pi / (cutting.teeth * speed)
    w_max = float(np.max(np.abs(np.linalg.eigvals(a).imag)))
    if max_step is None:
        max_step = 2 * np.pi / max(w_max, 1.0) / 20.0
    # the step resolves the highest mode AND the cut: at least STEPS_IN_CUT steps
    # inside each tooth's cut window (issue 8: 16 per tooth period gave the wrong
    # sign of the growth rate near a boundary on Example 4)
    window = min(cut_window_fraction(cutting), 1.0)
    m_cut = int(np.ceil(STEPS_IN_CUT / window)) if window > 0 else 16
    m = steps_per_tooth or max(16, int(np.ceil(tau / max_step)), m_cut)
    dt = tau / m
    n_steps = duration / dt
    if m > MAX_STEPS_PER_TOOTH or not n_steps <= MAX_STEPS:
        raise SolverError(f"duration_s: {n_steps:.3g} time steps of {dt:.3g} s ({m:.3g} per tooth "
                          f"period) exceed the {MAX_STEPS:.0e} allowed (about 2 min); shorten the "
                          f"duration or raise the speed", parameter="duration_s")
    steps = int(np.ceil(n_steps))
    e, g0, g1 = _discretise(a, bmat, dt)
    ctip = np.hstack([psi.T, np.zeros((2, n))])

    # A(t) is tau-periodic (equally spaced teeth): tabulate one tooth period
    # node values: the exact average of A(t) over the cell around each node, so
    # that a tooth entering or leaving the cut inside a step keeps its impulse
    # (point samples make the growth rate converge only as 1/m)
    table = cell_averaged_directional_matrix(speed, m, cutting)[:m]          # (m, 2, 2)
    gain = 0.5 * cutting.Kt * depths                                         # (P,)

    p = depths.size
    x = np.zeros((2 * n, p))
    # initial condition: static tip deflection (same in y and z) of the given size
    f0 = np.linalg.solve(stiff, psi @ np.ones(2))
    tip0 = ctip[:, :n] @ f0
    x[:n, :] = (f0 / max(np.max(np.abs(tip0)), 1e-30) * initial_tip_displacement)[:, None]

    # One step, the predictor-corrector with the force u = A_k (tip_k - tip_{k-m}),
    # A_k = (b K_t / 2) A(t_k) per depth:
    #   x_pred = E x_k + G0 u_k,  u_next = A_{k+1} (C x_pred - d_{k+1}),
    #   x_{k+1} = x_pred + G1 (u_next - u_k),    d_k = tip_{k-m} (0 for k < m),
    # is linear in x_k and the delayed tips, with matrices that depend on the phase
    # j = k mod m only: x_{k+1} = L_j x_k + R_j d_k + Q_j d_{k+1}, where
    #   H_j = G0 - G1 + G1 A_{j+1} C G0,  L_j = E + G1 A_{j+1} C E + H_j A_j C,
    #   R_j = -H_j A_j,  Q_j = -G1 A_{j+1}.
    # The delayed tips of a whole tooth period are known at its start, so their terms
    # are formed for the period at once and the loop is one small product per step: the
    # same scheme re-associated, ~4x faster (tips agree to ~1e-12 with stepping u).
    amat = table[None, :, :, :] * gain[:, None, None, None]                  # (P, m, 2, 2)
    a_next = np.roll(amat, -1, axis=1)
    g1a = np.einsum("ia,pjab->pjib", g1, a_next)                             # (P, m, 2n, 2)
    h = (g0 - g1)[None, None] + np.einsum("pjia,ab,bc->pjic", g1a, ctip, g0)
    ha = np.einsum("pjia,pjab->pjib", h, amat)                               # (P, m, 2n, 2)
    rmat, qmat = -ha, -g1a
    # L_j for every phase when they fit in LMAT_CACHE_BYTES, else each formed when used
    cached = p * m * (2 * n) ** 2 * 8 <= LMAT_CACHE_BYTES

    def lmat_of(j):
        sl = slice(None) if j is None else slice(j, j + 1)
        return (e[None, None] + np.einsum("pjia,ab,bc->pjic", g1a[:, sl], ctip, e)
                + np.einsum("pjia,ab->pjib", ha[:, sl], ctip))               # (P, m|1, 2n, 2n)
    lmat = lmat_of(None) if cached else None

    tips = np.empty((steps + 1, 2, p))
    log_scale = np.zeros((steps + 1, p))
    xs = np.empty((m, p, 2 * n))               # the states of the current period
    xp = np.ascontiguousarray(x.T)             # (P, 2n)
    tips[0] = ctip @ x
    delayed = np.zeros((m + 1, 2, p))          # d_k = tip_{k-m} for k = q m .. q m + m
    delayed[m] = tips[0]                       # (0 for k < m)
    current = np.zeros(p)
    done = 0
    for q in range(int(np.ceil(steps / m))):
        k0 = q * m
        # the problem is linear: a growing solution is rescaled (per depth) and the
        # scale kept in log_scale so that nothing overflows over long runs; every stored
        # tip is in the scale log_scale records for it (the step-by-step loop before stored
        # one tip per rescale unscaled: 221 -> 219 1/s at 30000 rad/s, 8 mm, Example 2)
        big = np.max(np.abs(xp), axis=1)
        over = big > 1e20
        if np.any(over):
            f = np.where(over, big, 1.0)
            xp /= f[:, None]
            delayed /= f
            current = current + np.log(f)
        start_tip = (xp @ ctip.T).T                                          # (2, P), this scale
        count = min(m, steps - k0)
        # the delayed tips' terms of this period, all at once: (count, P, 2n)
        w = (np.einsum("pjib,jbp->jpi", rmat[:, :count], delayed[:count])
             + np.einsum("pjib,jbp->jpi", qmat[:, :count], delayed[1:count + 1]))
        for j in range(count):
            lj = lmat[:, j] if cached else lmat_of(j)[:, 0]
            xp = np.matmul(lj, xp[:, :, None])[:, :, 0] + w[j]
            xs[j] = xp
        period_tips = np.einsum("ai,jpi->jap", ctip, xs[:count])             # (count, 2, P)
        tips[k0 + 1:k0 + count + 1] = period_tips
        log_scale[k0 + 1:k0 + count + 1] = current
        if count == m:      # the next period's delayed tips: tip_{k0} .. tip_{k0 + m}
            delayed[0] = start_tip
            delayed[1:] = period_tips
        done += count
        if progress is not None and q % max(1, 20000 // m) == 0:
            progress(done / steps, f"time-domain: {done}/{steps} steps")
    if progress is not None:
        progress(1.0, f"time-domain: {steps}/{steps} steps")
    times = dt * np.arange(steps + 1)
    rate = growth_rate(times, tips, window=max(tau, 2 * np.pi / _lowest_frequency(a)),
                       log_scale=log_scale)
    return SimulationResult(speed_rad_s=float(speed), depths_m=depths, times=times, tip=tips,
                            log_scale=log_scale, growth_rate_per_s=rate, stable=rate < 0, time_step_s=dt,
                            steps_per_tooth=m, steps_in_cut=int(np.floor(m * cut_window_fraction(cutting))))


def _lowest_frequency(a: np.ndarray) -> float:
    w = np.abs(np.linalg.eigvals(a).imag)
    w = w[w > 1e-9]
    return float(w.min()) if w.size else 1.0


def growth_rate(times: np.ndarray, tips: np.ndarray, window: float, skip: float = 0.3,
                log_scale: np.ndarray | None = None) -> np.ndarray:
    """Slope (1/s) of log(max |tip| per window) over the last (1 - skip) of the run.

    ``log_scale`` (n, P) is the log of the factor the stored tips were divided by.
    """
    with np.errstate(divide="ignore"):
        r = np.log(np.maximum(np.sqrt(np.sum(tips ** 2, axis=1)), 1e-300))   # (n, P)
    if log_scale is not None:
        r = r + log_scale
    per = max(1, int(round(window / (times[1] - times[0]))))
    nwin = r.shape[0] // per
    if nwin < 4:
        raise SolverError(f"duration_s: too short for a growth rate (need several "
                          f"{window:.3g} s windows)", parameter="duration_s")
    env = r[: nwin * per].reshape(nwin, per, -1).max(axis=1)     # (nwin, P)
    tw = times[: nwin * per].reshape(nwin, per).mean(axis=1)
    start = int(skip * nwin)
    y = env[start:]
    t = tw[start:]
    t = t - t.mean()
    return (t @ (y - y.mean(axis=0))) / (t @ t)
