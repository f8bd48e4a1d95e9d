"""Mapping from primitive states to sources (thesis 4.6, 4.7).

Synthetic sources here: the tests need a known ground truth (the exact delayed
source s_j(t - tau)) to check the rotation H_ij and the learned f_j.
"""

import numpy as np
import pytest

from synergy_core.dynamics.mapping import (
    SourceRegressor,
    SynergyMapping,
    delay_angles,
    delay_transform,
    phase_plane_scaling,
)
from synergy_core.dynamics.primitives import limit_cycle, point_attractor_solution
from synergy_core.errors import SynergyError

T = 100


@pytest.fixture(scope="module")
def sources():
    """Three smooth periodic sources (6 harmonics) and one bell-shaped one-shot source."""
    rng = np.random.default_rng(3)
    t = np.arange(T) / T
    out = []
    for _ in range(3):
        s = sum(
            rng.normal() / k * np.cos(2 * np.pi * k * t + rng.uniform(0, 2 * np.pi))
            for k in range(1, 7)
        )
        out.append(s / np.linalg.norm(s))
    tt = np.linspace(0, 1, T)
    bump = np.sin(np.pi * tt) ** 2
    out.append(bump / np.linalg.norm(bump))
    return np.array(out)


@pytest.fixture(scope="module")
def mapping(sources):
    return SynergyMapping(zeta_ratio=0.05).fit(sources, np.array([True, True, True, False]))


