"""Step 2b of the anechoic demixing (DESIGN.md 2): sources with weights and delays fixed.

Periodic sources, frequency by frequency: with A_ij(k) = w_ij exp(-1j omega_k tau_ij)
the spectra S(k) solve the complex least-squares problem X(k) = A(k) S(k), for all
harmonics k = 1..K at once (batched normal equations). k = 0 is left out (the rows
are mean free, so are the sources) and so is the Nyquist bin of an even T (a
sub-sample shift there is not real).

Non-periodic sources (linear shifts, zero padding): the exact least-squares problem
over the T samples of every row, solved by conjugate gradients on the normal
equations; each product costs one batch of FFTs over all rows.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.linalg import LinearOperator, cg

from synergy_core.demixing.shifts import padded_length, phasors


def max_harmonic(T: int, n_harmonics: int | None) -> int:
    """Highest harmonic fitted: ``n_harmonics`` or every harmonic below Nyquist."""
    top = (T - 1) // 2
    return top if n_harmonics is None else int(min(n_harmonics, top))


def periodic_sources(
    R: np.ndarray, weights: np.ndarray, delays: np.ndarray, n_harmonics: int | None = None
) -> np.ndarray:
    """Least-squares periodic sources, per frequency.

    Parameters
    ----------
    R : ndarray, shape (m, T)
        Mean-free rows minus the contribution of any non-periodic source.
    weights, delays : ndarray, shape (m, n)
        Weights and delays (samples) of the periodic sources.
    n_harmonics : int, optional
        Keep only harmonics 1..n_harmonics (smooth sources).

    Returns
    -------
    ndarray, shape (n, T)
    """
    T = R.shape[1]
    K = max_harmonic(T, n_harmonics)
    # A_ij(k) = w_ij exp(-1j omega_k tau_ij), omega_k = 2 pi k / T, k = 1..K
    A = np.moveaxis(weights[..., None] * phasors(delays, K + 1, T)[..., 1:], -1, 0)  # (K, m, n)
    Xk = np.fft.rfft(R, axis=1)[:, 1 : K + 1].T  # (K, m)
    AH = np.conj(np.swapaxes(A, 1, 2))  # (K, n, m)
    gram = AH @ A  # (K, n, n)
    ridge = 1e-10 * np.trace(gram, axis1=1, axis2=2).real[:, None, None] / A.shape[2]
    Sk = np.linalg.solve(gram + ridge * np.eye(A.shape[2]), (AH @ Xk[..., None]))[..., 0]
    spectrum = np.zeros((weights.shape[1], T // 2 + 1), complex)
    spectrum[:, 1 : K + 1] = Sk.T
    return np.fft.irfft(spectrum, n=T, axis=1)


def nonperiodic_sources(
    R: np.ndarray,
    weights: np.ndarray,
    delays: np.ndarray,
    start: np.ndarray,
    maxiter: int = 30,
    ridge: float = 1e-9,
) -> np.ndarray:
    """Least-squares non-periodic sources under linear shifts.

    Minimises sum_i ||r_i - sum_q w_iq s_q(t - tau_iq)||^2 over the T samples.

    Parameters
    ----------
    R : ndarray, shape (m, T)
        Mean-free rows minus the contribution of the periodic sources.
    weights, delays : ndarray, shape (m, q)
        Weights and delays (samples) of the non-periodic sources.
    start : ndarray, shape (q, T)
        Starting point of the conjugate-gradient iteration (the current sources).
    maxiter : int
        Conjugate-gradient iterations.
    ridge : float
        Relative Tikhonov term: source samples that no row sees go to zero.

    Returns
    -------
    ndarray, shape (q, T)
    """
    q, T = start.shape
    lam = ridge * float(np.sum(weights**2))
    L = padded_length(T)
    k = np.arange(L // 2 + 1)
    phase = np.exp(-2j * np.pi * k * delays[..., None] / L)  # (m, q, K): fixed during CG
    wphase = weights[..., None] * phase

    def forward(v):  # (q*T,) -> (m, T): sum_q w_iq s_q(t - tau_iq)
        V = np.fft.rfft(v.reshape(q, T), n=L, axis=1)
        return np.fft.irfft(np.einsum("iqk,qk->ik", wphase, V), n=L, axis=1)[:, :T]

    def adjoint(u):  # (m, T) -> (q*T,): sum_i w_iq u_i(t + tau_iq), cropped
        U = np.fft.rfft(u, n=L, axis=1)
        back = np.fft.irfft(np.einsum("iqk,ik->qk", np.conj(wphase), U), n=L, axis=1)
        return back[:, :T].ravel()

    normal = LinearOperator((q * T, q * T), matvec=lambda v: adjoint(forward(v)) + lam * v)
    solution, _ = cg(normal, adjoint(R), x0=start.ravel(), rtol=1e-10, maxiter=maxiter)
    return solution.reshape(q, T)
