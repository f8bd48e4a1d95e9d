"""The factorial rating models as one report section (:class:`AnalysisResult`).

The linear mixed model ``rating ~ A * B`` of the design's factors (:mod:`analysis.factorial`:
sum-to-zero contrasts, crossed participant and stimulus intercepts where the data
identify them, Type-III Wald tests, marginal means, Holm contrasts within the levels of
the other factors) and the cumulative-link model with a participant random intercept
(:mod:`analysis.ordinal`), with the sensitivity line when the two disagree. Tables:
``factorial_terms``, ``emmeans``, ``factorial_contrasts``, ``ordinal_terms``; their
coefficients go to ``models.csv`` (``lmm-factorial``, ``clmm``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis import apa
from analysis.errors import AnalysisError
from analysis.ratings import MODEL_COLUMNS
from analysis.results import AnalysisResult

FITTING_ERRORS = (AnalysisError, ValueError, np.linalg.LinAlgError)


def _terms_text(terms: pd.DataFrame) -> str:
    parts = []
    for r in terms.itertuples():
        df = (r.df, r.df_resid) if r.test == "F" and pd.notna(r.df_resid) else r.df
        parts.append(f"{r.term} {apa.stat(r.test, df, r.statistic)}, {apa.p_value(r.p)}")
    return "; ".join(parts)


def emmeans_figure(emmeans: pd.DataFrame, factors: list[str], folder) -> list:
    """The marginal means of the highest-order effect with their 95 % intervals: the
    first factor on the x axis, one line per level (combination) of the others."""
    from analysis.figures import _plt, save

    effect = " x ".join(factors)
    cells = emmeans[emmeans["effect"] == effect]
    x, others = factors[0], factors[1:]
    xs = list(dict.fromkeys(cells[x].astype(str)))
    fig, ax = _plt().subplots(figsize=(5.5, 3.6))
    groups = cells.groupby(others, sort=False) if others else [("", cells)]
    for j, (level, g) in enumerate(groups):
        g = g.set_index(g[x].astype(str)).reindex(xs)
        err = np.vstack([g["mean"] - g["ci_low"], g["ci_high"] - g["mean"]])
        name = ", ".join(map(str, level if isinstance(level, tuple) else (level,)))
        ax.errorbar(np.arange(len(xs)) + 0.06 * j, g["mean"], yerr=err, fmt="-o", capsize=3,
                    label=f"{' x '.join(others)} = {name}" if others else None)
    ax.set(xticks=range(len(xs)), xticklabels=xs, xlabel=x, ylabel="marginal mean rating",
           title=f"estimated marginal means, {effect} (95 % CI)")
    if others:
        ax.legend(fontsize=7)
    return save(fig, folder, "emmeans_" + "_".join(factors))


def factorial(ctx) -> AnalysisResult:
    """The factorial linear and ordinal models of the rating trials in ``ctx``.

    With ``--factor`` only that factor is modelled; otherwise every design factor with
    two levels, crossed with interactions. A model the data cannot support adds a
    one-line warning; when neither can be fitted the section says why.
    """
    from analysis import factorial as fac
    from analysis import ordinal

    factors = [ctx.factor] if ctx.factor else fac.model_factors(ctx.info.factors)
    if not factors:
        raise AnalysisError("no design factor with two levels for the factorial model")
    rows, dropped = fac.factorial_rows(ctx.kept, factors)
    factors = [f for f in factors if f in rows.columns and rows[f].nunique() >= 2]
    warn = [f"ratings: {n}" for n in dropped]
    tables: dict[str, pd.DataFrame] = {}
    models, texts, numbers = [], {}, {"factors": factors}
    text = []
    try:
        lin = fac.analyse_factorial(rows, factors)
    except FITTING_ERRORS as err:
        lin = None
        warn.append(f"factorial linear model not fitted: {str(err).splitlines()[0]}")
    if lin is not None:
        tables |= {"factorial_terms": lin.terms, "emmeans": lin.emmeans,
                   "factorial_contrasts": lin.contrasts}  # fmt: skip
        models.append(lin.coefficients)
        warn += [f"ratings, {lin.formula}: {w}" for w in lin.warnings]
        texts[f"Factorial model {lin.formula} (Type-III Wald tests)"] = \
            lin.terms.to_string(index=False)
        numbers["terms"] = lin.terms
        text.append(f"A linear mixed model {lin.formula} (sum-to-zero contrasts; random "
                    f"intercepts of {' and '.join(lin.random) or 'none'}) gave, by Type-III "
                    f"Wald tests: {_terms_text(lin.terms)}.")
        sig = lin.contrasts[lin.contrasts["p_holm"] < 0.05]
        if len(lin.contrasts):
            text.append(f"Of {len(lin.contrasts)} pairwise contrasts within the levels of the "
                        f"other factors (Holm-corrected per family), {len(sig)} had "
                        "p(Holm) < .05.")
    try:
        ordi = ordinal.ordinal_factorial(rows, factors)
    except FITTING_ERRORS as err:
        ordi = None
        warn.append(f"ordinal mixed model not fitted: {str(err).splitlines()[0]}")
    if ordi is not None:
        tables["ordinal_terms"] = ordi.terms
        models.append(ordi.coefficients)
        warn += [f"ratings, ordinal model: {w}" for w in ordi.warnings]
        text.append("A cumulative-link model with a participant random intercept gave: "
                    f"{_terms_text(ordi.terms)}.")
        if lin is not None:
            line = ordinal.sensitivity(lin.terms, ordi.terms, linear_coef=lin.coefficients,
                                       ordinal_coef=ordi.coefficients)
            if "disagree" in line and "stimulus" in lin.random:
                line += (" (the linear model has a stimulus random effect, the ordinal "
                         "model a participant random effect only)")
            warn.append("ratings: " + line)
            numbers["sensitivity"] = line
    figs = emmeans_figure(lin.emmeans, factors, ctx.fig_dir) if lin is not None else []
    if lin is None and ordi is None:
        raise AnalysisError("neither the factorial linear nor the ordinal model could be "
                            "fitted: " + "; ".join(warn))
    head = "factorial: " + (_terms_text(lin.terms) if lin is not None
                            else _terms_text(ordi.terms))  # fmt: skip
    return AnalysisResult(
        name="factorial", title=f"Factorial model of the ratings ({' x '.join(factors)})",
        paragraph=" ".join(text), tables=tables, figures=figs,
        models=pd.concat(models, ignore_index=True)[MODEL_COLUMNS], warnings=warn,
        texts=texts, numbers=numbers, headline=head)
