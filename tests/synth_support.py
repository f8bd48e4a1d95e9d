"""Small learned models on real DeepMimic gait for the synthesis tests.

A 3-source anechoic model (plus one one-shot source fitted on the punch clip) is
learned with the demixing engineer's estimator on the straight, turning and running
cycles; one restart and few iterations keep it under a couple of seconds.
"""

from functools import cache
from types import SimpleNamespace

import numpy as np

from synergy_core import gait
from synergy_core.datasets import load_dataset
from synergy_core.demixing import AnechoicDemixing

GAIT_CLIPS = {
    "walker/0walk_forward": "straight",
    "walker/turn_left0": "turn-left",
    "humanoid3d_run": "run",
}
ONE_SHOT_CLIP = "humanoid3d_punch"


@cache
def gait_cycles():
    """Cycle set of the gait clips and the straight-walking mocap clip."""
    d = load_dataset("deepmimic")
    cs = gait.cycle_set({c: d[c] for c in GAIT_CLIPS})
    return cs, d


@cache
def gait_matrix():
    """(styles, mean cycles (S, T, D), kept DOF labels, periods (S,))."""
    cs, _ = gait_cycles()
    styles, means = cs.style_means()
    keep = np.ptp(means, axis=1).min(axis=0) > 1e-6
    labels = [lab for lab, k in zip(cs.dof_labels, keep, strict=True) if k]
    periods = np.array([cs.table.loc[cs.table["style"] == s, "period_s"].mean() for s in styles])
    return styles, means[:, :, keep], labels, periods


def _model(est, styles, labels, periods, periodic, method="anechoic"):
    S, D, n = len(styles), len(labels), est.sources_.shape[0]
    cs, _ = gait_cycles()
    model = SimpleNamespace(
        sources=est.sources_,
        periodic=np.asarray(periodic, bool),
        styles=list(styles),
        dof_labels=labels,
        means=est.means_.reshape(S, D),
        weights=est.weights_.reshape(S, D, n),
        delays=est.delays_.reshape(S, D, n),
        period_s=np.asarray(periods, float),
        skeleton=cs.skeleton,
        T=cs.T,
        method=method,
        provenance={},
    )
    model.style_index = model.styles.index
    return model


@cache
def gait_model():
    """Anechoic model with 3 periodic sources on straight, turn-left and run."""
    styles, means, labels, periods = gait_matrix()
    S, T, D = means.shape
    X = means.transpose(0, 2, 1).reshape(S * D, T)
    est = AnechoicDemixing(n_sources=3, n_restarts=1, max_iter=50, random_state=0).fit(X)
    return _model(est, styles, labels, periods, [True] * 3)


@cache
def one_shot_model():
    """Gait styles plus the punch trial, 3 periodic sources and 1 one-shot source."""
    styles, means, labels, periods = gait_matrix()
    cs, d = gait_cycles()
    punch = d[ONE_SHOT_CLIP]
    trial = gait.one_shot_trial(punch, cs.T, labels=labels)[None]
    X3 = np.concatenate([means, trial], axis=0)
    S, T, D = X3.shape
    X = X3.transpose(0, 2, 1).reshape(S * D, T)
    est = AnechoicDemixing(
        n_sources=4, periodic=[True, True, True, False], n_restarts=1, max_iter=50, random_state=0
    ).fit(X)
    return _model(est, [*styles, "punch"], labels, [*periods, punch.duration], [True] * 3 + [False])
