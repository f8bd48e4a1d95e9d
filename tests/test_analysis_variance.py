"""Variance components of the crossed rating model: the REML fit reaches the maximum
(statsmodels' default optimiser stalls on these designs), the profile-likelihood
intervals (analysis/variance.py), and the observer's variances on the rating scale."""

from __future__ import annotations

import numpy as np

from analysis import exclusions, ratings
from analysis.io import load_sessions
from analysis.recovery import RATING_DESIGN
from analysis.simulation import read_design, simulate_sessions
from analysis.variance import CHI2_95, CrossedReml, crossed_reml, variance_intervals


def test_reml_matches_anova_in_a_balanced_one_way_design():
    # balanced one-way random effects: REML = the ANOVA estimators when MSB > MSW
    rng = np.random.default_rng(3)
    groups, per = 12, 5
    g = np.repeat(np.arange(groups), per)
    y = 2.0 + rng.normal(0, 0.8, groups)[g] + rng.normal(0, 1.0, groups * per)
    Z = np.eye(groups)[g]
    reml = CrossedReml(y, np.ones((len(y), 1)), [Z])
    means = np.bincount(g, y) / per
    msw = ((y - means[g]) ** 2).sum() / (groups * (per - 1))
    msb = per * ((means - y.mean()) ** 2).sum() / (groups - 1)
    _, v = reml.maximise(np.array([1.0, 1.0]))
    assert msb > msw
    np.testing.assert_allclose(v, [(msb - msw) / per, msw], rtol=1e-4)


def test_mixed_model_reaches_the_reml_maximum(tmp_path):
    # seed 23: statsmodels' default fit stopped at l_R 14.4 below the maximum with a
    # stimulus variance of 1.52 (truth 0.084); the kept fit is the maximum
    folder = simulate_sessions(RATING_DESIGN, tmp_path / "r", 8, 23,
                               {"observer.stimulus_seed": 23})  # fmt: skip
    rows = ratings.rating_table(exclusions.kept(exclusions.apply(load_sessions(folder))),
                                "source")  # fmt: skip
    fit = ratings.mixed_model(rows)
    reml = crossed_reml(fit)
    vhat = np.append(fit.vcomp, fit.scale)
    assert abs(reml.loglik(vhat) - fit.llf) < 1e-6  # the same likelihood as statsmodels
    var = variance_intervals(fit).set_index("term")
    assert (var["loglik_gain"] < 1e-3).all()
    assert var.loc["var(stimulus)", "estimate"] < 0.3
    lmax = reml.loglik(var["estimate"].to_numpy())
    for k, term in enumerate(var.index):
        row = var.loc[term]
        assert row["ci_low"] <= row["estimate"] < row["ci_high"]
        ends = [row["ci_high"]] + ([row["ci_low"]] if row["ci_low"] > 0 else [])
        for end in ends:  # the interval ends are where the LR statistic reaches 3.84
            lp = reml.maximise(var["estimate"].to_numpy(), fixed=k, value=end)[0]
            assert abs(2 * (lmax - lp) - CHI2_95) < 0.02
    table = ratings.mixed_table(fit).set_index("term")
    assert table.loc["var(stimulus)", "ci_high"] == var.loc["var(stimulus)", "ci_high"]


def test_true_rating_variances_match_the_observer_model():
    # a configuration where the 1..7 scale squeezes the latent effects (ceiling, floor)
    observer = read_design(RATING_DESIGN)["observer"]
    r = observer["rating"]
    r.update(means={"original": 6.8, "offline": 6.0, "online": 3.0, "pca": 1.2},
             sd_participant=0.7, sd_stimulus=0.8, sd_noise=0.9)
    levels = list(r["means"])
    truth = ratings.true_rating_variances(observer, levels)
    assert truth["stimulus"] < 0.8 * r["sd_stimulus"] ** 2
    rng = np.random.default_rng(0)
    cuts = np.asarray(r["cutpoints"])
    n_out, n_in = 3000, 1000

    def rating(latent):
        return 1 + np.searchsorted(cuts, latent)

    stim = []
    for lv in levels:  # Monte Carlo: each stimulus's mean rating over participants x noise
        v = rng.normal(0, r["sd_stimulus"], (n_out, 1))
        rest = rng.normal(0, np.hypot(r["sd_participant"], r["sd_noise"]), (n_out, n_in))
        rt = rating(r["means"][lv] + v + rest)
        stim.append(rt.mean(1).var() - rt.var(1).mean() / n_in)
    u = rng.normal(0, r["sd_participant"], (n_out, 1))
    per = [rating(r["means"][lv] + u + rng.normal(0, np.hypot(r["sd_stimulus"], r["sd_noise"]),
                                                   (n_out, n_in))) for lv in levels]  # fmt: skip
    mean_u = np.mean([p.mean(1) for p in per], axis=0)
    within = np.mean([p.var(1) for p in per], axis=0).mean() / (n_in * len(levels))
    np.testing.assert_allclose(np.mean(stim), truth["stimulus"], atol=0.01)
    np.testing.assert_allclose(mean_u.var() - within, truth["participant"], atol=0.02)
