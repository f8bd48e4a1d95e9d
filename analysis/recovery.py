"""Parameter recovery, the honesty test (DESIGN.md 8).

Simulated observers with known parameters answer through the real session files
(``synergy experiment simulate``, :mod:`analysis.simulation`); the same code that
analyses a lab's data fits them, and we count how often the 95 % intervals hold the
truth and how often a null effect comes out significant:

- rating effects: the crossed mixed model's condition effects against the true
  effects on the 1..7 scale, ``E[R | c] - E[R | ref]`` of the observer
  (:func:`analysis.ratings.true_rating_means`); every data set draws new participant
  and stimulus effects (``--seed``, ``observer.stimulus_seed``);
- null: the same design with every condition mean equal; the omnibus Wald test of
  condition at alpha = 0.05;
- psychometric threshold and scale: psignifit's 95 % credible intervals of the pooled
  fit of each data set against ``a`` and ``b`` of ``[observer.choice]``;
- variances: REML estimates of the participant and stimulus variances with 95 %
  profile-likelihood intervals (:mod:`analysis.variance`) against the observer's
  variances of a participant's and a stimulus's expected rating on the 1..7 scale
  (:func:`analysis.ratings.true_rating_variances`; the model is fitted to the ratings,
  so its variances live on that scale, not on the latent one).
"""

from __future__ import annotations

import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

import numpy as np
import pandas as pd

from analysis import exclusions, ratings
from analysis.choices import choice_trials, fit_psychometric
from analysis.errors import AnalysisError
from analysis.io import load_sessions
from analysis.simulation import read_design, simulate_sessions
from analysis.variance import variance_intervals

DESIGNS = Path(__file__).parent / "designs"
RATING_DESIGN = DESIGNS / "recovery-rating.toml"
STAIRCASE_DESIGN = DESIGNS / "recovery-staircase.toml"
Simulator = Callable[..., Path]


def _interval(k: int, n: int) -> list[float]:
    from statsmodels.stats.proportion import proportion_confint

    lo, hi = proportion_confint(k, n, alpha=0.05, method="beta")
    return [round(float(lo), 4), round(float(hi), 4)]


def fit_rating_dataset(folder: Path, variances: bool = True) -> tuple[pd.DataFrame, float,
                                                                      pd.DataFrame | None]:
    """Fit one simulated rating data set.

    Returns
    -------
    effects : DataFrame
        ``term``, ``estimate``, ``ci_low``, ``ci_high``, ``truth``, ``covered``.
    p_condition : float
        p of the omnibus Wald test of condition.
    variances : DataFrame or None
        The same columns (+ ``loglik_gain``) for ``var(participant)`` and
        ``var(stimulus)``: REML estimates with 95 % profile-likelihood intervals
        (:func:`analysis.variance.variance_intervals`) against the observer's variances
        on the rating scale (:func:`analysis.ratings.true_rating_variances`); None
        unless ``variances``.
    """
    data, infos = load_sessions(folder, with_info=True)
    observer = infos[0].observer
    if not observer or "rating" not in observer:
        raise AnalysisError(f"{folder}: the sidecars hold no simulated rating observer")
    factor = observer["rating"]["factor"]
    rows = ratings.rating_table(exclusions.kept(exclusions.apply(data)), factor)
    fit = ratings.mixed_model(rows)
    table = ratings.mixed_table(fit, intervals=False)
    levels = [str(v) for v in rows["condition"].cat.categories]
    truth = ratings.true_rating_means(observer, levels)
    eff = table[table["term"].str.startswith("condition[")].copy()
    eff["truth"] = [truth[t[len("condition["):-1]] - truth[levels[0]] for t in eff["term"]]
    eff["covered"] = (eff["ci_low"] <= eff["truth"]) & (eff["truth"] <= eff["ci_high"])
    var = None
    if variances:
        true_var = ratings.true_rating_variances(observer, levels)
        var = variance_intervals(fit, ["var(participant)", "var(stimulus)"])
        var["truth"] = [true_var[t[len("var("):-1]] for t in var["term"]]
        var["covered"] = (var["ci_low"] <= var["truth"]) & (var["truth"] <= var["ci_high"])
    return eff[["term", "estimate", "ci_low", "ci_high", "truth", "covered"]], \
        ratings.condition_test(fit)[1], var


def _variance_summary(var: pd.DataFrame) -> dict:
    """Coverage (with Clopper-Pearson intervals), mean estimate and truth per variance."""
    out = {}
    for name in ("participant", "stimulus"):
        rows = var[var["term"] == f"var({name})"]
        k, n = int(rows["covered"].sum()), len(rows)
        out[f"coverage_{name}_variance"] = k / n
        out[f"coverage_{name}_variance_ci"] = _interval(k, n)
        out[f"variance_{name}_mean_estimate"] = round(float(rows["estimate"].mean()), 4)
        out[f"variance_{name}_true"] = round(float(rows["truth"].iloc[0]), 4)
    out["variance_intervals"] = "REML profile likelihood (chi2_1 0.95), rating scale"
    out["max_loglik_gain"] = round(float(var["loglik_gain"].max()), 6)
    return out


