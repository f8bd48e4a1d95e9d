"""Ratings (1..N, N = 7 by default): summaries, crossed mixed model, ordinal model, contrasts.

DESIGN.md 8: the linear mixed model ``rating ~ condition + (1 | participant) +
(1 | stimulus)`` with crossed random effects (statsmodels MixedLM with one group and
variance components, ``vc_formula``), the cumulative-logit model
``P(R <= j) = logistic(theta_j - x beta)`` (statsmodels OrderedModel) as the check
that conclusions do not hang on treating 1..7 as interval data, and pairwise contrasts
between conditions with Holm's correction and Hedges' g (pingouin).
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
from scipy import stats

from analysis.errors import AnalysisError

#: Columns of every model table (``models.csv``).
MODEL_COLUMNS = ["model", "term", "estimate", "se", "ci_low", "ci_high", "p"]
#: scipy optimisers tried by :func:`mixed_model` (the best converged REML fit is kept).
OPTIMISERS = ("lbfgs", "powell")


def rating_table(data: pd.DataFrame, factor: str) -> pd.DataFrame:
    """Rating trials with a numeric ``rating`` and a ``condition`` column.

    Raises
    ------
    AnalysisError
        No rating trials, ratings outside 1..7, an unknown factor or one with fewer
        than two levels present.
    """
    rows = data[data["response_kind"] == "rating"].copy()
    if rows.empty:
        raise AnalysisError("no rating trials in these sessions")
    if factor not in rows.columns:
        raise AnalysisError(f"--factor: {factor!r} is not a column of the sessions")
    rows["rating"] = pd.to_numeric(rows["response"], errors="coerce")
    top = rows["scale_points"] if "scale_points" in rows else pd.Series(7, index=rows.index)
    bad = rows["response"].notna() & (rows["rating"].isna() | (rows["rating"] < 1)
                                      | (rows["rating"] > top))  # fmt: skip
    if bad.any():
        r = rows[bad].iloc[0]
        raise AnalysisError(
            f"{r['source_file']}: trial {int(r['trial'])} has rating {r['response']!r}; "
            f"expected 1..{int(top[bad].iloc[0])}"
        )
    rows = rows.dropna(subset=["rating"])
    present = rows[factor].astype("category").cat.remove_unused_categories()
    if len(present.cat.categories) < 2:
        levels = list(present.cat.categories)
        raise AnalysisError(
            f"factor {factor!r} has one level ({', '.join(map(str, levels)) or 'none'}) "
            "among the analysed trials: there is nothing to compare"
        )
    rows["condition"] = present
    k = len(present.cat.categories)
    if len(rows) < 2 * k:
        raise AnalysisError(
            f"only {len(rows)} rating trials (after exclusions) for {k} conditions: too few "
            "to model; see the exclusion rules (--max-dropped, --rt-min, --rt-max)"
        )
    return rows


def summarise(rows: pd.DataFrame, n_boot: int = 2000, seed: int = 0) -> pd.DataFrame:
    """Per-condition mean rating with a 95 % bootstrap interval over participants.

    The interval is the BCa bootstrap (scipy.stats.bootstrap) of the mean of the
    participants' condition means, so it reflects between-participant variation; with
    a single participant it is the bootstrap over that participant's trials.

    Returns
    -------
    DataFrame
        ``condition``, ``n`` (trials), ``mean`` (of the trials), ``ci_low``, ``ci_high``,
        ``n_participants``.
    """
    out = []
    rng = np.random.default_rng(seed)
    for cond, group in rows.groupby("condition", observed=True, sort=True):
        per = group.groupby("participant", observed=True)["rating"].mean().to_numpy()
        n_participants = len(per)
        if n_participants < 2:
            per = group["rating"].to_numpy(dtype=float)
        if len(per) >= 2 and np.ptp(per) > 0:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ci = stats.bootstrap((per,), np.mean, n_resamples=n_boot, method="BCa",
                                     random_state=rng).confidence_interval
            lo, hi = float(ci.low), float(ci.high)
        else:
            lo = hi = float(per.mean()) if len(per) and np.ptp(per) == 0 else float("nan")
        out.append({"condition": str(cond), "n": len(group), "mean": group["rating"].mean(),
                    "ci_low": lo, "ci_high": hi, "n_participants": n_participants})
    return pd.DataFrame(out)


def random_effects(rows: pd.DataFrame, factors: list[str]) -> tuple[dict, list[str]]:
    """The identifiable crossed random effects of a model of ``factors``.

    A random effect is identifiable (apart from the residual) with >= 2 levels and
    more rows than levels; the stimulus effect also needs more than one stimulus in
    some cell of ``factors`` (a stimulus that is its own cell is the cell mean).

    Returns
    -------
    vc : dict
        ``vc_formula`` of statsmodels MixedLM (``participant``, ``stimulus``).
    notes : list of str
        One line per effect left out, with the reason.
    """
    n = len(rows)
    vc, notes = {}, []
    if 1 < rows["participant"].nunique() < n:
        vc["participant"] = "0 + C(participant)"
    else:
        notes.append("one participant" if rows["participant"].nunique() < 2
                     else "each participant rated once")
    n_stim = rows["stimulus"].nunique()
    per_cell = rows.groupby(factors, observed=True)["stimulus"].nunique()
    spans = rows.groupby("stimulus", observed=True)[factors].nunique().max(axis=1)
    if n_stim < 2 or n_stim >= n:
        notes.append("each stimulus rated once" if n_stim >= n else "one stimulus")
    elif (per_cell <= 1).all() and (spans <= 1).all():
        notes.append(f"one stimulus per cell of {' x '.join(factors)}: the stimulus "
                     "variance cannot be told from the cell means, so no stimulus random "
                     "effect")
    else:
        vc["stimulus"] = "0 + C(stimulus)"
    return vc, notes


def mixed_model(rows: pd.DataFrame, reference: str | None = None):
    """Fit the crossed random-effects model by REML (statsmodels MixedLM).

    ``rating ~ C(condition) + (1 | participant) + (1 | stimulus)``: one group holding
    every row, no group-level random effect (``re_formula="0"``) and the two crossed
    effects as variance components. The REML likelihood is maximised by each of
    :data:`OPTIMISERS` and the converged fit with the highest likelihood is kept:
    statsmodels' default (BFGS, then L-BFGS) often stops short on these crossed
    designs, flagged or not, with the stimulus variance inflated (twice the true one
    on average in the recovery of ``analysis/designs/recovery-rating.toml``).

    Returns
    -------
    statsmodels MixedLMResults
    """
    import statsmodels.formula.api as smf

    ref = reference if reference is not None else str(rows["condition"].cat.categories[0])
    data = rows.assign(condition=rows["condition"].astype(str),
                       participant=rows["participant"].astype(str),
                       stimulus=rows["stimulus"].astype(str))
    formula = f"rating ~ C(condition, Treatment({ref!r}))"
    vc, notes = random_effects(data, ["condition"])
    if not vc:
        raise AnalysisError("no random effect is identifiable (" + "; ".join(notes) + ")")
    model = smf.mixedlm(formula, data, groups=np.ones(len(data)), re_formula="0",
                        vc_formula=vc)
    fits = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for method in OPTIMISERS:
            try:
                fits.append(model.fit(reml=True, method=method))
            except np.linalg.LinAlgError:
                continue
    fits = [f for f in fits if f.converged]
    if not fits:
        raise AnalysisError(
            f"the mixed model did not converge or is singular ({', '.join(vc)} random "
            f"effects on {len(data)} ratings)"
        )
    return max(fits, key=lambda f: f.llf)


def fixed_model(rows: pd.DataFrame, reference: str | None = None):
    """Ordinary least squares ``rating ~ C(condition)`` (statsmodels), for data in which
    no random effect is identifiable (a single session rating each stimulus once)."""
    import statsmodels.formula.api as smf

    ref = reference if reference is not None else str(rows["condition"].cat.categories[0])
    data = rows.assign(condition=rows["condition"].astype(str))
    return smf.ols(f"rating ~ C(condition, Treatment({ref!r}))", data).fit()


def _term(name: str) -> str:
    """``C(condition, Treatment('a'))[T.b]`` -> ``condition[b]``."""
    if "[T." in name:
        return "condition[" + name.split("[T.", 1)[1]
    return name


def mixed_table(result, intervals: bool = True) -> pd.DataFrame:
    """Fixed effects (Wald intervals) and variance components of :func:`mixed_model`
    (or the coefficients of :func:`fixed_model`, ``model = "ols"``).

    The variances get 95 % profile-likelihood intervals (:mod:`analysis.variance`)
    unless ``intervals`` is False.
    """
    ols = not hasattr(result, "fe_params")
    fe = result.params.index if ols else result.fe_params.index
    ci = result.conf_int().loc[fe]
    name = "ols" if ols else "lmm"
    rows = [
        {"model": name, "term": _term(t), "estimate": result.params[t],
         "se": result.bse[t], "ci_low": ci.loc[t, 0], "ci_high": ci.loc[t, 1],
         "p": result.pvalues[t]}
        for t in fe
    ]
    if ols:
        return pd.DataFrame(rows, columns=MODEL_COLUMNS)
    if intervals:
        from analysis.variance import variance_intervals

        var = variance_intervals(result).drop(columns="loglik_gain").assign(model="lmm")
        return pd.concat([pd.DataFrame(rows), var], ignore_index=True)[MODEL_COLUMNS]
    names = result.model.exog_vc.names
    for name, v in zip(names, np.atleast_1d(result.vcomp), strict=True):
        rows.append({"model": "lmm", "term": f"var({name})", "estimate": float(v)})
    rows.append({"model": "lmm", "term": "var(residual)", "estimate": float(result.scale)})
    return pd.DataFrame(rows, columns=MODEL_COLUMNS)


def condition_test(result) -> tuple[float, float, int]:
    """Omnibus Wald test that every condition effect is 0: (chi2, p, df)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            terms = result.wald_test_terms(scalar=True).table
        except (ValueError, np.linalg.LinAlgError) as err:
            raise AnalysisError(f"the test of condition cannot be computed ({err})") from None
    row = terms.loc[[i for i in terms.index if i.startswith("C(condition")][0]]
    return float(row["statistic"]), float(row["pvalue"]), int(row["df_constraint"])


