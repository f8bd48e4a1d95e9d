"""Compiled delay searches (numba): the Newton refinement of circular delays for
:mod:`.delays` and :mod:`.fourier_fit` (step 2a), and the joint lag grid of :mod:`.pairs`.

The continuous circular cross-correlation of each row with the source and its first
two derivatives in the lag, ``c(t) = sum_k Re(Z_k exp(1j omega_k t))``, are summed
with ``exp(1j omega_k t)`` as running powers of ``exp(1j 2 pi t / T)`` (no complex
exponential per harmonic), and the Newton steps advance all rows in lockstep.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def _derivatives(Z, k, T, t, out):
    """c, c', c'' of c(t) = sum Re(Z_k exp(1j omega_k t)) per row, omega_k = 2 pi k / T."""
    m, n_k = Z.shape
    kmax = k[n_k - 1]
    for i in range(m):
        theta = 2.0 * np.pi * t[i] / T
        wr, wi = np.cos(theta), np.sin(theta)
        pr, pi_ = 1.0, 0.0  # exp(1j theta q), q = 0, 1, ...
        c = d1 = d2 = 0.0
        u = 0
        for q in range(kmax + 1):
            if q == k[u]:
                zr, zi = Z[i, u].real, Z[i, u].imag
                er = zr * pr - zi * pi_
                ei = zr * pi_ + zi * pr
                om = 2.0 * np.pi * q / T
                c += er
                d1 -= om * ei
                d2 -= om * om * er
                u += 1
            pr, pi_ = pr * wr - pi_ * wi, pr * wi + pi_ * wr
        out[0, i] = c
        out[1, i] = d1
        out[2, i] = d2


@nb.njit(cache=True)
def newton_rows(Z, k, T, tau, n_steps):
    """Newton steps on c'(t) = 0 from the integer lags ``tau`` (m,), at most one sample.

    Parameters
    ----------
    Z : ndarray of complex, shape (m, K)
        ``a_k R_i(k) conj(S(k)) / T`` for the harmonics ``k`` (int, ascending) used.
    k : ndarray of int, shape (K,)
    T : int
        Samples per period.
    tau : ndarray, shape (m,)
        Starting lags, samples.
    n_steps : int
        Largest number of steps; they stop when every step is below 1e-7 samples, and
        a step is kept only where |c| does not decrease.

    Returns
    -------
    tau, c : ndarray, shape (m,)
        Refined delays and the correlation there.
    """
    m = Z.shape[0]
    tau = tau.copy()
    start = tau.copy()
    cur = np.empty((3, m))
    new = np.empty((3, m))
    cand = np.empty(m)
    step = np.empty(m)
    big = np.finfo(np.float64).max
    _derivatives(Z, k, T, tau, cur)
    for _ in range(n_steps):
        top = 0.0
        for i in range(m):
            s = 0.0
            if cur[0, i] * cur[2, i] < 0:
                s = -cur[1, i] / cur[2, i]
                if s != s:
                    s = 0.0
                elif s > big:
                    s = big
                elif s < -big:
                    s = -big
            step[i] = s
            top = max(top, abs(s))
        if top < 1e-7:
            break
        for i in range(m):
            cand[i] = min(max(tau[i] + step[i], start[i] - 1.0), start[i] + 1.0)
        _derivatives(Z, k, T, cand, new)
        for i in range(m):
            if abs(new[0, i]) >= abs(cur[0, i]):
                tau[i] = cand[i]
                cur[0, i] = new[0, i]
                cur[1, i] = new[1, i]
                cur[2, i] = new[2, i]
    return tau, cur[0].copy()


@nb.njit(cache=True)
def best_lag_pairs(ca, cb, rho, Ej, Ek, det):
    """Best lag pair (a, b) of every row on the whole (T, T) grid (:mod:`.pairs`), without
    the (m, T, T) array: gain = (E_k c_a^2 - 2 rho c_a c_b + E_j c_b^2) / det, the
    first maximum in a-major order as ``np.argmax`` over the flattened grid gives it.

    Parameters
    ----------
    ca, cb : ndarray, shape (m, T)
        Cross-correlations of the rows with s_j and s_k at every lag.
    rho, det : ndarray, shape (T,)
        <s_j(. - a), s_k(. - b)> and E_j E_k - rho^2 (bounded below) at d = (a - b) mod T.
    Ej, Ek : float
        Energies of s_j and s_k.

    Returns
    -------
    a, b : ndarray of int, shape (m,)
    gain : ndarray, shape (m,)
    """
    m, T = ca.shape
    best_a = np.zeros(m, np.int64)
    best_b = np.zeros(m, np.int64)
    best = np.empty(m)
    for i in range(m):
        top = -np.inf
        for a in range(T):
            A = ca[i, a]
            for b in range(T):
                B = cb[i, b]
                d = (a - b) % T
                g = (Ek * A**2 - 2 * rho[d] * A * B + Ej * B**2) / det[d]
                if g > top:
                    top = g
                    best_a[i] = a
                    best_b[i] = b
        best[i] = top
    return best_a, best_b, best
