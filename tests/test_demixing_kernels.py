"""The faster anechoic steps equal their definitions; convergence is reported (DESIGN.md 2)."""

import numpy as np
import pytest
from sklearn.exceptions import ConvergenceWarning

from synergy_core.demixing import AnechoicDemixing
from synergy_core.demixing.delay_kernels import best_lag_pairs, newton_rows
from synergy_core.demixing.fourier_fit import alternate_periodic
from synergy_core.demixing.initialise import nmf_start
from synergy_core.demixing.learning import learning_data
from synergy_core.demixing.pairs import _cc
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
    done = AnechoicDemixing(n_sources=2, n_restarts=2, screen_iter=300, random_state=0).fit(X)
    assert done.converged_ and done.restart_converged_.all() and done.n_iter_ < 100
    # screened: only the best start goes on after 10 alternations; it is the one kept
    screened = AnechoicDemixing(n_sources=2, n_restarts=2, random_state=0).fit(X)
    kept = np.argmax(screened.restart_q_)
    assert screened.converged_ and screened.restart_converged_[kept]
    assert screened.q_ == pytest.approx(screened.restart_q_[kept], abs=1e-9)
    with pytest.warns(ConvergenceWarning, match="max_iter=1"):
        capped = AnechoicDemixing(n_sources=2, n_restarts=2, max_iter=1, random_state=0).fit(X)
    assert not capped.converged_ and not capped.restart_converged_.any()
    assert capped.restart_converged_.shape == (2,)


@pytest.fixture(scope="module")
def gait_rows():
    gait = learning_data("deepmimic", T=100).gait
    X = gait.X[gait.active]
    return X - X.mean(axis=1, keepdims=True)


@pytest.mark.parametrize("n_sources", [1, 3])
def test_fourier_alternation_equals_the_time_domain_one(gait_rows, n_sources):
    """Same start, same 12 alternations (a pair sweep included where n > 1): the
    Fourier-domain steps give the time-domain ones' sources, weights and residual."""
    periodic = np.ones(n_sources, bool)
    start = nmf_start(gait_rows, n_sources, periodic, 25.0, None, np.random.default_rng(0))
    est = AnechoicDemixing(n_sources, tol=1e-2)  # tol: converge early, then a pair sweep
    ref = est._alternate(gait_rows, *start, periodic, 25.0, 12)
    fast = alternate_periodic(gait_rows, *start, None, 12, 1e-2, 2)
    assert fast.n_iter == ref.n_iter and fast.converged == ref.converged
    assert fast.error == pytest.approx(ref.error, rel=1e-9)
    assert np.abs(fast.sources - ref.sources).max() < 1e-7
    assert np.abs(fast.weights - ref.weights).max() < 1e-6 * np.abs(ref.weights).max()
    moved = (fast.delays - ref.delays + 50) % 100 - 50
    assert np.abs(moved[np.abs(ref.weights) > 1e-3 * np.abs(ref.weights).max()]).max() < 1e-5


def test_compiled_pair_grid_equals_the_array_grid(gait_rows):
    """best_lag_pairs equals the (m, T, T) gain array and its argmax, bit for bit."""
    rng = np.random.default_rng(3)
    s_j, s_k = rng.normal(size=(2, 100))
    R = gait_rows[:40]
    ca, cb = _cc(R, s_j), _cc(R, s_k)
    rho = _cc(s_k[None], s_j)[0]
    Ej, Ek = float(s_j @ s_j), float(s_k @ s_k)
    det = np.maximum(Ej * Ek - rho**2, 1e-12 * Ej * Ek)
    d = (np.arange(100)[:, None] - np.arange(100)[None, :]) % 100
    A, B = ca[:, :, None], cb[:, None, :]
    gain = ((Ek * A**2 - 2 * rho[d] * A * B + Ej * B**2) / det[d]).reshape(40, -1)
    flat = np.argmax(gain, axis=1)
    a, b, top = best_lag_pairs(ca, cb, rho, Ej, Ek, det)
    np.testing.assert_array_equal(a * 100 + b, flat)
    np.testing.assert_array_equal(top, gain[np.arange(40), flat])
