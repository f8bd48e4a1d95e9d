"""Small learned models on real DeepMimic gait for the synthesis tests.

SynergyModels are learned with the demixing estimators on the straight, turning
and running cycles (plus the punch trial for a one-shot source); one restart and
few iterations keep each fit to a second or two.
"""

from functools import cache

from synergy_core.body import gait
from synergy_core.demixing import AnechoicDemixing, PCADemixing
from synergy_core.demixing.datamatrix import StyleMatrix
from synergy_core.demixing.evaluation import fit_matrix
from synergy_core.demixing.model import SynergyModel
from synergy_core.io.datasets import load_dataset

GAIT_CLIPS = ("walker/0walk_forward", "walker/turn_left0", "humanoid3d_run")
ONE_SHOT_CLIP = "humanoid3d_punch"


@cache
def gait_cycles():
    """Cycle set of the gait clips, and the dataset."""
    d = load_dataset("deepmimic")
    return gait.cycle_set({c: d[c] for c in GAIT_CLIPS}), d


@cache
def gait_matrix() -> StyleMatrix:
    """Mean cycle per style (straight, turn-left, run)."""
    return StyleMatrix.from_cycle_set(gait_cycles()[0])


def _fit(estimator, matrix, method):
    cs, _ = gait_cycles()
    fit_matrix(estimator, matrix)
    return SynergyModel.from_estimator(
        estimator, matrix, cs.skeleton, method, {"dataset": "deepmimic", "clips": GAIT_CLIPS}
    )


@cache
def gait_model() -> SynergyModel:
    """Anechoic model with 3 periodic sources."""
    est = AnechoicDemixing(n_sources=3, n_restarts=1, max_iter=50, random_state=0)
    return _fit(est, gait_matrix(), "anechoic")


@cache
def pca_model(n_components: int) -> SynergyModel:
    """PCA model of the same gait matrix."""
    return _fit(PCADemixing(n_sources=n_components), gait_matrix(), "pca")


@cache
def one_shot_model() -> SynergyModel:
    """Gait styles plus the punch trial: 3 periodic sources and 1 one-shot source."""
    cs, d = gait_cycles()
    punch = d[ONE_SHOT_CLIP]
    trial = gait.one_shot_trial(punch, cs.T, labels=cs.dof_labels)
    matrix = gait_matrix().concat(
        StyleMatrix.from_trials({"punch": trial}, cs.dof_labels, {"punch": punch.duration})
    )
    est = AnechoicDemixing(
        n_sources=4, periodic=[True, True, True, False], n_restarts=1, max_iter=50, random_state=0
    )
    return _fit(est, matrix, "anechoic")
