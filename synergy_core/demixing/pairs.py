"""Joint delay search for pairs of periodic sources (escapes from coordinate-wise optima).

Fitting delays one source at a time (DESIGN.md 2, step 2a) stops where no single
delay can improve, which with overlapping sources is often far from the best fit:
the wrong lag of one source biases the other's. For a pair (j, k) and every row, the
least-squares fit of both sources over all integer lag pairs (a, b) is exact and
cheap from three circular cross-correlations,

    c_a = <r, s_j(. - a)>,  c_b = <r, s_k(. - b)>,  rho = <s_j(. - a), s_k(. - b)>,
    ||r||^2 - min ||r - u s_j(. - a) - v s_k(. - b)||^2
        = (E_k c_a^2 - 2 rho c_a c_b + E_j c_b^2) / (E_j E_k - rho^2),

evaluated on the whole (T, T) grid for all rows (compiled, :mod:`.delay_kernels`).
"""

from __future__ import annotations

import numpy as np

from synergy_core.demixing.shifts import circular_shift


def _cc(R: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Circular cross-correlation sum_t r(t) s(t - lag), lags 0..T-1, shape (..., T)."""
    T = R.shape[-1]
    return np.fft.irfft(np.fft.rfft(R, axis=-1) * np.conj(np.fft.rfft(s)), n=T, axis=-1)


def best_pair_lags(R: np.ndarray, s_j: np.ndarray, s_k: np.ndarray):
    """Best integer lags of two periodic sources in every row of a residual.

    Parameters
    ----------
    R : ndarray, shape (m, T)
        Residual of each row without the contributions of sources j and k.
    s_j, s_k : ndarray, shape (T,)

    Returns
    -------
    a, b : ndarray of int, shape (m,)
        Lags of s_j and s_k.
    gain : ndarray, shape (m,)
        ||r||^2 minus the smallest residual^2 over all lag pairs.
    """
    from synergy_core.demixing.delay_kernels import best_lag_pairs  # numba only when fitting

    ca, cb = _cc(R, s_j), _cc(R, s_k)  # (m, T)
    rho = _cc(s_k[None], s_j)[0]  # rho(d) = sum_u s_k(u) s_j(u - d), d = a - b
    Ej, Ek = float(s_j @ s_j), float(s_k @ s_k)
    det = np.maximum(Ej * Ek - rho**2, 1e-12 * Ej * Ek)
    return best_lag_pairs(ca, cb, rho, Ej, Ek, det)


def pair_sweep(Xc, sources, weights, delays, C, periodic) -> bool:
    """One sweep of joint pair searches over all pairs of periodic sources, in place.

    ``C`` (m, n, T) holds the contributions w_ij s_j(t - tau_ij). Rows where the pair
    fit lowers the residual take the new integer lags and least-squares weights.

    Returns
    -------
    bool
        Whether any row improved.
    """
    P = np.flatnonzero(periodic)
    improved = False
    E = Xc - C.sum(axis=1)
    T = Xc.shape[1]
    for x, j in enumerate(P):
        for k in P[x + 1 :]:
            R = E + C[:, j] + C[:, k]
            a, b, gain = best_pair_lags(R, sources[j], sources[k])
            current = np.sum(R**2, axis=1) - np.sum(E**2, axis=1)
            better = gain > current * (1 + 1e-9) + 1e-12
            if not better.any():
                continue
            improved = True
            rows = np.flatnonzero(better)
            sj = circular_shift(sources[j], a[rows].astype(float))
            sk = circular_shift(sources[k], b[rows].astype(float))
            basis = np.stack([sj, sk], axis=1)  # (r, 2, T)
            gram = np.einsum("rjt,rkt->rjk", basis, basis)
            rhs = np.einsum("rjt,rt->rj", basis, R[rows])
            uv = np.linalg.solve(gram, rhs[..., None])[..., 0]
            weights[rows, j], weights[rows, k] = uv[:, 0], uv[:, 1]
            delays[rows, j] = (a[rows] + T / 2) % T - T / 2
            delays[rows, k] = (b[rows] + T / 2) % T - T / 2
            C[rows, j] = uv[:, :1] * sj
            C[rows, k] = uv[:, 1:] * sk
            E = Xc - C.sum(axis=1)
    return improved
