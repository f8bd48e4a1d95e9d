"""Step 1 of the anechoic demixing (DESIGN.md 2): starting sources, weights and delays.

Independent sources give, for the power spectra, |X_i(k)|^2 ~= sum_j w_ij^2 |S_j(k)|^2
(thesis 3.7): a non-negative matrix factorisation of the power spectra yields |w_ij|
and |S_j(k)|. Phases, delays and weight signs are drawn at random. Alternatively the
leading principal components give sources and weights with zero delays.
"""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.decomposition import NMF
from sklearn.exceptions import ConvergenceWarning

from synergy_core.demixing.sources import max_harmonic


def nmf_start(
    X: np.ndarray,
    n_sources: int,
    periodic: np.ndarray,
    max_delay: float,
    n_harmonics: int | None,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sources, weights and delays from an NMF of the power spectra, random phases.

    Parameters
    ----------
    X : ndarray, shape (m, T)
        Mean-free rows.
    n_sources : int
    periodic : ndarray of bool, shape (n,)
    max_delay : float
        Delay range (samples) of non-periodic sources.
    n_harmonics : int, optional
    rng : numpy Generator

    Returns
    -------
    sources : (n, T), unit norm
    weights : (m, n)
    delays : (m, n), samples
    """
    m, T = X.shape
    K = max_harmonic(T, n_harmonics)
    power = np.abs(np.fft.rfft(X, axis=1)[:, 1 : K + 1]) ** 2
    power /= power.max()
    nmf = NMF(
        n_components=n_sources,
        init="random",
        max_iter=200, tol=1e-3,
        random_state=int(rng.integers(2**31 - 1)),
    )
    with warnings.catch_warnings():  # a rough factorisation is all a start needs
        warnings.simplefilter("ignore", ConvergenceWarning)
        w2 = nmf.fit_transform(power)  # (m, n)
    h = nmf.components_  # (n, K)
    spectrum = np.zeros((n_sources, T // 2 + 1), complex)
    spectrum[:, 1 : K + 1] = np.sqrt(h) * np.exp(2j * np.pi * rng.random((n_sources, K)))
    sources = np.fft.irfft(spectrum, n=T, axis=1)
    norms = np.maximum(np.linalg.norm(sources, axis=1), 1e-300)
    sources /= norms[:, None]
    signs = rng.choice([-1.0, 1.0], size=(m, n_sources))
    weights = signs * np.sqrt(w2) * norms
    delays = np.where(
        periodic,
        rng.uniform(-T / 2, T / 2, (m, n_sources)),
        rng.uniform(-max_delay, max_delay, (m, n_sources)),
    )
    return sources, weights, delays


def pca_start(X: np.ndarray, n_sources: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Leading principal components as sources (unit norm), their loadings as weights,
    zero delays. Shapes as in :func:`nmf_start`."""
    u, sv, vt = np.linalg.svd(X, full_matrices=False)
    n = min(n_sources, vt.shape[0])
    sources = np.zeros((n_sources, X.shape[1]))
    weights = np.zeros((X.shape[0], n_sources))
    sources[:n] = vt[:n]
    weights[:, :n] = u[:, :n] * sv[:n]
    return sources, weights, np.zeros((X.shape[0], n_sources))