def fit_threshold_datasets(folder: Path, participants: int) -> pd.DataFrame:
    """Split one simulation into data sets of ``participants`` and fit each pooled."""
    data, infos = load_sessions(folder, with_info=True)
    choice = (infos[0].observer or {}).get("choice")
    intensity = infos[0].intensity()
    if not choice or intensity is None:
        raise AnalysisError(f"{folder}: no simulated forced-choice observer with an intensity")
    trials = choice_trials(exclusions.kept(exclusions.apply(data)))
    ids = sorted(trials["participant"].astype(str).unique())
    rows = []
    for i in range(len(ids) // participants):
        members = ids[i * participants:(i + 1) * participants]
        chunk = trials[trials["participant"].astype(str).isin(members)]
        x = pd.to_numeric(chunk[intensity]).to_numpy()
        fit = fit_psychometric(x, chunk["correct"].to_numpy(), choice.get("sigmoid", "logistic"))
        a, b = float(choice["threshold"]), float(choice["width"])
        rows.append({"dataset": i, "threshold": fit["threshold"], "ci_low": fit["ci_low"],
                     "ci_high": fit["ci_high"], "threshold_true": a,
                     "covered": fit["ci_low"] <= a <= fit["ci_high"], "b": fit["b"],
                     "b_ci_low": fit["b_ci_low"], "b_ci_high": fit["b_ci_high"], "b_true": b,
                     "b_covered": fit["b_ci_low"] <= b <= fit["b_ci_high"]})
    return pd.DataFrame(rows)


def run_recovery(datasets: int = 50, participants: int = 8, seed: int = 0,
                 out: str | Path | None = None, progress: TextIO | None = None,
                 simulate: Simulator = simulate_sessions,
                 rating_design: Path = RATING_DESIGN,
                 staircase_design: Path = STAIRCASE_DESIGN) -> dict:  # fmt: skip
    """Recover known parameters from ``datasets`` simulated data sets of each kind.

    Parameters
    ----------
    datasets : int
        Data sets per check (rating effects, null, threshold).
    participants : int
        Participants per data set.
    seed : int
        First simulation seed; data set i uses ``seed + i``.
    out : path-like, optional
        Keep the sessions and write ``recovery_ratings.csv``, ``recovery_threshold.csv``
        there (default: a temporary folder, removed).
    progress : file, optional
        Where to print one line per data set.
    simulate : callable
        ``simulate(design, out, participants, seed, overrides)`` writing session files
        (default: ``synergy experiment simulate``).

    Returns
    -------
    dict
        ``coverage_rating_effects``, ``coverage_threshold``, ``false_positive_rate``
        (fractions) with their 95 % Clopper-Pearson intervals (``*_ci``), the counts,
        ``coverage_b`` (psychometric scale), ``coverage_participant_variance`` and
        ``coverage_stimulus_variance`` (with ``*_ci``, mean estimates and truths),
        ``max_loglik_gain`` (how far the best statsmodels fit fell short of the REML
        maximum, at most) and the settings.
    """
    if datasets < 1 or participants < 2:
        raise AnalysisError("--datasets must be >= 1 and --participants >= 2")
    t0 = time.perf_counter()
    work = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="synergy-recovery-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        means = read_design(rating_design)["observer"]["rating"]["means"]
        null_means = {f"observer.rating.means.{k}": float(next(iter(means.values())))
                      for k in means}
        effects, p_null, variances = [], [], []
        for i in range(datasets):
            s = seed + i
            folder = simulate(rating_design, work / f"rating-{s}", participants, s,
                              {"observer.stimulus_seed": s})
            eff, _, var = fit_rating_dataset(folder)
            effects.append(eff.assign(dataset=i))
            variances.append(var.assign(dataset=i))
            folder = simulate(rating_design, work / f"null-{s}", participants, s,
                              {"observer.stimulus_seed": s, **null_means})
            p_null.append(fit_rating_dataset(folder, variances=False)[1])
            if progress is not None:
                print(f"rating data set {i + 1}/{datasets}: effects covered "
                      f"{int(eff['covered'].sum())}/{len(eff)}, variances covered "
                      f"{int(var['covered'].sum())}/{len(var)}, null p = {p_null[-1]:.3f}",
                      file=progress, flush=True)  # fmt: skip
        folder = simulate(staircase_design, work / "staircase", participants * datasets, seed, {})
        thresholds = fit_threshold_datasets(folder, participants)
        if progress is not None:
            print(f"threshold: {int(thresholds['covered'].sum())}/{len(thresholds)} covered",
                  file=progress, flush=True)
        eff = pd.concat(effects, ignore_index=True)
        var = pd.concat(variances, ignore_index=True)
        if out is not None:
            eff.to_csv(work / "recovery_ratings.csv", index=False)
            var.to_csv(work / "recovery_variances.csv", index=False)
            thresholds.to_csv(work / "recovery_threshold.csv", index=False)
    finally:
        if out is None:
            shutil.rmtree(work, ignore_errors=True)
    k_eff, n_eff = int(eff["covered"].sum()), len(eff)
    k_thr, n_thr = int(thresholds["covered"].sum()), len(thresholds)
    k_fp = int((np.asarray(p_null) < 0.05).sum())
    return {
        "coverage_rating_effects": k_eff / n_eff,
        "coverage_rating_effects_ci": _interval(k_eff, n_eff),
        "rating_intervals": n_eff,
        "coverage_threshold": k_thr / n_thr,
        "coverage_threshold_ci": _interval(k_thr, n_thr),
        "threshold_intervals": n_thr,
        "coverage_b": float(thresholds["b_covered"].mean()),
        "false_positive_rate": k_fp / len(p_null),
        "false_positive_rate_ci": _interval(k_fp, len(p_null)),
        "null_datasets": len(p_null),
        **_variance_summary(var),
        "datasets": datasets,
        "participants": participants,
        "seconds": round(time.perf_counter() - t0, 1),
    }
