"""Anechoic demixing on synthetic mixtures with known sources, weights and delays.

Synthetic data is right here: only it has a known ground truth.
"""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone

from synergy_core import AnechoicDemixing, ICADemixing, PCADemixing
from synergy_core.demixing import DemixingInputError
from synergy_core.demixing.shifts import circular_shift, linear_shift, mix

T = 100
t = np.arange(T)


def bump(centre: float, width: float, periodic: bool = True) -> np.ndarray:
    d = (t - centre + T / 2) % T - T / 2 if periodic else t - centre
    return np.exp(-0.5 * (d / width) ** 2)


def mixture(sources, periodic, m=60, max_delay=15.0, noise=0.01, seed=0):
    """Rows m_i + sum_j w_ij s_j(t - tau_ij) + white noise of ``noise`` x the signal RMS."""
    rng = np.random.default_rng(seed)
    n = sources.shape[0]
    weights = rng.uniform(0.5, 2.0, (m, n)) * rng.choice([-1.0, 1.0], (m, n))
    delays = rng.uniform(-max_delay, max_delay, (m, n))
    clean = mix(sources, weights, delays, periodic)
    X = clean + rng.normal(size=(m, 1)) + noise * clean.std() * rng.normal(size=clean.shape)
    return X, weights, delays


def unit(rows):
    rows = np.asarray(rows, float)
    rows = rows - rows.mean(axis=1, keepdims=True)
    return rows / np.linalg.norm(rows, axis=1, keepdims=True)