def ordinal_model(rows: pd.DataFrame) -> pd.DataFrame:
    """Cumulative-logit model of the ratings (statsmodels OrderedModel).

    Returns
    -------
    DataFrame
        :data:`MODEL_COLUMNS` with ``model = "ordinal"``: condition effects
        (log-odds of a higher rating against the first condition) and the thresholds
        ``threshold a|b`` (``OrderedModel.transform_threshold_params``, not the log
        increments it optimises), with delta-method standard errors.
    """
    from statsmodels.miscmodels.ordinal_model import OrderedModel

    cond = rows["condition"].cat.remove_unused_categories()
    exog = pd.get_dummies(cond, drop_first=True, dtype=float)
    exog.columns = [f"condition[{c}]" for c in exog.columns]
    levels = np.sort(rows["rating"].unique())
    endog = pd.Categorical(rows["rating"].to_numpy(), categories=levels, ordered=True)
    model = OrderedModel(endog, exog.to_numpy(), distr="logit")
    model.exog_names[:] = list(exog.columns)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = model.fit(method="bfgs", disp=False, maxiter=500)
    if not res.mle_retvals.get("converged", True):
        raise AnalysisError("the ordinal model did not converge (too few ratings per level?)")
    from analysis.ordinal import threshold_jacobian

    k = exog.shape[1]
    params, cov = np.asarray(res.params), np.asarray(res.cov_params())
    se = np.sqrt(np.abs(np.diag(cov)))
    crit = stats.norm.ppf(0.975)
    th = model.transform_threshold_params(params)[1:-1]
    J = threshold_jacobian(params[k:])
    th_se = np.sqrt(np.abs(np.diag(J @ cov[k:, k:] @ J.T)))
    names = list(exog.columns) + [f"threshold {a:g}|{b:g}"
                                  for a, b in zip(levels[:-1], levels[1:], strict=True)]
    est = np.concatenate((params[:k], th))
    err = np.concatenate((se[:k], th_se))
    p = np.concatenate((np.asarray(res.pvalues)[:k], np.full(len(th), np.nan)))
    return pd.DataFrame(
        {"model": "ordinal", "term": names, "estimate": est, "se": err,
         "ci_low": est - crit * err, "ci_high": est + crit * err, "p": p}
    )


