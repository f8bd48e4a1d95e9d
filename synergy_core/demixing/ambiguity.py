"""Delay-ambiguity removal before interpolating styles (DESIGN.md 2, thesis 5.1.1).

A source that is nearly periodic with period T/n, s_j(t + q T/n) ~= s_j(t) (5.2),
makes its delays ambiguous by multiples of T/n. Each delay is replaced by

    tau~_ij = tau_ij - q T/n,  q integer minimising |tau~_ij|                 (5.3)

(so tau~ lies in [-T/2n, T/2n]), with n found from the local maxima of the source's
circular autocorrelation. As the source is only nearly periodic, the delays are then
re-estimated within [-T/2n, T/2n] (a few passes of DESIGN.md 2 step 2a restricted to
that interval) and the weights re-fitted jointly with the delays fixed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synergy_core.demixing.delays import fit_delay_weight, refit_weights
from synergy_core.demixing.shifts import shifted_sources

SUBPERIOD_THRESHOLD = 0.5  # autocorrelation peak (fraction of the zero-lag value) that counts


def circular_autocorrelation(sources: np.ndarray) -> np.ndarray:
    """Normalised circular autocorrelation of each source, shape (n, T); lag 0 is 1."""
    ac = np.fft.irfft(np.abs(np.fft.rfft(sources, axis=1)) ** 2, n=sources.shape[1], axis=1)
    return ac / np.maximum(ac[:, :1], 1e-300)


def subperiods(sources: np.ndarray, periodic, threshold: float = SUBPERIOD_THRESHOLD) -> np.ndarray:
    """The integer n of each source's approximate period T/n (eq. 5.2); 1 if none.

    The approximate period is the smallest lag p in 1..T/2 at which the circular
    autocorrelation has a local maximum of at least ``threshold``; n = round(T / p).
    Non-periodic sources get n = 0 (no ambiguity, delays are left alone).

    Parameters
    ----------
    sources : ndarray, shape (n_sources, T)
    periodic : array_like of bool, shape (n_sources,)
    threshold : float

    Returns
    -------
    ndarray of int, shape (n_sources,)
    """
    ac = circular_autocorrelation(sources)
    T = sources.shape[1]
    lags = np.arange(1, T // 2 + 1)
    peak = (ac[:, lags] >= ac[:, lags - 1]) & (ac[:, lags] >= ac[:, (lags + 1) % T])
    strong = peak & (ac[:, lags] >= threshold)
    out = np.ones(sources.shape[0], int)
    for j in np.flatnonzero(strong.any(axis=1)):
        out[j] = max(1, int(round(T / lags[np.argmax(strong[j])])))
    return np.where(np.asarray(periodic, bool), out, 0)


@dataclass(frozen=True)
class AmbiguityCorrection:
    """Result of :func:`remove_delay_ambiguity`.

    Attributes
    ----------
    delays : ndarray, shape (m, n)
        Corrected delays tau~ (samples), eq. (5.3).
    weights : ndarray, shape (m, n)
        Weights re-fitted with the corrected delays.
    subperiods : ndarray of int, shape (n,)
        n of each source's approximate period T/n (0: non-periodic source).
    """

    delays: np.ndarray
    weights: np.ndarray
    subperiods: np.ndarray


def remove_delay_ambiguity(
    Xc: np.ndarray,
    sources: np.ndarray,
    delays: np.ndarray,
    periodic,
    threshold: float = SUBPERIOD_THRESHOLD,
    passes: int = 3,
) -> AmbiguityCorrection:
    """Map every periodic delay into [-T/2n, T/2n] (eq. 5.3) and re-fit the weights.

    Parameters
    ----------
    Xc : ndarray, shape (m, T)
        The mean-free rows the model was fitted to (for the weight re-fit).
    sources : ndarray, shape (n, T)
    delays : ndarray, shape (m, n), samples
    periodic : array_like of bool, shape (n,)
    threshold : float
        See :func:`subperiods`.
    passes : int
        Coordinate passes that re-estimate the delays within [-T/2n, T/2n] before the
        joint weight re-fit (0: only the shift by q T/n).

    Returns
    -------
    AmbiguityCorrection
    """
    periodic = np.asarray(periodic, bool)
    n_sub = subperiods(sources, periodic, threshold)
    T = sources.shape[1]
    period = T / np.maximum(n_sub, 1)
    corrected = np.where(periodic, delays - period * np.round(delays / period), delays)
    if passes:
        weights = refit_weights(Xc, shifted_sources(sources, corrected, periodic))
        C = weights[:, :, None] * shifted_sources(sources, corrected, periodic)
        E = Xc - C.sum(axis=1)
        for _ in range(passes):
            for j in np.flatnonzero(periodic):
                R = E + C[:, j]
                corrected[:, j], w, shifted = fit_delay_weight(
                    R, sources[j], True, bound=period[j] / 2
                )
                C[:, j] = w[:, None] * shifted
                E = R - C[:, j]
    weights = refit_weights(Xc, shifted_sources(sources, corrected, periodic))
    return AmbiguityCorrection(corrected, weights, n_sub)
