"""Emotion recognition: confusion matrices, hit rates, Wagner's unbiased hit rate, model.

For designs in which observers name the emotion of a walker (an emotional-gait design
shows recorded and synthesised walkers with intended emotions; the response is one of
the emotion labels):

* the confusion matrix ``n[i, j]`` = trials of intended emotion ``i`` answered ``j``;
* the hit rate ``n_ii / n_i.`` and Wagner's (1993) unbiased hit rate
  ``Hu_i = n_ii^2 / (n_i. n_.i)``, which discounts an observer's bias towards a label;
  its chance level is ``p_i = (n_i. / N)(n_.i / N)``. Per participant, arcsine-root
  ``Hu`` is compared with arcsine-root chance by a paired t-test (Wagner's recipe);
* recognition (``correct`` = the answer is the intended emotion) modelled by a
  logistic regression ``correct ~ source * emotion`` fitted as a binomial GLM with
  cluster-robust (participant) standard errors (statsmodels ``GLM``, ``cov_type =
  "cluster"``). Why not ``BinomialBayesMixedGLM``: it is a variational-Bayes
  approximation without calibrated Wald tests or p-values, and it underestimates the
  posterior spread of the fixed effects; the cluster-robust GLM gives population-
  averaged effects with Wald chi-square tests per term that are valid for repeated
  trials within participants, deterministically and in milliseconds.
"""

from __future__ import annotations

import warnings as _warnings

import numpy as np
import pandas as pd
from scipy import stats

from analysis import apa
from analysis.errors import AnalysisError

HIT_COLUMNS = ["source", "emotion", "n", "hits", "hit_rate", "hu", "chance",
               "hu_mean", "t", "df", "p"]  # fmt: skip


def confusion(rows: pd.DataFrame, intended: str, perceived: str,
              labels: list[str]) -> pd.DataFrame:  # fmt: skip
    """Counts of intended (rows) x perceived (columns) emotion, in ``labels`` order."""
    a = pd.Categorical(rows[intended].astype(str), categories=labels)
    b = pd.Categorical(rows[perceived].astype(str), categories=labels)
    table = pd.crosstab(a, b, dropna=False).reindex(index=labels, columns=labels, fill_value=0)
    table.index.name, table.columns.name = "intended", "perceived"
    return table


def unbiased_hit_rates(conf: pd.DataFrame) -> pd.DataFrame:
    """Hit rate, Wagner's Hu and its chance level per emotion of a confusion matrix."""
    m = conf.to_numpy(dtype=float)
    n = m.sum()
    diag, rows, cols = np.diag(m), m.sum(axis=1), m.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        hit = np.where(rows > 0, diag / rows, np.nan)
        hu = np.where(rows * cols > 0, diag ** 2 / (rows * cols), 0.0)
    hu = np.where(rows > 0, hu, np.nan)
    return pd.DataFrame({"emotion": list(conf.index), "n": rows.astype(int),
                         "hits": diag.astype(int), "hit_rate": hit, "hu": hu,
                         "chance": rows * cols / n ** 2 if n else np.nan})


def hit_table(rows: pd.DataFrame, intended: str, perceived: str, labels: list[str],
              source: str | None = None) -> pd.DataFrame:  # fmt: skip
    """:data:`HIT_COLUMNS` per source (``all`` without) and emotion.

    ``hu``, ``hit_rate`` and ``chance`` are from the pooled confusion matrix;
    ``hu_mean`` is the mean of the participants' Hu and ``t, df, p`` the paired t-test
    of arcsine-root Hu against arcsine-root chance over participants.
    """
    groups = [("all", rows)] if source is None else [
        (str(s), g) for s, g in rows.groupby(source, observed=True)]
    out = []
    for src, g in groups:
        pooled = unbiased_hit_rates(confusion(g, intended, perceived, labels))
        per = [unbiased_hit_rates(confusion(pg, intended, perceived, labels)).assign(
            participant=str(p)) for p, pg in g.groupby("participant", observed=True)]
        per = pd.concat(per, ignore_index=True)
        for r in pooled.itertuples():
            sel = per[(per["emotion"] == r.emotion) & per["hu"].notna()]
            t = df = p = float("nan")
            if len(sel) >= 2:
                diff = np.arcsin(np.sqrt(sel["hu"])) - np.arcsin(np.sqrt(sel["chance"]))
                if np.ptp(diff) > 0:
                    t, p = (float(v) for v in stats.ttest_1samp(diff, 0.0))
                    df = float(len(sel) - 1)
            out.append({"source": src, "emotion": r.emotion, "n": r.n, "hits": r.hits,
                        "hit_rate": r.hit_rate, "hu": r.hu, "chance": r.chance,
                        "hu_mean": float(sel["hu"].mean()) if len(sel) else float("nan"),
                        "t": t, "df": df, "p": p})
    return pd.DataFrame(out, columns=HIT_COLUMNS)