def contrasts(rows: pd.DataFrame) -> pd.DataFrame:
    """Pairwise contrasts between conditions, Holm-corrected, with Hedges' g (pingouin).

    Conditions that every participant saw are compared within participants (paired
    t-tests on the participants' condition means); otherwise between participants.

    Returns
    -------
    DataFrame
        ``a``, ``b``, ``t``, ``dof``, ``p_unc``, ``p_holm``, ``hedges``, ``design``.
    """
    import pingouin as pg

    means = (rows.groupby(["participant", "condition"], observed=True)["rating"].mean()
             .reset_index())
    means["condition"] = means["condition"].astype(str)
    means["participant"] = means["participant"].astype(str)
    counts = means.groupby("participant")["condition"].nunique()
    within = bool((counts == means["condition"].nunique()).all())
    kwargs = {"within": "condition", "subject": "participant"} if within else {
        "between": "condition"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = pg.pairwise_tests(data=means, dv="rating", padjust="holm", effsize="hedges",
                                **kwargs)
    # pingouin 0.7 names the columns p_unc / p_corr (0.5: p-unc / p-corr) and leaves
    # the corrected column out when there is one comparison (Holm of one p is that p)
    p_unc = res["p_unc"] if "p_unc" in res.columns else res["p-unc"]
    p_corr = next((res[c] for c in ("p_corr", "p-corr") if c in res.columns), p_unc)
    return pd.DataFrame({
        "a": res["A"], "b": res["B"], "t": res["T"], "dof": res["dof"],
        "p_unc": p_unc, "p_holm": p_corr, "hedges": res["hedges"],
        "design": "within" if within else "between",
    })


def true_rating_means(observer: dict, levels: list[str]) -> dict[str, float]:
    """Expected rating per condition of the simulated observer (DESIGN.md 7).

    With ``r* = mu_c + u + v + e`` all normal, the rating is 1 + the number of cut
    points below r*, so ``E[R | c] = 1 + sum_j Phi((mu_c - theta_j) / sigma)`` with
    ``sigma^2 = sd_participant^2 + sd_stimulus^2 + sd_noise^2``: the population value
    that the mixed model's condition effects estimate on the 1..7 scale.
    """
    r = observer["rating"]
    sigma = float(np.sqrt(r["sd_participant"] ** 2 + r["sd_stimulus"] ** 2 + r["sd_noise"] ** 2))
    cuts = np.asarray(r["cutpoints"], dtype=float)
    return {lv: float(1 + stats.norm.cdf((float(r["means"][lv]) - cuts) / sigma).sum())
            for lv in levels}


def true_rating_variances(observer: dict, levels: list[str], nodes: int = 40) -> dict[str, float]:
    """Participant and stimulus variances of the simulated observer on the 1..7 scale.

    The mixed model on the ratings estimates the variance of a participant's (a
    stimulus's) expected rating, not of the latent offset u (v): with
    ``s_v^2 = sd_participant^2 + sd_noise^2`` the stimulus's expected rating in
    condition c is ``g_c(v) = 1 + sum_j Phi((mu_c + v - theta_j) / s_v)``, and the
    stimulus variance is ``Var_v g_c(v)`` (stimuli are nested in conditions; the mean
    over the ``levels``); the participant's is ``Var_u mean_c h_c(u)`` with
    ``h_c(u) = 1 + sum_j Phi((mu_c + u - theta_j) / s_u)``,
    ``s_u^2 = sd_stimulus^2 + sd_noise^2``. Expectations over u, v ~ N(0, sd^2) by
    Gauss-Hermite quadrature with ``nodes`` nodes.

    Returns
    -------
    dict
        ``participant``, ``stimulus`` (rating units squared).
    """
    r = observer["rating"]
    cuts = np.asarray(r["cutpoints"], dtype=float)
    mu = np.array([float(r["means"][lv]) for lv in levels])
    x, w = np.polynomial.hermite_e.hermegauss(nodes)
    w = w / w.sum()

    def expected(sd_effect: float, sd_rest: float) -> np.ndarray:
        """(levels, nodes): expected rating at effect = sd_effect * node."""
        z = (mu[:, None, None] + sd_effect * x[None, :, None] - cuts) / sd_rest
        return 1 + stats.norm.cdf(z).sum(axis=-1)

    def var(g: np.ndarray) -> np.ndarray:
        m = g @ w
        return (g - m[..., None]) ** 2 @ w

    sd_u, sd_v, sd_e = (float(r[k]) for k in ("sd_participant", "sd_stimulus", "sd_noise"))
    g = expected(sd_v, np.hypot(sd_u, sd_e))
    h = expected(sd_u, np.hypot(sd_v, sd_e)).mean(axis=0)
    return {"participant": float(var(h)), "stimulus": float(var(g).mean())}
