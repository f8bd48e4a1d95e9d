"""Anechoic demixing (Omlor-Giese, Fourier-domain form; DESIGN.md 2, thesis 3.3, 4.2).

    x_i(t) = m_i + sum_j w_ij s_j(t - tau_ij)                              (4.1)

Sources are shared by all rows; weights and delays belong to each row (a style and
degree of freedom). Periodic sources shift circularly; non-periodic sources shift
linearly within +-max_delay samples, zeros shifted in.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from synergy_core.demixing.base import DemixingBase
from synergy_core.demixing.delays import fit_delay_weight, refit_weights
from synergy_core.demixing.initialise import nmf_start, pca_start
from synergy_core.demixing.pairs import pair_sweep
from synergy_core.demixing.shifts import circular_shift, shifted_sources
from synergy_core.demixing.sources import nonperiodic_sources, periodic_sources
from synergy_core.demixing.validation import DemixingInputError, check_n_sources, check_signals

INITS = ("nmf", "nmf+pca")


class AnechoicDemixing(DemixingBase):
    """Anechoic demixing estimator (scikit-learn contract).

    Parameters
    ----------
    n_sources : int
        Number of sources n >= 1.
    periodic : bool or sequence of bool, length n_sources
        Whether each source is periodic (circular shifts over the T samples) or
        non-periodic (linear shifts, zero padding). A combined model for gait plus
        one-shot movements is e.g. ``periodic=[True, True, True, False]``.
    max_delay : float, optional
        Largest |delay| of a non-periodic source, samples; default T / 4.
    n_harmonics : int, optional
        Keep only harmonics 1..n_harmonics of the periodic sources (smooth sources);
        default all below Nyquist.
    n_restarts : int
        Independent starts; the one with the smallest residual is kept.
    init : {"nmf+pca", "nmf"}
        "nmf": every start from the NMF of the power spectra with random phases and
        delays (DESIGN.md 2, step 1). "nmf+pca": the first start from the leading
        principal components (zero delays), the others as "nmf".
    max_iter : int
        Largest number of alternations per start.
    tol : float
        Stop when the relative change of ||X - O||_F falls below ``tol``.
    pair_sweeps : int
        When the alternation has converged, up to this many sweeps of the joint
        delay search over pairs of periodic sources (:mod:`~synergy_core.demixing.pairs`);
        where one improves the fit, the alternation goes on. 0: the plain alternation.
    random_state : int or None
        Seed of the random starts; the same seed gives identical results.

    Attributes
    ----------
    sources_ : ndarray, shape (n, T)
        Unit-norm sources.
    weights_, delays_ : ndarray, shape (m, n)
        Weights and delays (samples; periodic ones in [-T/2, T/2)).
    means_ : ndarray, shape (m,)
    periodic_ : ndarray of bool, shape (n,)
    q_, explained_variance_ : float
        Quality of the fit of the training matrix.
    n_iter_ : int
        Alternations of the kept start.
    converged_ : bool
        Whether the kept start reached the tolerance (False: it stopped at ``max_iter``).
    restart_q_ : ndarray, shape (n_restarts,)
        Q reached by every start.
    restart_converged_ : ndarray of bool, shape (n_restarts,)
        Whether each start reached the tolerance before ``max_iter``.

    Notes
    -----
    The objective has local optima: the alternation and the pair search find the
    generating sources and delays of synthetic mixtures of one or two sources, but
    with three or more strongly overlapping sources and random signed weights they
    can stop well short of the generating model; compare ``restart_q_`` and use
    more restarts. The model is invariant to s_j(t - c), tau_ij - c; periodic sources
    are centred so that their weighted circular-mean delay is zero.
    """

    def __init__(
        self,
        n_sources: int = 3,
        periodic: bool | Sequence[bool] = True,
        max_delay: float | None = None,
        n_harmonics: int | None = None,
        n_restarts: int = 3,
        init: str = "nmf+pca",
        max_iter: int = 100,
        tol: float = 1e-4,
        pair_sweeps: int = 2,
        random_state: int | None = None,
    ):
        self.n_sources = n_sources
        self.periodic = periodic
        self.max_delay = max_delay
        self.n_harmonics = n_harmonics
        self.n_restarts = n_restarts
        self.init = init
        self.max_iter = max_iter
        self.tol = tol
        self.pair_sweeps = pair_sweeps
        self.random_state = random_state

    # -- hyper-parameters -------------------------------------------------------------
    def _periodic_flags(self) -> np.ndarray:
        n = check_n_sources(self.n_sources)
        flags = np.asarray(self.periodic, bool)
        if flags.ndim == 0:
            flags = np.full(n, bool(flags))
        if flags.shape != (n,):
            raise DemixingInputError(
                f"periodic must be a bool or {n} bools (one per source), got {self.periodic!r}"
            )
        return flags

    def _max_delay(self, T: int) -> float:
        if self.max_delay is None:
            return T / 4
        if not 0 <= self.max_delay < T:
            raise DemixingInputError(f"max_delay must be in [0, T={T}), got {self.max_delay}")
        return float(self.max_delay)

    def _check_params(self) -> None:
        if self.init not in INITS:
            raise DemixingInputError(f"init must be one of {INITS}, got {self.init!r}")
        if int(self.n_restarts) < 1 or int(self.max_iter) < 1:
            raise DemixingInputError("n_restarts and max_iter must be >= 1")
        if self.n_harmonics is not None and int(self.n_harmonics) < 1:
            raise DemixingInputError(f"n_harmonics must be >= 1, got {self.n_harmonics}")

    # -- fitting ------------------------------------------------------------------------
    def fit(self, X, y=None) -> AnechoicDemixing:
        """Learn sources, weights and delays of X (m signals, T samples)."""
        self._check_params()
        periodic = self._periodic_flags()
        X = check_signals(X, self.n_sources)
        Xc = X - X.mean(axis=1, keepdims=True)
        T = X.shape[1]
        max_delay = self._max_delay(T)
        rng = np.random.default_rng(self.random_state)
        best, restart_q, restart_converged = None, [], []
        for r in range(int(self.n_restarts)):
            if r == 0 and self.init == "nmf+pca":
                start = pca_start(Xc, self.n_sources)
            else:
                start = nmf_start(Xc, self.n_sources, periodic, max_delay, self.n_harmonics, rng)
            result = self._alternate(Xc, *start, periodic, max_delay)
            restart_q.append(1.0 - result[3] / np.linalg.norm(Xc))
            restart_converged.append(result[5])
            if best is None or result[3] < best[3]:
                best = result
        sources, weights, delays, _, n_iter, converged = best
        sources, weights, delays = _canonical(sources, weights, delays, periodic)
        self._finish_fit(X, sources, weights, delays, periodic)
        self.n_iter_ = n_iter
        self.converged_ = bool(converged)
        self.restart_q_ = np.asarray(restart_q)
        self.restart_converged_ = np.asarray(restart_converged, bool)
        return self

    def _alternate(self, Xc, sources, weights, delays, periodic, max_delay):
        """Alternate steps 2a-2c of DESIGN.md 2 until the residual stops improving.

        Returns sources, weights, delays, residual norm, iterations, and whether the
        tolerance was reached (else the loop stopped at ``max_iter``).
        """
        sources, weights, delays = sources.copy(), weights.copy(), delays.copy()
        P, Q = np.flatnonzero(periodic), np.flatnonzero(~periodic)
        C = weights[:, :, None] * shifted_sources(sources, delays, periodic)  # (m, n, T)
        err_prev = np.linalg.norm(Xc - C.sum(axis=1))
        n_iter = escapes = 0
        converged = False
        while n_iter < int(self.max_iter):
            n_iter += 1
            _delay_weight_pass(Xc, sources, weights, delays, C, periodic, max_delay)
            if P.size:
                R = Xc - C[:, Q].sum(axis=1)
                sources[P] = periodic_sources(R, weights[:, P], delays[:, P], self.n_harmonics)
                C[:, P] = weights[:, P, None] * shifted_sources(
                    sources[P], delays[:, P], periodic[P]
                )
            if Q.size:
                R = Xc - C[:, P].sum(axis=1)
                sources[Q] = nonperiodic_sources(R, weights[:, Q], delays[:, Q], sources[Q])
                C[:, Q] = weights[:, Q, None] * shifted_sources(
                    sources[Q], delays[:, Q], periodic[Q]
                )
            norms = np.maximum(np.linalg.norm(sources, axis=1), 1e-300)
            sources /= norms[:, None]
            weights *= norms
            err = np.linalg.norm(Xc - C.sum(axis=1))
            converged = abs(err_prev - err) <= self.tol * err_prev
            err_prev = err
            if converged and escapes < int(self.pair_sweeps) and P.size > 1:
                escapes += 1
                if pair_sweep(Xc, sources, weights, delays, C, periodic):
                    err_prev = np.linalg.norm(Xc - C.sum(axis=1))
                    converged = False  # the alternation goes on from the better delays
                    continue
            if converged:
                break
        return sources, weights, delays, err_prev, n_iter, converged

    def _fit_rows_centred(self, Xc):
        """Delays and weights of new rows by alternating step 2a, then a joint weight fit."""
        m, n = Xc.shape[0], self.sources_.shape[0]
        weights, delays = np.zeros((m, n)), np.zeros((m, n))
        C = np.zeros((m, n, Xc.shape[1]))
        max_delay = self._max_delay(Xc.shape[1])
        err_prev = np.linalg.norm(Xc)
        escapes = 0
        for _ in range(int(self.max_iter)):
            _delay_weight_pass(Xc, self.sources_, weights, delays, C, self.periodic_, max_delay)
            err = np.linalg.norm(Xc - C.sum(axis=1))
            converged = abs(err_prev - err) <= self.tol * err_prev
            err_prev = err
            if converged and escapes < int(self.pair_sweeps) and self.periodic_.sum() > 1:
                escapes += 1
                if pair_sweep(Xc, self.sources_, weights, delays, C, self.periodic_):
                    err_prev = np.linalg.norm(Xc - C.sum(axis=1))
                    continue
            if converged:
                break
        weights = refit_weights(Xc, shifted_sources(self.sources_, delays, self.periodic_))
        return weights, delays


def _delay_weight_pass(Xc, sources, weights, delays, C, periodic, max_delay) -> None:
    """Step 2a for every source in turn, all rows at once; updates the arrays in place.

    ``C`` (m, n, T) holds the contribution w_ij s_j(t - tau_ij) of each source.
    """
    E = Xc - C.sum(axis=1)
    for j in range(sources.shape[0]):
        R = E + C[:, j]
        delays[:, j], weights[:, j], shifted = fit_delay_weight(
            R, sources[j], bool(periodic[j]), max_delay
        )
        C[:, j] = weights[:, j, None] * shifted
        E = R - C[:, j]


def _canonical(sources, weights, delays, periodic):
    """Fix the model's symmetries so that results are comparable.

    Periodic sources are shifted so that their weighted circular-mean delay is zero;
    every source is signed so that its largest weight is positive; sources are ordered
    by decreasing contribution within the periodic and the non-periodic group.
    """
    sources, weights, delays = sources.copy(), weights.copy(), delays.copy()
    T = sources.shape[1]
    P = np.flatnonzero(periodic)
    if P.size:
        angle = 2 * np.pi * delays[:, P] / T
        centre = np.angle(np.sum(weights[:, P] ** 2 * np.exp(1j * angle), axis=0)) * T / (2 * np.pi)
        sources[P] = circular_shift(sources[P], centre)
        delays[:, P] = (delays[:, P] - centre + T / 2) % T - T / 2
    top = weights[np.argmax(np.abs(weights), axis=0), np.arange(weights.shape[1])]
    sign = np.where(top < 0, -1.0, 1.0)
    sources *= sign[:, None]
    weights *= sign
    order = np.arange(sources.shape[0])
    energy = np.sum(weights**2, axis=0)
    for group in (P, np.flatnonzero(~np.asarray(periodic))):
        order[group] = group[np.argsort(-energy[group], kind="stable")]
    return sources[order], weights[:, order], delays[:, order]
