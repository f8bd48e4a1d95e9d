"""Step 2a of the anechoic demixing (DESIGN.md 2): delay and weight of one source in every row.

On the residual r_i of row i without source j, the delay tau_ij maximises the
cross-correlation with s_j (computed for all integer lags at once by FFT, refined
below one sample by two parabolic steps on exactly evaluated shifts), and w_ij is
the least-squares gain <r_i, s_j(. - tau)> / ||s_j(. - tau)||^2. All rows are
handled at once.
"""

from __future__ import annotations

import numpy as np

from synergy_core.demixing.shifts import padded_length, phasors, shift


def _lag_scores(R: np.ndarray, s: np.ndarray, periodic: bool, max_delay: float, spectra=None):
    """Least-squares score c^2 / e for every admissible integer lag.

    ``spectra``: the rfft of R (along its rows) and of s, for a periodic source.

    Returns
    -------
    lags : ndarray of int, shape (n_lags,)
    score : ndarray, shape (m, n_lags)
    """
    T = R.shape[1]
    if periodic:
        Rf, S = spectra
        cc = np.fft.irfft(Rf * np.conj(S), n=T, axis=1)
        energy = np.full(T, s @ s)
        lags = np.arange(T)
    else:
        L = padded_length(T)
        d = int(np.floor(min(max_delay, T - 1)))
        lags = np.arange(-d, d + 1)
        fs = np.conj(np.fft.rfft(s, n=L))
        cc = np.fft.irfft(np.fft.rfft(R, n=L, axis=1) * fs, n=L, axis=1)[:, lags % L]
        box = np.fft.rfft(np.ones(T), n=L)
        energy = np.fft.irfft(box * np.conj(np.fft.rfft(s * s, n=L)), n=L)[lags % L]
    energy = np.maximum(energy, 1e-300)
    return lags, cc * cc / energy


def _evaluate(R: np.ndarray, s: np.ndarray, tau: np.ndarray, periodic: bool):
    """Exact score, gain and contribution of source ``s`` shifted by ``tau`` per row."""
    shifted = shift(s, tau, periodic)
    c = np.einsum("it,it->i", R, shifted)
    e = np.maximum(np.einsum("it,it->i", shifted, shifted), 1e-300)
    return c * c / e, c / e, shifted


def _parabola_vertex(left, centre, right, h):
    """Offset of the vertex of the parabola through (-h, left), (0, centre), (h, right)."""
    curvature = left - 2.0 * centre + right
    with np.errstate(divide="ignore", invalid="ignore"):
        offset = 0.5 * h * (left - right) / curvature
    return np.where(curvature < 0, np.clip(np.nan_to_num(offset), -h, h), 0.0)