def delayed(source, tau):
    """s(t - tau) on the T samples, by Fourier interpolation (circular)."""
    k = np.arange(T // 2 + 1)
    return np.fft.irfft(np.fft.rfft(source) * np.exp(-2j * np.pi * k * tau / T), T)


def test_sigma_makes_the_cycle_a_unit_circle_run_counter_clockwise():
    cyc = limit_cycle(0.5, 2.0, 3.0, 400)
    z = cyc @ phase_plane_scaling(cyc).T
    assert np.abs(z).max(axis=0) == pytest.approx([1.0, 1.0])
    theta = np.unwrap(np.arctan2(z[:, 1], z[:, 0]))
    assert np.all(np.diff(theta) > 0)
    assert theta[-1] - theta[0] == pytest.approx(2 * np.pi, abs=0.05)


def test_delay_transform_is_rotation_times_sigma():
    sigma = np.diag([0.5, -0.25])
    H = delay_transform(np.array([[25.0, 0.0]]), T, sigma)
    assert H.shape == (1, 2, 2, 2)
    np.testing.assert_allclose(H[0, 0], np.array([[0.0, 1.0], [-1.0, 0.0]]) @ sigma, atol=1e-15)
    np.testing.assert_allclose(H[0, 1], sigma)
    assert delay_angles(np.array(25.0), T) == pytest.approx(-np.pi / 2)


def test_vectorised_evaluator_equals_svr_predict(mapping):
    reg = mapping.periodic_regressor_
    rng = np.random.default_rng(0)
    X = rng.uniform(-1.3, 1.3, size=(500, 3, 2))
    ours = reg.predict(X)
    for j, svr in enumerate(reg.estimators_):
        ref = svr.predict(X[:, j]) * reg.scale_[j]
        np.testing.assert_allclose(ours[:, j], ref, rtol=0, atol=1e-9)
    one = mapping.one_shot_regressor_
    ell = rng.uniform(-1, 1, size=(300, 1, 1))
    ref = one.estimators_[0].predict(ell[:, 0]) * one.scale_[0]
    np.testing.assert_allclose(one.predict(ell)[:, 0], ref, rtol=0, atol=1e-9)


def test_mapping_reproduces_delayed_sources_on_the_limit_cycle(mapping, sources):
    cyc = limit_cycle(mapping.zeta_ratio, mapping.a, 1.0, T)
    z = np.broadcast_to(mapping.scaled_state(cyc, 1.0)[:, None, :], (T, 3, 2))
    taus = np.array([[0.0, 10.0, -20.0], [33.3, 0.5, 47.0]])  # (D = 2, n = 3)
    phi = np.broadcast_to(delay_angles(taus, T), (T, 2, 3))
    got = mapping.periodic_exact(z, phi)  # (T, D, n)
    for i in range(2):
        for j in range(3):
            want = delayed(sources[j], taus[i, j])
            err = np.abs(got[:, i, j] - want).max() / np.ptp(sources[j])
            assert err < 0.05, (i, j, err)


def test_speed_invariance_of_scaled_state(mapping):
    # the same limit-cycle shape at any omega0 when zeta / omega0 is fixed
    slow = limit_cycle(mapping.zeta_ratio * 1.0, mapping.a, 1.0, 50)
    fast = limit_cycle(mapping.zeta_ratio * 4.0, mapping.a, 4.0, 50)
    np.testing.assert_allclose(
        mapping.scaled_state(fast, 4.0), mapping.scaled_state(slow, 1.0), atol=1e-6
    )


def test_polar_table_error_is_small_over_occurring_states(mapping, sources):
    rng = np.random.default_rng(1)
    cyc = limit_cycle(mapping.zeta_ratio, mapping.a, 1.0, 257)
    z = mapping.scaled_state(cyc, 1.0) * rng.uniform(0.9, 1.1, size=(257, 1))
    z = np.broadcast_to(z[:, None, :], (257, 3, 2))
    phi = rng.uniform(-2 * np.pi, 2 * np.pi, size=(257, 5, 3))
    err = mapping.table_error(z, phi)
    assert err < 1e-3 * np.ptp(mapping.polar_table_)
    # a coarse table is measurably worse: the measurement sees the table size
    coarse = SynergyMapping(zeta_ratio=0.05, n_theta=16, n_r=3).fit(sources[:3])
    assert coarse.table_error(z, phi) > 10 * err


def test_one_shot_source_follows_the_point_attractor(mapping, sources):
    # the attractor solution over the trial, sampled like the source, maps onto it
    L = mapping.logit_max_
    u = 2.0 * L  # trial of unit duration from y = margin to 1 - margin
    t = np.linspace(0.0, 1.0, T)
    y = point_attractor_solution(t, u, t0=0.5)
    ell = mapping.logit(y)[:, None]
    np.testing.assert_allclose(ell[[0, -1], 0], [-1.0, 1.0], atol=1e-9)
    got = mapping.one_shot_exact(ell, np.zeros((T, 1, 1)))[:, 0, 0]
    assert np.abs(got - sources[3]).max() < 0.02 * np.ptp(sources[3])
    # a delay of 10 samples is a shift of the scaled logit
    shift = mapping.one_shot_shift(np.array(10.0))
    got = mapping.one_shot_exact(ell, np.full((T, 1, 1), shift))[:, 0, 0]
    want = np.interp(np.arange(T) - 10.0, np.arange(T), sources[3])
    assert np.abs(got - want).max() < 0.02 * np.ptp(sources[3])
    # table equals the exact evaluator closely, and both hold the end postures outside
    table = mapping.one_shot_table(ell, np.zeros((T, 1, 1)))[:, 0, 0]
    exact = mapping.one_shot_exact(ell, np.zeros((T, 1, 1)))[:, 0, 0]
    assert np.abs(table - exact).max() < 1e-4
    rest = mapping.one_shot_exact(np.array([[-1.0]]), np.zeros((1, 1, 1)))
    assert rest[0, 0, 0] == pytest.approx(got[0], abs=0.02 * np.ptp(sources[3]))


def test_bad_input_is_reported():
    with pytest.raises(SynergyError, match="NaN"):
        SourceRegressor().fit(np.zeros((10, 2)), np.full(10, np.nan))
    with pytest.raises(SynergyError, match=r"\(n, T\)"):
        SynergyMapping().fit(np.zeros(50))
    with pytest.raises(SynergyError, match="power of two"):
        SynergyMapping(n_theta=100).fit(np.random.default_rng(0).normal(size=(1, 20)))
    reg = SourceRegressor().fit(np.random.default_rng(0).normal(size=(20, 2)), np.arange(20.0))
    with pytest.raises(SynergyError, match="shape"):
        reg.predict(np.zeros((5, 2)))
