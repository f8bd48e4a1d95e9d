"""Anechoic demixing against PCA on the real DeepMimic gait cycles."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from synergy_core import AnechoicDemixing, PCADemixing, SynergyModel
from synergy_core.demixing.evaluation import compare, fit_matrix, row_residual
from synergy_core.demixing.learning import DEEPMIMIC_GAIT, learning_data


@pytest.fixture(scope="module")
def deepmimic_data():
    return learning_data("deepmimic", T=100)


def test_gait_matrix_rows_are_style_by_dof(deepmimic_data):
    gait = deepmimic_data.gait
    assert gait.styles == list(DEEPMIMIC_GAIT)
    S, T, D = gait.trials.shape
    assert gait.X.shape == (S * D, T) and T == 100
    np.testing.assert_array_equal(gait.X[D + 2], gait.trials[1, :, 2])
    assert gait.row_labels[D + 2] == f"{DEEPMIMIC_GAIT[1]}/{gait.dof_labels[2]}"
    assert np.all((gait.period_s > 0.5) & (gait.period_s < 1.5))
    assert deepmimic_data.one_shot.styles == ["humanoid3d_punch", "humanoid3d_kick"]


@pytest.fixture(scope="module")
def anechoic3(deepmimic_data):
    return fit_matrix(AnechoicDemixing(3, random_state=0), deepmimic_data.gait)


def test_three_anechoic_sources_match_six_principal_components(deepmimic_data, anechoic3):
    pca6 = fit_matrix(PCADemixing(6), deepmimic_data.gait)
    pca3 = fit_matrix(PCADemixing(3), deepmimic_data.gait)
    assert anechoic3.q_ >= pca6.q_  # the thesis's "about half as many sources"
    assert anechoic3.q_ > pca3.q_ + 0.1


def test_three_source_fit_converges_and_is_no_worse_than_before(anechoic3):
    """The default fit (3 starts, random_state=0) reaches the tolerance, and its Q is not
    below the 0.908612 of the code before the Fourier-domain alternation and the
    screening of starts (commit 3009757; it stopped there at max_iter=100)."""
    assert anechoic3.converged_ and anechoic3.n_iter_ < anechoic3.max_iter
    assert anechoic3.q_ >= 0.908612
    assert anechoic3.q_ == pytest.approx(anechoic3.restart_q_.max(), abs=1e-9)


def test_a_left_out_style_is_fitted_with_the_sources_fixed(deepmimic_data):
    gait = deepmimic_data.gait
    train = gait.subset([s for s in gait.styles if s != "walker/turn_left1"])
    held = gait.subset(["walker/turn_left1"])
    anechoic = fit_matrix(AnechoicDemixing(3, n_restarts=1, random_state=0), train)
    pca = fit_matrix(PCADemixing(3), train)
    q_anechoic = row_residual(anechoic, held).q
    assert q_anechoic > 0.8
    assert q_anechoic > row_residual(pca, held).q


def test_model_from_the_fit_reconstructs_every_style(deepmimic_data, anechoic3, tmp_path):
    gait = deepmimic_data.gait
    model = SynergyModel.from_estimator(
        anechoic3, gait, deepmimic_data.skeleton, "anechoic", {"dataset": "deepmimic"}
    )
    assert model.weights.shape == (7, len(gait.dof_labels), 3)
    assert np.all(np.abs(model.delays) <= 50)
    model.save(tmp_path / "anechoic")
    loaded = SynergyModel.load(tmp_path / "anechoic")
    X = gait.X
    O = np.concatenate([loaded.reconstruct(s).T for s in loaded.styles])
    Xc = X - X.mean(axis=1, keepdims=True)
    q = 1 - np.linalg.norm(X - O) / np.linalg.norm(Xc)
    # corrected delays and re-fitted weights keep the fit close to the estimator's
    assert q > anechoic3.q_ - 0.02
    assert model.provenance["q_model"] == pytest.approx(q)


def test_comparison_is_the_same_in_parallel_processes(deepmimic_data):
    """The (method, n) cells are independent: 2 processes give the serial table."""
    gait = deepmimic_data.gait.subset(deepmimic_data.gait.styles[:4])
    kwargs = dict(n_range=[1, 2], methods=["anechoic", "pca"], heldout_style=True, n_restarts=1)
    serial = compare(gait, processes=1, **kwargs)
    parallel = compare(gait, processes=2, **kwargs)
    pd.testing.assert_frame_equal(serial, parallel)
    assert len(serial) == 2 * 2 * 2
