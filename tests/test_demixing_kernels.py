"""The faster anechoic steps equal their definitions; convergence is reported (DESIGN.md 2)."""

import numpy as np

from synergy_core.demixing import AnechoicDemixing
from synergy_core.demixing.delay_kernels import newton_rows
from synergy_core.demixing.shifts import circular_shift, phasors


def newton_reference(Z, omega, tau, n_steps=4):
    """The Newton refinement of the delays as arrays, one complex exponential per term."""

    def derivatives(t):
        e = Z * np.exp(1j * omega * t[:, None])
        return e.real.sum(1), -(e.imag @ omega), -(e.real @ omega**2)

    c, d1, d2 = derivatives(tau)
    start = tau.copy()
    for _ in range(n_steps):
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.nan_to_num(np.where(c * d2 < 0, -d1 / d2, 0.0))
        if np.abs(step).max() < 1e-7:
            break
        candidate = np.clip(tau + step, start - 1.0, start + 1.0)
        new = derivatives(candidate)
        better = np.abs(new[0]) >= np.abs(c)
        tau = np.where(better, candidate, tau)
        c, d1, d2 = (np.where(better, n, o) for n, o in zip(new, (c, d1, d2), strict=True))
    return tau, c


def test_phasors_equal_complex_exponentials():
    tau = np.random.default_rng(0).uniform(-60, 60, (7, 3))
    k = np.arange(101)
    expected = np.exp(-2j * np.pi * k * tau[..., None] / 200)
    assert np.abs(phasors(tau, 101, 200) - expected).max() < 1e-12


def test_compiled_newton_equals_array_newton():
    rng = np.random.default_rng(1)
    T = 100
    t = np.arange(T)
    s = np.sin(2 * np.pi * t / T) + 0.4 * np.cos(6 * np.pi * t / T + 0.3)
    true = rng.uniform(-30, 30, 40)
    R = rng.normal(1.0, 0.3, (40, 1)) * circular_shift(s, true) + rng.normal(0, 0.05, (40, T))
    S = np.fft.rfft(s)
    k = np.flatnonzero(np.abs(S) > 1e-12 * np.abs(S).max())
    a = np.where((k == 0) | (k == T // 2), 1.0, 2.0)
    Z = a * np.fft.rfft(R, axis=1)[:, k] * np.conj(S[k]) / T
    start = np.round(true) + rng.integers(-1, 2, 40)
    tau, c = newton_rows(Z, k, T, start.astype(float), 4)
    tau_ref, c_ref = newton_reference(Z, 2 * np.pi * k / T, start.astype(float))
    assert np.allclose(tau, tau_ref, atol=1e-10) and np.allclose(c, c_ref, atol=1e-10)
    # the refinement moves towards the sub-sample delays
    assert np.median(np.abs(tau - true)) < 0.5 * np.median(np.abs(start - true))


def test_convergence_is_reported_per_start():
    rng = np.random.default_rng(2)
    t = np.arange(64)
    sources = np.stack([np.sin(2 * np.pi * t / 64), np.cos(4 * np.pi * t / 64)])
    weights = rng.normal(size=(12, 2))
    delays = rng.uniform(-8, 8, (12, 2))
    X = np.einsum("ij,ijt->it", weights, circular_shift(sources[None], delays))
    done = AnechoicDemixing(n_sources=2, n_restarts=2, random_state=0).fit(X)
    assert done.converged_ and done.restart_converged_.all() and done.n_iter_ < 100
    capped = AnechoicDemixing(n_sources=2, n_restarts=2, max_iter=1, random_state=0).fit(X)
    assert not capped.converged_ and not capped.restart_converged_.any()
    assert capped.restart_converged_.shape == (2,)
