"""The full factorial model of a rating design: Type-III tests, marginal means, contrasts.

``rating ~ A * B * ...`` over the design's factors, with sum-to-zero contrasts, and the
crossed participant and stimulus effects of :func:`analysis.ratings.mixed_model`
(statsmodels MixedLM, one group, ``vc_formula``; the best REML fit of
:data:`analysis.ratings.OPTIMISERS`). With sum-to-zero contrasts the Wald test of the
columns of one term is its Type-III test. Estimated marginal means average the model's
cell means with equal weights over the other factors (as R's emmeans does); pairwise
contrasts of the levels of each factor are taken within each level (combination) of the
other factors and Holm-corrected within each such family.

Result contract (:class:`FactorialResult`, what ``analysis.study`` and the report read):

- ``terms``: ``term`` (``source``, ``source x display``), ``df``, ``statistic``
  (the Wald chi2 / df), ``test`` (``F``), ``df_resid`` (least squares: the residual
  df; mixed model: the containment df of :func:`containment_df`), ``p``.
- ``emmeans``: one column per factor (``""`` where the factor is averaged over),
  ``effect`` (the factor name, or ``A x B`` for cells), ``mean``, ``se``,
  ``ci_low``, ``ci_high`` (95 %, t with ``df_resid`` of the terms).
- ``contrasts``: ``factor``, ``by`` (``display=avatar``, ``""`` without other factors),
  ``a``, ``b``, ``estimate`` (a - b), ``se``, ``statistic`` (t), ``ci_low``,
  ``ci_high``, ``p_unc``, ``p_holm``.
- ``coefficients``: :data:`analysis.ratings.MODEL_COLUMNS`, ``model = "lmm-factorial"``
  (or ``ols-factorial``), the sum-coded coefficients and the variance components.
- ``warnings``: one-line strings (boundary variances, optimisers that did not converge,
  random effects left out and why), shown beside the result.
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import stats

from analysis.errors import AnalysisError
from analysis.ratings import MODEL_COLUMNS, OPTIMISERS, random_effects, rating_table

#: A variance component below this share of the total variance is reported as on the
#: boundary (0).
BOUNDARY = 1e-6


#: Design factors that number the stimuli of a cell (replicates, not conditions): the
#: stimulus random effect covers them, so they are not fixed factors of the model.
REPLICATE_FACTORS = ("item",)


def model_factors(factors: dict) -> list[str]:
    """The factors of the factorial model: the design's factors with >= 2 levels, less
    :data:`REPLICATE_FACTORS`."""
    return [f for f, levels in factors.items()
            if len(levels) >= 2 and f not in REPLICATE_FACTORS]


@dataclass
class FactorialResult:
    """A fitted factorial rating model and its tables (see the module docstring)."""

    factors: list[str]
    formula: str
    kind: str
    fit: object
    random: list[str]
    terms: pd.DataFrame
    emmeans: pd.DataFrame
    contrasts: pd.DataFrame
    coefficients: pd.DataFrame
    warnings: list[str] = field(default_factory=list)


def factorial_rows(data: pd.DataFrame, factors: list[str]) -> tuple[pd.DataFrame, list[str]]:
    """Rating trials with every factor as an ordered categorical of strings.

    Factors with one level among the analysed trials are dropped (returned in the
    message list); at least one factor with two levels must remain.

    Returns
    -------
    rows : DataFrame
        :func:`analysis.ratings.rating_table` of the first usable factor, plus the
        factors as string categoricals (design order kept).
    notes : list of str
        Why a factor was left out.
    """
    notes, usable = [], []
    for name in factors:
        if name not in data.columns:
            raise AnalysisError(f"factor {name!r} is not a column of the sessions")
        sub = data.loc[data["response_kind"] == "rating", name].dropna()
        if sub.nunique() >= 2:
            usable.append(name)
        else:
            notes.append(f"factor {name!r} has one level among the rating trials: left out "
                         "of the factorial model")
    if not usable:
        raise AnalysisError(f"no factor of {factors} has two levels among the rating trials")
    rows = rating_table(data, usable[0])
    for name in usable:
        values = rows[name].astype(str)
        order = list(dict.fromkeys(
            str(v) for v in (rows[name].cat.categories if hasattr(rows[name], "cat")
                             else pd.unique(rows[name]))))  # fmt: skip
        rows[name] = pd.Categorical(values, categories=[v for v in order if v in set(values)])
    return rows, notes


def _formula(factors: list[str]) -> str:
    return "rating ~ " + " * ".join(f"C({f}, Sum)" for f in factors)


def _label(term: str, factors: list[str]) -> str:
    """patsy ``C(source, Sum):C(display, Sum)`` -> ``source x display``."""
    for f in factors:
        term = term.replace(f"C({f}, Sum)", f)
    return term.replace(":", " x ")


def _fit_lmm(rows: pd.DataFrame, formula: str, vc: dict) -> tuple[object, list[str]]:
    """Best converged REML fit over :data:`OPTIMISERS`, with the warnings of the fit."""
    import statsmodels.formula.api as smf

    model = smf.mixedlm(formula, rows, groups=np.ones(len(rows)), re_formula="0",
                        vc_formula=vc)
    fits, notes = [], []
    for method in OPTIMISERS:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                fit = model.fit(reml=True, method=method)
            except (np.linalg.LinAlgError, ValueError) as err:
                notes.append(f"optimiser {method}: failed ({err})")
                continue
        if not fit.converged:
            notes.append(f"optimiser {method}: did not converge")
            continue
        fits.append((fit, [str(w.message).splitlines()[0] for w in caught
                           if "converge" in str(w.message).lower()
                           or "boundary" in str(w.message).lower()]))
    if not fits:
        raise AnalysisError(f"the factorial mixed model did not converge ({'; '.join(notes)}; "
                            f"{', '.join(vc)} random effects on {len(rows)} ratings)")
    fit, caught = max(fits, key=lambda f: f[0].llf)
    if notes:
        notes = [f"{n}; kept the best converged fit ({fit.method})" for n in notes]
    return fit, notes + sorted(set(caught))


def _boundary(fit) -> list[str]:
    names = list(fit.model.exog_vc.names)
    vc = np.atleast_1d(fit.vcomp)
    total = float(np.sum(np.maximum(vc, 0)) + fit.scale)
    return [f"var({n}) = {v:.2g} is on the boundary (about 0): the {n} effect is not "
            "supported by these data; the fixed effects are as without it"
            for n, v in zip(names, vc, strict=True) if v < BOUNDARY * total]


def _wald(beta: np.ndarray, cov: np.ndarray, cols: slice) -> tuple[float, int]:
    b = beta[cols]
    v = cov[cols, cols]
    stat = float(b @ np.linalg.pinv(v) @ b)
    return stat, int(np.linalg.matrix_rank(v))


def _grid(rows: pd.DataFrame, factors: list[str]) -> pd.DataFrame:
    levels = [list(rows[f].cat.categories) for f in factors]
    return pd.DataFrame(list(itertools.product(*levels)), columns=factors)


def analyse_factorial(rows: pd.DataFrame, factors: list[str]) -> FactorialResult:
    """Fit ``rating ~ A * B * ...`` and compute its tests, marginal means and contrasts.

    Parameters
    ----------
    rows : DataFrame
        :func:`factorial_rows` output (``rating``, ``participant``, ``stimulus`` and the
        factors as categoricals).
    factors : list of str
        The factors of the model (each with >= 2 levels in ``rows``).

    Raises
    ------
    AnalysisError
        When no fit converges or the design has no residual degrees of freedom.
    """
    import patsy
    import statsmodels.formula.api as smf

    formula = _formula(factors)
    data = rows.assign(participant=rows["participant"].astype(str),
                       stimulus=rows["stimulus"].astype(str))
    vc, notes = random_effects(data, factors)
    n_cells = int(np.prod([len(rows[f].cat.categories) for f in factors]))
    if len(data) <= n_cells:
        raise AnalysisError(f"{len(data)} ratings for {n_cells} cells of "
                            f"{' x '.join(factors)}: no residual degrees of freedom")
    if vc:
        fit, fit_notes = _fit_lmm(data, formula, vc)
        notes += fit_notes + _boundary(fit)
        kind = "lmm"
        fe = list(fit.fe_params.index)
        beta = fit.fe_params.to_numpy()
        cov = fit.cov_params().loc[fe, fe].to_numpy()
        dfr = containment_df(data, factors, list(vc))
        crit = stats.t.ppf(0.975, dfr)
    else:
        fit = smf.ols(formula, data).fit()
        notes.append("no random effect identifiable: fitted by least squares")
        kind = "ols"
        fe = list(fit.params.index)
        beta, cov = fit.params.to_numpy(), fit.cov_params().to_numpy()
        dfr = float(fit.df_resid)
        crit = stats.t.ppf(0.975, dfr)
    info = _design_info(fit)
    seen = set(data[factors].astype(str).itertuples(index=False, name=None))
    missing = [c for c in _grid(rows, factors).itertuples(index=False, name=None)
               if c not in seen]
    if missing:
        notes.append(f"{len(missing)} cell(s) of {' x '.join(factors)} have no ratings: "
                     "their terms are not estimable")
    terms = []
    for name, cols in info.term_name_slices.items():
        if name == "Intercept":
            continue
        stat, df = _wald(beta, cov, cols)
        f = stat / df
        terms.append({"term": _label(name, factors), "df": df, "statistic": f,
                      "test": "F", "df_resid": dfr, "p": float(stats.f.sf(f, df, dfr))})
    grid = _grid(rows, factors)
    X = np.asarray(patsy.build_design_matrices([info], grid)[0])
    emm = _emmeans(grid, X, beta, cov, factors, crit)
    con = _contrasts(grid, X, beta, cov, factors, crit, kind, dfr)
    coef = _coefficients(fit, kind, fe, beta, cov, crit, factors, dfr)
    return FactorialResult(factors=factors, formula=formula, kind=kind, fit=fit,
                           random=list(vc), terms=pd.DataFrame(terms), emmeans=emm,
                           contrasts=con, coefficients=coef, warnings=notes)


def containment_df(rows: pd.DataFrame, factors: list[str], random: list[str]) -> float:
    """Denominator degrees of freedom of the fixed terms (the containment method).

    With a stimulus random effect, the stimuli are nested in the cells of ``factors``,
    so every term is tested against the stimulus stratum: ``stimuli - cells`` df. With
    a participant effect only, the terms vary within participants and the residual
    stratum holds ``n - cells - (participants - 1)`` df. At least 1.
    """
    cells = len(rows[factors].drop_duplicates())
    if "stimulus" in random:
        df = rows["stimulus"].nunique() - cells
    else:
        df = len(rows) - cells - (rows["participant"].nunique() - 1)
    return float(max(df, 1))


def _estimate(L: np.ndarray, beta: np.ndarray, cov: np.ndarray) -> tuple[float, float]:
    return float(L @ beta), float(np.sqrt(max(L @ cov @ L, 0.0)))


def _emmeans(grid: pd.DataFrame, X: np.ndarray, beta: np.ndarray, cov: np.ndarray,
             factors: list[str], crit: float) -> pd.DataFrame:  # fmt: skip
    out = []
    groups = [[f] for f in factors] + ([factors] if len(factors) > 1 else [])
    for group in groups:
        for key, idx in grid.groupby(group, sort=False).indices.items():
            key = key if isinstance(key, tuple) else (key,)
            m, se = _estimate(X[idx].mean(axis=0), beta, cov)
            row = {f: "" for f in factors}
            row.update(dict(zip(group, key, strict=True)))
            out.append({**row, "effect": " x ".join(group), "mean": m, "se": se,
                        "ci_low": m - crit * se, "ci_high": m + crit * se})
    return pd.DataFrame(out)


def _contrasts(grid: pd.DataFrame, X: np.ndarray, beta: np.ndarray, cov: np.ndarray,
               factors: list[str], crit: float, kind: str, dfr: float) -> pd.DataFrame:  # fmt: skip
    from statsmodels.stats.multitest import multipletests

    out = []
    for f in factors:
        others = [g for g in factors if g != f]
        by_groups = grid.groupby(others, sort=False).indices.items() if others else [
            ((), np.arange(len(grid)))]
        for key, idx in by_groups:
            key = key if isinstance(key, tuple) else (key,)
            by = ", ".join(f"{g}={v}" for g, v in zip(others, key, strict=True))
            sub = grid.iloc[idx]
            levels = list(sub[f])
            family = []
            for a, b in itertools.combinations(range(len(levels)), 2):
                L = X[idx[a]] - X[idx[b]]
                est, se = _estimate(L, beta, cov)
                stat = est / se if se > 0 else np.nan
                p = 2 * stats.t.sf(abs(stat), dfr)
                family.append({"factor": f, "by": by, "a": levels[a], "b": levels[b],
                               "estimate": est, "se": se, "statistic": stat,
                               "ci_low": est - crit * se, "ci_high": est + crit * se,
                               "p_unc": float(p)})
            ps = np.array([r["p_unc"] for r in family])
            ok = np.isfinite(ps)
            holm = np.full(len(ps), np.nan)
            if ok.any():
                holm[ok] = multipletests(ps[ok], method="holm")[1]
            for r, h in zip(family, holm, strict=True):
                out.append({**r, "p_holm": float(h)})
    return pd.DataFrame(out)


def _coefficients(fit, kind: str, fe: list[str], beta: np.ndarray, cov: np.ndarray,
                  crit: float, factors: list[str], dfr: float) -> pd.DataFrame:  # fmt: skip
    se = np.sqrt(np.maximum(np.diag(cov), 0))
    z = np.divide(beta, se, out=np.full_like(beta, np.nan), where=se > 0)
    p = 2 * stats.t.sf(np.abs(z), dfr) if kind == "lmm" else np.asarray(fit.pvalues)
    rows = pd.DataFrame({"model": f"{kind}-factorial", "term": [_label(t, factors) for t in fe],
                         "estimate": beta, "se": se, "ci_low": beta - crit * se,
                         "ci_high": beta + crit * se, "p": p})
    if kind == "lmm":
        extra = [{"model": "lmm-factorial", "term": f"var({n})", "estimate": float(v)}
                 for n, v in zip(fit.model.exog_vc.names, np.atleast_1d(fit.vcomp),
                                 strict=True)]  # fmt: skip
        extra.append({"model": "lmm-factorial", "term": "var(residual)",
                      "estimate": float(fit.scale)})
        rows = pd.concat([rows, pd.DataFrame(extra)], ignore_index=True)
    return rows[MODEL_COLUMNS]



def _design_info(fit):
    """patsy DesignInfo of the fixed effects of a formula-built statsmodels model."""
    info = getattr(fit.model.data.orig_exog, "design_info", None)
    if info is None:
        raise AnalysisError("the factorial model's design is not available (statsmodels "
                            "without patsy formulas)")
    return info
