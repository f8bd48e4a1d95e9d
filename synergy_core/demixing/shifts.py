"""Sub-sample time shifts of source signals, in the Fourier domain.

A shift by ``tau`` samples turns the spectrum S(k) into S(k) exp(-1j omega_k tau)
with omega_k = 2 pi k / L (DESIGN.md 2). For periodic sources L = T and the shift is
circular; for non-periodic sources the signal is zero padded to L >= 2T before the
shift and cropped back to T samples after it, so that the shift is linear and the
samples shifted in are zeros (DESIGN.md 2, step 3).
"""

from __future__ import annotations

import numpy as np


def padded_length(T: int) -> int:
    """FFT length used for linear shifts of T-sample signals: the next even L >= 2T."""
    return 2 * T


def phasors(tau: np.ndarray, n_bins: int, L: int) -> np.ndarray:
    """``exp(-2j pi k tau / L)`` for k = 0 .. n_bins - 1, shape ``tau.shape + (n_bins,)``.

    Computed as the powers ``z^k`` of ``z = exp(-2j pi tau / L)`` by doubling (the
    powers 0..n-1 times ``z^n`` give n..2n-1; relative rounding error below about
    ``log2(n_bins)`` times ten machine epsilons) instead of one complex exponential
    per bin.
    """
    tau = np.asarray(tau, float)
    z = np.exp(-2j * np.pi * tau / L)
    out = np.empty(tau.shape + (n_bins,), complex)
    out[..., 0] = 1.0
    filled = 1
    while filled < n_bins:
        take = min(filled, n_bins - filled)
        z_filled = out[..., filled - 1] * z
        np.multiply(out[..., :take], z_filled[..., None], out=out[..., filled : filled + take])
        filled += take
    return out


def circular_shift(s: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Circularly shift signals by ``tau`` samples: returns s(t - tau).

    Parameters
    ----------
    s : ndarray, shape (..., T)
        Signals, one period of T samples.
    tau : ndarray, broadcastable to s.shape[:-1]
        Delays in samples (real, sub-sample allowed).

    Returns
    -------
    ndarray, shape broadcast(s.shape[:-1], tau.shape) + (T,)
    """
    T = s.shape[-1]
    phase = phasors(tau, T // 2 + 1, T)
    return np.fft.irfft(np.fft.rfft(s, axis=-1) * phase, n=T, axis=-1)


def linear_shift(s: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Shift signals by ``tau`` samples with zeros shifted in: returns s(t - tau), 0 <= t < T.

    Band-limited (Fourier) interpolation on the zero-padded signal of length
    :func:`padded_length`; ``|tau|`` should stay below T.

    Parameters
    ----------
    s : ndarray, shape (..., T)
    tau : ndarray, broadcastable to s.shape[:-1]

    Returns
    -------
    ndarray, shape broadcast(s.shape[:-1], tau.shape) + (T,)
    """
    T = s.shape[-1]
    L = padded_length(T)
    phase = phasors(tau, L // 2 + 1, L)
    return np.fft.irfft(np.fft.rfft(s, n=L, axis=-1) * phase, n=L, axis=-1)[..., :T]


def shift(s: np.ndarray, tau: np.ndarray, periodic: bool) -> np.ndarray:
    """Circular shift when ``periodic`` else linear shift (see the two functions)."""
    return circular_shift(s, tau) if periodic else linear_shift(s, tau)


def shifted_sources(sources: np.ndarray, delays: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    """Every source shifted by every row's delay: s_j(t - tau_ij).

    Parameters
    ----------
    sources : ndarray, shape (n, T)
    delays : ndarray, shape (m, n), samples
    periodic : ndarray of bool, shape (n,)

    Returns
    -------
    ndarray, shape (m, n, T)
    """
    out = np.empty(delays.shape + (sources.shape[1],))
    periodic = np.asarray(periodic, bool)
    for flag in (True, False):
        cols = np.flatnonzero(periodic == flag)
        if cols.size:
            out[:, cols] = shift(sources[cols], delays[:, cols], flag)
    return out


def mix(sources: np.ndarray, weights: np.ndarray, delays: np.ndarray, periodic) -> np.ndarray:
    """Anechoic mixture, eq. (4.1) without the means: sum_j w_ij s_j(t - tau_ij).

    Returns
    -------
    ndarray, shape (m, T)
    """
    return np.einsum("ij,ijt->it", weights, shifted_sources(sources, delays, periodic))
