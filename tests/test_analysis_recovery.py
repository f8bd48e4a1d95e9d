"""Parameter recovery through the real session files (`synergy experiment simulate`), at
a size CI affords; the full 50-data-set run is `synergy analyze recovery --datasets 50`
(README). Power by simulation on the same design."""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.power import power_analysis
from analysis.recovery import RATING_DESIGN, run_recovery


def test_recovery_small(tmp_path):
    res = run_recovery(datasets=6, participants=6, seed=100, out=tmp_path)
    assert res["rating_intervals"] == 18 and res["threshold_intervals"] == 6
    assert res["null_datasets"] == 6
    eff = pd.read_csv(tmp_path / "recovery_ratings.csv")
    # the intervals have the right width: standardised errors spread like N(0, 1)
    # (intervals half as wide would give an SD near 2, twice as wide near 0.5)
    z = (eff["estimate"] - eff["truth"]) / ((eff["ci_high"] - eff["ci_low"]) / (2 * 1.96))
    assert 0.6 < z.std() < 1.6 and abs(z.mean()) < 0.8
    assert res["coverage_rating_effects"] >= 14 / 18
    assert res["coverage_threshold"] >= 4 / 6
    assert res["false_positive_rate"] <= 2 / 6
    # variances: profile-likelihood intervals against the rating-scale truth, every fit
    # at the REML maximum (statsmodels' default optimiser left the stimulus variance at
    # twice the truth on average)
    assert res["coverage_participant_variance"] >= 4 / 6
    assert res["coverage_stimulus_variance"] >= 4 / 6
    assert res["max_loglik_gain"] < 1e-3
    var = pd.read_csv(tmp_path / "recovery_variances.csv")
    assert len(var) == 12 and (var["ci_low"] <= var["estimate"]).all()
    stim = var[var["term"] == "var(stimulus)"]
    assert abs(stim["estimate"].mean() - res["variance_stimulus_true"]) < 0.05
    thr = pd.read_csv(tmp_path / "recovery_threshold.csv")
    assert np.all(thr["threshold_true"] == 0.5) and abs(thr["threshold"].mean() - 0.5) < 0.08
    # the sessions were written by the sessions' own command and are kept in `out`
    assert len(list(tmp_path.glob("rating-*/sub-sim001/ses-1/beh/*_beh.tsv"))) == 6


def test_power_rating():
    res = power_analysis(RATING_DESIGN, -1.5, [6], reps=3, contrast="original,pca")
    assert res["kind"] == "rating" and res["curve"][0]["participants"] == 6
    assert res["curve"][0]["power"] == 1.0 and res["participants_needed"] == 6
    assert "6 participants give 80% power" in res["answer"]
