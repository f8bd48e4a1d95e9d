"""What every demixing estimator shares: the fitted mixture, fitting new rows, Q."""

from __future__ import annotations

from abc import ABCMeta, abstractmethod
from dataclasses import dataclass

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from synergy_core.demixing.quality import explained_variance, quality
from synergy_core.demixing.shifts import mix
from synergy_core.demixing.validation import DemixingInputError, check_signals


@dataclass(frozen=True)
class RowFit:
    """Rows fitted against fixed sources.

    Attributes
    ----------
    means : ndarray, shape (m,)
    weights : ndarray, shape (m, n)
    delays : ndarray, shape (m, n), samples
    reconstruction : ndarray, shape (m, T)
        m_i + sum_j w_ij s_j(t - tau_ij), eq. (4.1).
    q : float
        Q of the mean-free rows (DESIGN.md 2).
    explained_variance : float
    """

    means: np.ndarray
    weights: np.ndarray
    delays: np.ndarray
    reconstruction: np.ndarray
    q: float
    explained_variance: float


class DemixingBase(BaseEstimator, metaclass=ABCMeta):
    """Shared behaviour of :class:`AnechoicDemixing`, :class:`PCADemixing` and
    :class:`ICADemixing`.

    After ``fit(X)`` with X of shape (m signals, T samples) every estimator has
    ``sources_`` (n, T) of unit norm, ``weights_`` (m, n), ``delays_`` (m, n) in
    samples, ``periodic_`` (n,) bool, ``means_`` (m,), and ``q_`` and
    ``explained_variance_`` of the fitted matrix, with the convention
    x_i(t) = m_i + sum_j w_ij s_j(t - tau_ij) (eq. 4.1).
    """

    @abstractmethod
    def _fit_rows_centred(self, Xc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Weights (m, n) and delays (m, n) of mean-free rows against the fixed sources."""

    # -- shared ---------------------------------------------------------------------
    def _finish_fit(self, X: np.ndarray, sources, weights, delays, periodic) -> None:
        self.means_ = X.mean(axis=1)
        self.sources_ = sources
        self.weights_ = weights
        self.delays_ = delays
        self.periodic_ = np.asarray(periodic, bool)
        self.n_features_in_ = X.shape[1]
        Xc = X - self.means_[:, None]
        O = mix(sources, weights, delays, self.periodic_)
        self.q_ = quality(Xc, O)
        self.explained_variance_ = explained_variance(Xc, O)

    def fit_rows(self, X) -> RowFit:
        """Fit means, weights and delays of new rows with the sources fixed.

        This is how a new style (a new recording) is added to a learned model.

        Parameters
        ----------
        X : array_like, shape (m', T)
            New rows, same T as the fitted matrix.

        Returns
        -------
        RowFit
        """
        check_is_fitted(self, "sources_")
        X = check_signals(X)
        T = self.sources_.shape[1]
        if X.shape[1] != T:
            raise DemixingInputError(
                f"X has {X.shape[1]} samples per row but the sources have {T}"
            )
        means = X.mean(axis=1)
        Xc = X - means[:, None]
        weights, delays = self._fit_rows_centred(Xc)
        O = mix(self.sources_, weights, delays, self.periodic_)
        return RowFit(
            means, weights, delays, O + means[:, None], quality(Xc, O), explained_variance(Xc, O)
        )

    def transform(self, X) -> np.ndarray:
        """Weights and delays of rows fitted against the fixed sources.

        Parameters
        ----------
        X : array_like, shape (m', T)

        Returns
        -------
        ndarray, shape (m', 2 n)
            Weights in columns ``[:n]``, delays (samples) in columns ``[n:]``.
        """
        fit = self.fit_rows(X)
        return np.hstack([fit.weights, fit.delays])

    def inverse_transform(self, code, means=None) -> np.ndarray:
        """Rows from weights and delays: m_i + sum_j w_ij s_j(t - tau_ij) (eq. 4.1).

        Parameters
        ----------
        code : array_like, shape (m', 2 n)
            Output of :meth:`transform`.
        means : array_like, shape (m',), optional
            Row means to add (zero if omitted).

        Returns
        -------
        ndarray, shape (m', T)
        """
        check_is_fitted(self, "sources_")
        code = np.asarray(code, float)
        n = self.sources_.shape[0]
        if code.ndim != 2 or code.shape[1] != 2 * n:
            raise DemixingInputError(f"code must have shape (m, {2 * n}), got {code.shape}")
        out = mix(self.sources_, code[:, :n], code[:, n:], self.periodic_)
        return out if means is None else out + np.asarray(means, float)[:, None]

    def score(self, X, y=None) -> float:
        """Q = 1 - ||X - O||_F / ||X||_F of rows X fitted against the fixed sources."""
        return self.fit_rows(X).q

    def reconstruction(self) -> np.ndarray:
        """The fitted matrix as approximated by the model, shape (m, T)."""
        check_is_fitted(self, "sources_")
        return self.means_[:, None] + mix(
            self.sources_, self.weights_, self.delays_, self.periodic_
        )

    def delays_seconds(self, period_s) -> np.ndarray:
        """Delays in seconds, ``delays_ * period_s / T``.

        Parameters
        ----------
        period_s : float or array_like, shape (m,)
            Duration of the T samples of each row (e.g. the gait-cycle period), seconds.

        Returns
        -------
        ndarray, shape (m, n)
        """
        check_is_fitted(self, "sources_")
        period = np.asarray(period_s, float)
        period = period[:, None] if period.ndim == 1 else period
        return self.delays_ * period / self.sources_.shape[1]
