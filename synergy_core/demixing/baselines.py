"""Instantaneous-mixture baselines on the same matrix: PCA and FastICA (scikit-learn).

Both take X of shape (m signals, T samples) like :class:`AnechoicDemixing`: the T
time samples are the observations, the m rows the variables, so the components are
time courses shared by all rows (the "sources", unit norm) and the row loadings are
the weights. All delays are zero.
"""

from __future__ import annotations

import warnings
from abc import abstractmethod

import numpy as np
from sklearn.decomposition import PCA, FastICA
from sklearn.exceptions import ConvergenceWarning

from synergy_core.demixing.base import DemixingBase
from synergy_core.demixing.validation import DemixingInputError, check_signals


def _least_squares_weights(Xc: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """Weights (m, n) minimising ||Xc - W S||_F for fixed sources S (n, T)."""
    return np.linalg.lstsq(sources.T, Xc.T, rcond=None)[0].T


class _InstantaneousDemixing(DemixingBase):
    """Shared fit logic: sources from scikit-learn, unit norm, scale into the weights."""

    @abstractmethod
    def _sklearn_sources(self, Xc: np.ndarray) -> np.ndarray:
        """Time courses (n, T) of the components of the mean-free matrix (m, T)."""

    def fit(self, X, y=None):
        """Learn n time-course components of X (m signals, T samples)."""
        X = check_signals(X, self.n_sources)
        if self.n_sources > X.shape[0]:
            raise DemixingInputError(
                f"{type(self).__name__} needs at least n_sources={self.n_sources} rows, "
                f"X has {X.shape[0]}"
            )
        Xc = X - X.mean(axis=1, keepdims=True)
        sources = self._sklearn_sources(Xc)
        sources /= np.maximum(np.linalg.norm(sources, axis=1, keepdims=True), 1e-300)
        weights = _least_squares_weights(Xc, sources)
        top = weights[np.argmax(np.abs(weights), axis=0), np.arange(weights.shape[1])]
        sign = np.where(top < 0, -1.0, 1.0)
        n = sources.shape[0]
        zero_delays = np.zeros((X.shape[0], n))
        self._finish_fit(X, sources * sign[:, None], weights * sign, zero_delays, np.ones(n, bool))
        return self

    def _fit_rows_centred(self, Xc):
        weights = _least_squares_weights(Xc, self.sources_)
        return weights, np.zeros_like(weights)


class PCADemixing(_InstantaneousDemixing):
    """Principal component analysis of the rows (scikit-learn ``PCA``, full SVD).

    Parameters
    ----------
    n_sources : int
        Number of principal components.

    Attributes
    ----------
    sources_ : ndarray, shape (n, T)
        The principal time courses, unit norm, in decreasing order of variance.
    weights_ : ndarray, shape (m, n)
    delays_ : ndarray, shape (m, n)
        Zeros.
    means_, periodic_, q_, explained_variance_
        As for :class:`AnechoicDemixing`.
    """

    def __init__(self, n_sources: int = 3):
        self.n_sources = n_sources

    def _sklearn_sources(self, Xc):
        pca = PCA(n_components=self.n_sources, svd_solver="full")
        return pca.fit_transform(Xc.T).T


class ICADemixing(_InstantaneousDemixing):
    """FastICA of the rows (scikit-learn ``FastICA``): temporally independent sources.

    The sources span the same subspace as the first n principal components, so Q
    equals that of :class:`PCADemixing` with the same n; the sources differ.

    Parameters
    ----------
    n_sources : int
    max_iter : int
    tol : float
    random_state : int or None
        Seed of FastICA's unmixing start.
    """

    def __init__(self, n_sources: int = 3, max_iter: int = 1000, tol: float = 1e-4,
                 random_state: int | None = None):
        self.n_sources = n_sources
        self.max_iter = max_iter
        self.tol = tol
        self.random_state = random_state

    def _sklearn_sources(self, Xc):
        ica = FastICA(
            n_components=self.n_sources,
            whiten="unit-variance",
            max_iter=self.max_iter,
            tol=self.tol,
            random_state=self.random_state,
        )
        # FastICA's "did not converge" warning is kept in ``converged_`` instead of being
        # printed for every fit: Q does not depend on it (the subspace is PCA's)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            sources = ica.fit_transform(Xc.T).T
        self.converged_ = bool(ica.n_iter_ < self.max_iter)
        return sources