def _newton_circular(Rf: np.ndarray, S: np.ndarray, T: int, tau: np.ndarray, n_steps: int = 4):
    """Refine integer lags to the exact maximum of |c(tau)| by Newton steps on c'(tau) = 0.

    c(tau) = (1/T) sum_k a_k Re(R(k) conj(S(k)) exp(1j omega_k tau)) is the circular
    cross-correlation as a continuous function of the lag (a_k = 2 except k = 0 and
    Nyquist); steps are limited to one sample and kept only where |c| grows.
    ``Rf`` (m, T // 2 + 1) and ``S`` are the spectra (rfft) of the rows and the source.
    Returns the delays and the gains c / ||s||^2.
    """
    k = np.arange(T // 2 + 1)
    a = np.full(k.size, 2.0)
    a[0] = 1.0
    if T % 2 == 0:
        a[-1] = 1.0
    energy = max(float(np.sum(a * np.abs(S) ** 2) / T), 1e-300)
    used = np.flatnonzero(np.abs(S) > 1e-12 * np.abs(S).max())
    Z = (a * Rf * np.conj(S) / T)[:, used]  # (m, K')
    from synergy_core.demixing.delay_kernels import newton_rows  # numba only when fitting

    tau, c = newton_rows(np.ascontiguousarray(Z), k[used], T, np.asarray(tau, float), n_steps)
    return tau, c / energy


def _parabolic_linear(R, s, tau, centre, left, right, inside, lo, hi, levels=(1.0, 0.2)):
    """Refine integer lags of a linear shift by parabolic steps on exact scores, h shrinking."""
    score = centre
    for level, h in enumerate(levels):
        if level:
            left = _evaluate(R, s, tau - h, False)[0]
            right = _evaluate(R, s, tau + h, False)[0]
        candidate = np.clip(tau + np.where(inside, _parabola_vertex(left, score, right, h), 0.0),
                            lo, hi)
        sc = _evaluate(R, s, candidate, False)[0]
        better = sc > score
        tau = np.where(better, candidate, tau)
        score = np.where(better, sc, score)
    return tau


def fit_delay_weight(
    R: np.ndarray,
    s: np.ndarray,
    periodic: bool,
    max_delay: float | None = None,
    bound: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Best delay and gain of one source in every row of a residual.

    Parameters
    ----------
    R : ndarray, shape (m, T)
        Residual of each row without the contribution of this source.
    s : ndarray, shape (T,)
        The source.
    periodic : bool
        Circular shifts (periodic source) or linear shifts with zero padding.
    max_delay : float, optional
        Largest |tau| in samples for a non-periodic source (required then).
    bound : float, optional
        Largest |tau| for a periodic source (default: any lag of the period), used
        to keep delays in [-T/2n, T/2n] after the ambiguity removal (eq. 5.3).

    Returns
    -------
    tau : ndarray, shape (m,)
        Delays in samples; periodic delays lie in [-T/2, T/2).
    w : ndarray, shape (m,)
        Least-squares weights.
    shifted : ndarray, shape (m, T)
        s(t - tau_i).
    """
    m, T = R.shape
    spectra = (np.fft.rfft(R, axis=1), np.fft.rfft(s)) if periodic else None
    lags, score = _lag_scores(
        R, s, periodic, max_delay if max_delay is not None else T / 2, spectra
    )
    if periodic and bound is not None:
        wrapped = (lags + T / 2) % T - T / 2
        score = np.where(np.abs(wrapped) <= bound, score, -np.inf)
    best = np.argmax(score, axis=1)
    rows = np.arange(m)
    centre = score[rows, best]
    if periodic:
        left = score[rows, (best - 1) % T]
        right = score[rows, (best + 1) % T]
        inside = np.ones(m, bool)
    else:
        inside = (best > 0) & (best < lags.size - 1)
        left = score[rows, np.maximum(best - 1, 0)]
        right = score[rows, np.minimum(best + 1, lags.size - 1)]
    tau = lags[best].astype(float)
    if periodic:
        tau, w = _newton_circular(*spectra, T, tau)
        tau = (tau + T / 2) % T - T / 2
        if bound is not None and np.any(np.abs(tau) > bound):
            tau = np.clip(tau, -bound, bound)
            _, w, shifted = _evaluate(R, s, tau, True)
            return tau, w, shifted
        return tau, w, np.fft.irfft(spectra[1] * phasors(tau, T // 2 + 1, T), n=T, axis=1)
    tau = _parabolic_linear(R, s, tau, centre, left, right, inside, lags[0], lags[-1])
    _, w, shifted = _evaluate(R, s, tau, False)
    return tau, w, shifted


def refit_weights(
    X: np.ndarray, shifted: np.ndarray, ridge: float = 1e-12
) -> np.ndarray:
    """Least-squares weights of every row with the delays fixed.

    Parameters
    ----------
    X : ndarray, shape (m, T)
        Mean-free rows.
    shifted : ndarray, shape (m, n, T)
        s_j(t - tau_ij) for every row (:func:`~synergy_core.demixing.shifts.shifted_sources`).
    ridge : float
        Relative Tikhonov term that keeps the normal equations solvable.

    Returns
    -------
    ndarray, shape (m, n)
    """
    gram = np.einsum("ijt,ikt->ijk", shifted, shifted)
    rhs = np.einsum("ijt,it->ij", shifted, X)
    n = gram.shape[1]
    scale = np.trace(gram, axis1=1, axis2=2)[:, None, None] / n
    gram = gram + ridge * scale * np.eye(n)
    return np.linalg.solve(gram, rhs[..., None])[..., 0]