def recognition_model(rows: pd.DataFrame, intended: str, perceived: str,
                      source: str | None = None):  # fmt: skip
    """Binomial GLM ``correct ~ C(source) * C(emotion)``, cluster-robust by participant.

    Returns
    -------
    result : statsmodels GLMResults
    terms : DataFrame
        Wald chi-square test per term: ``term, chi2, df, p``.
    """
    import statsmodels.api as sm
    import statsmodels.formula.api as smf

    data = pd.DataFrame({
        "correct": (rows[intended].astype(str) == rows[perceived].astype(str)).astype(float),
        "emotion": rows[intended].astype(str).to_numpy(),
        "participant": rows["participant"].astype(str).to_numpy()})
    formula = "correct ~ C(emotion)"
    if source is not None and rows[source].astype(str).nunique() > 1:
        data["source"] = rows[source].astype(str).to_numpy()
        formula = "correct ~ C(source) * C(emotion)"
    groups = pd.factorize(data["participant"])[0]
    if len(np.unique(groups)) < 2:
        raise AnalysisError("the recognition model needs >= 2 participants (cluster-robust "
                            "errors by participant)")
    with _warnings.catch_warnings():
        _warnings.simplefilter("ignore")
        res = smf.glm(formula, data, family=sm.families.Binomial()).fit(
            cov_type="cluster", cov_kwds={"groups": groups})
        table = res.wald_test_terms(scalar=True).table
    terms = pd.DataFrame({"term": table.index, "chi2": table["statistic"].to_numpy(float),
                          "df": table["df_constraint"].to_numpy(float),
                          "p": table["pvalue"].to_numpy(float)})
    return res, terms[terms["term"] != "Intercept"].reset_index(drop=True)


def paragraph(hits: pd.DataFrame, terms: pd.DataFrame | None, n_participants: int) -> str:
    """APA text: recognition per emotion (Hu vs chance) and the model's tests."""
    parts = []
    for src, g in hits.groupby("source", sort=False):
        items = [f"{r.emotion} hit rate = {apa.prop(r.hit_rate)}, Hu = {apa.prop(r.hu)} "
                 f"(chance {apa.prop(r.chance)}"
                 + (f"; {apa.stat('t', r.df, r.t)}, {apa.p_value(r.p)}" if np.isfinite(r.t)
                    else "") + ")" for r in g.itertuples()]
        label = "" if src == "all" else f"{src} walkers: "
        parts.append(label + "; ".join(items))
    text = ("Emotion recognition (Wagner's unbiased hit rate Hu; t-tests of arcsine-root Hu "
            f"against chance over N = {n_participants} participants): " + ". ".join(parts) + ".")
    if terms is not None and len(terms):
        tests = ", ".join(f"{t.term.replace('C(', '').replace(')', '')}: "
                          f"{apa.stat('chi2', t.df, t.chi2)}, {apa.p_value(t.p)}"
                          for t in terms.itertuples())
        text += (" A logistic model of recognition (binomial GLM, cluster-robust errors by "
                 f"participant) gave Wald tests {tests}.")
    return text
