"""The alternation of DESIGN.md 2 (steps 2a-2c) for periodic sources, kept in the Fourier domain.

With periodic sources every quantity of the alternation lives on the harmonics
k = 1..K (omega_k = 2 pi k / T): the rows X_i(k), the sources S_j(k), the phase
factors P_ij(k) = exp(-1j omega_k tau_ij) and the contributions
C_ij(k) = w_ij P_ij(k) S_j(k). Step 2a needs one inverse FFT per source (the circular
cross-correlation over the integer lags) and the compiled Newton refinement; step 2b
is the per-frequency least squares X(k) = A(k) S(k) with A_ij(k) = w_ij P_ij(k); the
residual norm comes from Parseval,

    ||X - O||_F^2 = c + (2 / T) sum_i sum_{k=1..K} |X_i(k) - sum_j C_ij(k)|^2,

with c the energy of X outside the fitted harmonics (Nyquist, above K). No signal goes
back to the time domain except for the pair search (:mod:`.pairs`, run only where the
alternation has converged). The result equals the time-domain alternation of
:class:`~synergy_core.demixing.anechoic.AnechoicDemixing` up to rounding for
band-limited starting sources (a start's energy outside harmonics 1..K is dropped).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synergy_core.demixing.pairs import pair_sweep
from synergy_core.demixing.shifts import phasors
from synergy_core.demixing.sources import max_harmonic


@dataclass
class Alternation:
    """Where an alternation stopped: sources (n, T), weights and delays (m, n, samples),
    residual norm ||X - O||_F, alternations run, and whether the tolerance was reached."""

    sources: np.ndarray
    weights: np.ndarray
    delays: np.ndarray
    error: float
    n_iter: int
    converged: bool


class _State:
    """Spectra of one periodic fit: rows Xf (m, K), sources Sf (n, K), phase factors
    P (m, n, K) and contributions Cf (m, n, K) of the harmonics 1..K."""

    def __init__(self, Xc, sources, weights, delays, n_harmonics):
        self.T = Xc.shape[1]
        self.K = max_harmonic(self.T, n_harmonics)
        self.k = np.arange(1, self.K + 1)
        self.Xf = np.fft.rfft(Xc, axis=1)[:, 1 : self.K + 1]
        self.outside = max(float(np.sum(Xc**2)) - self._energy(self.Xf), 0.0)
        self.Sf = np.fft.rfft(sources, axis=1)[:, 1 : self.K + 1]
        self.weights, self.delays = weights.copy(), delays.copy()
        self.P = phasors(self.delays, self.K + 1, self.T)[..., 1:]
        self.contributions()

    def _energy(self, F) -> float:
        """(2 / T) sum |F|^2: the time-domain energy of harmonics 1..K (Parseval)."""
        return 2.0 * float(np.sum(F.real**2 + F.imag**2)) / self.T

    def contributions(self) -> None:
        self.Cf = self.weights[..., None] * self.P * self.Sf[None]
        self.E = self.Xf - self.Cf.sum(axis=1)

    def error(self) -> float:
        return float(np.sqrt(self.outside + self._energy(self.E)))

    def time_sources(self) -> np.ndarray:
        spectrum = np.zeros((self.Sf.shape[0], self.T // 2 + 1), complex)
        spectrum[:, 1 : self.K + 1] = self.Sf
        return np.fft.irfft(spectrum, n=self.T, axis=1)

    def delay_weight_pass(self) -> None:
        """Step 2a for every source in turn, all rows at once (as :func:`.delays.fit_delay_weight`:
        integer lag of the largest |cross-correlation|, Newton refinement, gain)."""
        from synergy_core.demixing.delay_kernels import newton_rows  # numba only when fitting

        T, K = self.T, self.K
        cross = np.zeros((self.Xf.shape[0], T // 2 + 1), complex)
        for j in range(self.Sf.shape[0]):
            R = self.E + self.Cf[:, j]
            S = self.Sf[j]
            RS = R * np.conj(S)
            cross[:, 1 : K + 1] = RS
            cc = np.fft.irfft(cross, n=T, axis=1)  # (m, T): <r_i, s_j(. - lag)> for every lag
            lag = np.argmax(cc * cc, axis=1).astype(float)
            used = np.flatnonzero(np.abs(S) > 1e-12 * np.abs(S).max())
            Z = np.ascontiguousarray((2.0 / T) * RS[:, used])
            tau, c = newton_rows(Z, self.k[used], T, lag, 4)
            tau = (tau + T / 2) % T - T / 2
            self.delays[:, j] = tau
            self.weights[:, j] = c / max(self._energy(S), 1e-300)
            self.P[:, j] = phasors(tau, K + 1, T)[:, 1:]
            self.Cf[:, j] = self.weights[:, j, None] * self.P[:, j] * S
            self.E = R - self.Cf[:, j]

    def source_pass(self) -> None:
        """Steps 2b and 2c: per-harmonic least squares for all sources, unit norms."""
        A = np.moveaxis(self.weights[..., None] * self.P, -1, 0)  # (K, m, n)
        AH = np.conj(np.swapaxes(A, 1, 2))
        gram = AH @ A
        n = A.shape[2]
        ridge = 1e-10 * np.trace(gram, axis1=1, axis2=2).real[:, None, None] / n
        Sk = np.linalg.solve(gram + ridge * np.eye(n), AH @ self.Xf.T[..., None])[..., 0]
        self.Sf = np.ascontiguousarray(Sk.T)
        norms = np.sqrt(2.0 * np.sum(self.Sf.real**2 + self.Sf.imag**2, axis=1) / self.T)
        norms = np.maximum(norms, 1e-300)
        self.Sf /= norms[:, None]
        self.weights *= norms
        self.contributions()

    def pair_sweep(self, Xc) -> bool:
        """The joint pair search of :func:`.pairs.pair_sweep` on the time-domain signals."""
        sources = self.time_sources()
        spectrum = np.zeros(self.Cf.shape[:2] + (self.T // 2 + 1,), complex)
        spectrum[..., 1 : self.K + 1] = self.Cf
        C = np.fft.irfft(spectrum, n=self.T, axis=-1)
        periodic = np.ones(sources.shape[0], bool)
        if not pair_sweep(Xc, sources, self.weights, self.delays, C, periodic):
            return False
        self.P = phasors(self.delays, self.K + 1, self.T)[..., 1:]
        self.contributions()
        return True


def alternate_periodic(
    Xc: np.ndarray,
    sources: np.ndarray,
    weights: np.ndarray,
    delays: np.ndarray,
    n_harmonics: int | None,
    max_iter: int,
    tol: float,
    pair_sweeps: int,
) -> Alternation:
    """Alternate steps 2a-2c of DESIGN.md 2 for periodic sources until the residual settles.

    Parameters
    ----------
    Xc : ndarray, shape (m, T)
        Mean-free rows.
    sources : ndarray, shape (n, T)
        Starting sources (unit norm; only harmonics 1..K are used).
    weights, delays : ndarray, shape (m, n)
        Starting weights and delays (samples).
    n_harmonics : int, optional
        Highest harmonic K of the sources; default every harmonic below Nyquist.
    max_iter : int
        Largest number of alternations.
    tol : float
        Stop when the relative change of ||X - O||_F falls below ``tol``.
    pair_sweeps : int
        Joint pair searches tried where the alternation has converged (:mod:`.pairs`).

    Returns
    -------
    Alternation
        Sources in the time domain. An alternation started again from its sources,
        weights and delays goes on where it stopped (to rounding; its count of pair
        sweeps starts again).
    """
    state = _State(Xc, sources, weights, delays, n_harmonics)
    err_prev = state.error()
    n_iter = escapes = 0
    converged = False
    while n_iter < max_iter:
        n_iter += 1
        state.delay_weight_pass()
        state.source_pass()
        err = state.error()
        converged = abs(err_prev - err) <= tol * err_prev
        err_prev = err
        if converged and escapes < pair_sweeps and state.Sf.shape[0] > 1:
            escapes += 1
            if state.pair_sweep(Xc):
                err_prev = state.error()
                converged = False  # the alternation goes on from the better delays
                continue
        if converged:
            break
    return Alternation(
        state.time_sources(), state.weights, state.delays, err_prev, n_iter, converged
    )
