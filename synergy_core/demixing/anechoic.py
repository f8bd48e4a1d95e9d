"""Anechoic demixing (Omlor-Giese, Fourier-domain form; DESIGN.md 2, thesis 3.3, 4.2).

    x_i(t) = m_i + sum_j w_ij s_j(t - tau_ij)                              (4.1)

Sources are shared by all rows; weights and delays belong to each row (a style and
degree of freedom). Periodic sources shift circularly; non-periodic sources shift
linearly within +-max_delay samples, zeros shifted in.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
from sklearn.exceptions import ConvergenceWarning

from synergy_core.demixing.base import DemixingBase
from synergy_core.demixing.delays import fit_delay_weight, refit_weights
from synergy_core.demixing.fourier_fit import Alternation, alternate_periodic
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
        Independent starts. Each runs ``screen_iter`` alternations; the one with the
        smallest residual then goes on (up to ``max_iter`` alternations in all) and is
        kept.
    init : {"nmf+pca", "nmf"}
        "nmf": every start from the NMF of the power spectra with random phases and
        delays (DESIGN.md 2, step 1). "nmf+pca": the first start from the leading
        principal components (zero delays), the others as "nmf".
    max_iter : int
        Largest number of alternations of the kept start (screening included).
    screen_iter : int
        Alternations of every start before all but the best are dropped; at least
        ``max_iter``: every start runs to the end.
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
        Whether the kept start reached the tolerance (False: it stopped at ``max_iter``,
        and ``fit`` warned with a :class:`~sklearn.exceptions.ConvergenceWarning`).
    restart_q_ : ndarray, shape (n_restarts,)
        Q reached by every start (a dropped start: Q after its screening).
    restart_converged_ : ndarray of bool, shape (n_restarts,)
        Whether each start reached the tolerance (a dropped start: during its screening).

    Notes
    -----
    The objective has local optima: the alternation and the pair search find the
    generating sources and delays of synthetic mixtures of one or two sources, but
    with three or more strongly overlapping sources and random signed weights they
    can stop well short of the generating model; compare ``restart_q_`` and use
    more restarts. The screening keeps the start that is best after ``screen_iter``
    alternations, which need not be the one that would end best: with many restarts,
    a longer screening (or ``screen_iter=max_iter``) is safer. The model is invariant to
    s_j(t - c), tau_ij - c; periodic sources are centred so that their weighted
    circular-mean delay is zero.
    """

    def __init__(
        self,
        n_sources: int = 3,
        periodic: bool | Sequence[bool] = True,
        max_delay: float | None = None,
        n_harmonics: int | None = None,
        n_restarts: int = 3,
        init: str = "nmf+pca",
        max_iter: int = 300,
        screen_iter: int = 10,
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
        self.screen_iter = screen_iter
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
        if min(int(self.n_restarts), int(self.max_iter), int(self.screen_iter)) < 1:
            raise DemixingInputError("n_restarts, max_iter and screen_iter must be >= 1")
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
        starts = [
            pca_start(Xc, self.n_sources)
            if r == 0 and self.init == "nmf+pca"
            else nmf_start(Xc, self.n_sources, periodic, max_delay, self.n_harmonics, rng)
            for r in range(int(self.n_restarts))
        ]
        screen = min(int(self.screen_iter), int(self.max_iter))
        runs = [self._run(Xc, start, periodic, max_delay, screen) for start in starts]
        kept = int(np.argmin([run.error for run in runs]))
        best = runs[kept]
        if not best.converged and best.n_iter < int(self.max_iter):
            more = self._run(Xc, (best.sources, best.weights, best.delays), periodic, max_delay,
                             int(self.max_iter) - best.n_iter)
            more.n_iter += best.n_iter
            best = runs[kept] = more
        sources, weights, delays = _canonical(best.sources, best.weights, best.delays, periodic)
        self._finish_fit(X, sources, weights, delays, periodic)
        self.n_iter_ = best.n_iter
        self.converged_ = bool(best.converged)
        self.restart_q_ = 1.0 - np.array([run.error for run in runs]) / np.linalg.norm(Xc)
        self.restart_converged_ = np.array([run.converged for run in runs], bool)
        if not self.converged_:
            warnings.warn(
                f"anechoic fit with {self.n_sources} sources stopped at max_iter={self.max_iter} "
                f"before the relative change of the residual fell below tol={self.tol}",
                ConvergenceWarning, stacklevel=2,
            )
        return self

    def _run(self, Xc, start, periodic, max_delay, max_iter: int) -> Alternation:
        """Up to ``max_iter`` alternations from ``start`` (sources, weights, delays):
        in the Fourier domain when every source is periodic, else in the time domain."""
        if periodic.all():
            return alternate_periodic(Xc, *start, self.n_harmonics, max_iter, self.tol,
                                      int(self.pair_sweeps))
        return self._alternate(Xc, *start, periodic, max_delay, max_iter)

    def _alternate(self, Xc, sources, weights, delays, periodic, max_delay, max_iter):
        """Alternate steps 2a-2c of DESIGN.md 2 until the residual stops improving
        (time domain, for models with non-periodic sources)."""
        sources, weights, delays = sources.copy(), weights.copy(), delays.copy()
        P, Q = np.flatnonzero(periodic), np.flatnonzero(~periodic)
        C = weights[:, :, None] * shifted_sources(sources, delays, periodic)  # (m, n, T)
        err_prev = np.linalg.norm(Xc - C.sum(axis=1))
        n_iter = escapes = 0
        converged = False
        while n_iter < max_iter:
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
        return Alternation(sources, weights, delays, err_prev, n_iter, converged)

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