def match_source(estimated, true_source, periodic=True):
    """Best |correlation| of a true source with an estimated one under the model's
    symmetries (sign, permutation and, for periodic sources, a common time shift).

    Returns (|corr|, index of the estimated source, common shift c): s_hat(t) ~ +-s(t - c).
    """
    lags = np.arange(-T // 2, T // 2) if periodic else np.arange(-10, 11)
    best = (0.0, -1, 0)
    for i, s_hat in enumerate(estimated):
        shifted = (circular_shift if periodic else linear_shift)(true_source, lags.astype(float))
        corr = np.abs(unit(shifted) @ unit(s_hat[None])[0])
        k = int(np.argmax(corr))
        if corr[k] > best[0]:
            best = (float(corr[k]), i, int(lags[k]))
    return best


TWO_SOURCES = unit([bump(20, 8) - 0.7 * bump(55, 12), bump(30, 4) + 0.5 * bump(70, 6)])


def test_recovers_periodic_sources_and_delays():
    X, _, delays = mixture(TWO_SOURCES, [True, True])
    est = AnechoicDemixing(2, random_state=0).fit(X)
    assert est.q_ > 0.98
    used = set()
    for j, source in enumerate(TWO_SOURCES):
        corr, i, c = match_source(est.sources_, source)
        used.add(i)
        assert corr > 0.99
        # s_hat(t) = +-s(t - c), so tau_hat = tau - c
        error = (est.delays_[:, i] + c - delays[:, j] + T / 2) % T - T / 2
        assert np.max(np.abs(error)) < 1.0
    assert used == {0, 1}


def test_recovers_a_non_periodic_source_with_linear_shifts():
    source = unit([bump(40, 6, False) - 0.6 * bump(58, 8, False)])
    X, _, delays = mixture(source, [False], m=30, max_delay=10.0)
    est = AnechoicDemixing(1, periodic=False, max_delay=15, n_restarts=1, random_state=0).fit(X)
    corr, _, c = match_source(est.sources_, source[0], periodic=False)
    assert corr > 0.99
    assert np.max(np.abs(est.delays_[:, 0] + c - delays[:, 0])) < 1.0
    assert np.all(np.abs(est.delays_) <= 15)


def test_combined_periodic_and_non_periodic_sources():
    periodic_source = unit([bump(20, 8) - 0.7 * bump(55, 12)])
    one_shot = unit([bump(45, 5, False)])
    rng = np.random.default_rng(3)
    gait = mix(periodic_source, rng.normal(size=(20, 1)), rng.uniform(-10, 10, (20, 1)), [True])
    shot = mix(
        np.vstack([periodic_source, one_shot]),
        np.hstack([0.2 * rng.normal(size=(10, 1)), rng.uniform(1, 2, (10, 1))]),
        np.hstack([rng.uniform(-10, 10, (10, 1)), rng.uniform(-5, 5, (10, 1))]),
        [True, False],
    )
    X = np.vstack([gait, shot]) + 0.001 * rng.normal(size=(30, T))
    est = AnechoicDemixing(
        2, periodic=[True, False], max_delay=10, n_restarts=2, random_state=0
    ).fit(X)
    assert est.periodic_.tolist() == [True, False]
    assert est.q_ > 0.97
    O = est.reconstruction()
    shot_rows = slice(20, 30)
    Xc = X[shot_rows] - X[shot_rows].mean(axis=1, keepdims=True)
    assert 1 - np.linalg.norm(X[shot_rows] - O[shot_rows]) / np.linalg.norm(Xc) > 0.95
    # the one-shot source carries the one-shot rows, not the gait rows
    assert np.abs(est.weights_[20:, 1]).mean() > 5 * np.abs(est.weights_[:20, 1]).mean()


def test_same_random_state_same_result_and_clone():
    X, _, _ = mixture(TWO_SOURCES, [True, True], m=20, seed=4)
    a = AnechoicDemixing(2, n_restarts=2, random_state=7).fit(X)
    b = clone(a).fit(X)
    for name in ("sources_", "weights_", "delays_", "means_"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    c = AnechoicDemixing(2, n_restarts=2, init="nmf", random_state=8).fit(X)
    assert not np.array_equal(a.restart_q_, c.restart_q_)


def test_fit_rows_transform_inverse_and_score_with_fixed_sources():
    X, _, _ = mixture(TWO_SOURCES, [True, True], m=40, seed=5)
    est = AnechoicDemixing(2, random_state=0).fit(X[:30])
    new = X[30:]
    fit = est.fit_rows(new)
    assert fit.weights.shape == (10, 2) and fit.delays.shape == (10, 2)
    assert fit.q > 0.95
    assert est.score(new) == pytest.approx(fit.q)
    code = est.transform(new)
    np.testing.assert_allclose(est.inverse_transform(code, fit.means), fit.reconstruction)
    np.testing.assert_allclose(est.reconstruction(), est.inverse_transform(
        np.hstack([est.weights_, est.delays_]), est.means_))
    seconds = est.delays_seconds(2.0)
    np.testing.assert_allclose(seconds, est.delays_ * 2.0 / T)


def test_anechoic_beats_instantaneous_mixtures_on_delayed_data():
    X, _, _ = mixture(TWO_SOURCES, [True, True], seed=6)
    anechoic = AnechoicDemixing(2, random_state=0).fit(X)
    pca = PCADemixing(2).fit(X)
    ica = ICADemixing(2, random_state=0).fit(X)
    assert anechoic.q_ > pca.q_ + 0.1
    assert ica.q_ == pytest.approx(pca.q_, abs=1e-6)  # same subspace
    assert np.all(pca.delays_ == 0) and pca.sources_.shape == (2, T)
    np.testing.assert_allclose(np.linalg.norm(pca.sources_, axis=1), 1.0)
    assert pca.explained_variance_ == pytest.approx(1 - (1 - pca.q_) ** 2)


@pytest.mark.parametrize(
    "X, n, message",
    [
        (np.full((4, 50), np.nan), 2, "NaN"),
        (np.vstack([np.sin(t[:50]), np.ones(50)]), 1, "constant rows"),
        (np.random.default_rng(0).normal(size=(5, 4)), 2, "too few"),
        (np.random.default_rng(0).normal(size=(5, 40)), 0, "n_sources must be >= 1"),
        (np.zeros(10), 1, "2-D"),
    ],
)
@pytest.mark.parametrize("cls", [AnechoicDemixing, PCADemixing, ICADemixing])
def test_bad_input_names_the_problem(cls, X, n, message):
    with pytest.raises(DemixingInputError, match=message):
        cls(n).fit(X)


def test_bad_hyper_parameters():
    X = np.random.default_rng(0).normal(size=(6, 40))
    with pytest.raises(DemixingInputError, match="periodic"):
        AnechoicDemixing(2, periodic=[True]).fit(X)
    with pytest.raises(DemixingInputError, match="max_delay"):
        AnechoicDemixing(1, periodic=False, max_delay=50).fit(X)
    with pytest.raises(DemixingInputError, match="samples per row"):
        AnechoicDemixing(1, random_state=0).fit(X).fit_rows(X[:, :30])
