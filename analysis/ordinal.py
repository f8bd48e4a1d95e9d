"""Cumulative-link mixed model of the ratings: a participant random intercept.

DESIGN.md 8's ordinal check, ``P(R <= j | u) = F(theta_j - x beta - u)`` with
``u ~ N(0, sd^2)`` per participant and F logistic (or normal), so that the conclusions
do not hang on treating 1..7 as interval data. statsmodels' OrderedModel has no random
effects; :class:`RandomInterceptCLM` is the marginal likelihood of the random-intercept
model, the integral over u of each participant's product of category probabilities by
Gauss-Hermite quadrature,

    l(beta, theta, sd) = sum_g log sum_q w_q / sqrt(pi) prod_{i in g}
                         [F(theta_{y_i} - eta_i - sqrt(2) sd x_q)
                          - F(theta_{y_i - 1} - eta_i - sqrt(2) sd x_q)],

as a statsmodels ``GenericLikelihoodModel``, so that statsmodels' optimiser fits it and
its numerical Hessian gives the standard errors. The thresholds use OrderedModel's
parametrisation (the first threshold, then log increments) and are reported as
thresholds through ``OrderedModel.transform_threshold_params``, with delta-method
standard errors. With ``sd -> 0`` the likelihood is OrderedModel's.

Result contract (:class:`OrdinalResult`): ``coefficients`` in
:data:`analysis.ratings.MODEL_COLUMNS` with ``model = "clmm"`` (``ordinal`` without a
random effect): the sum-coded effects (log-odds of a higher rating), ``threshold 1|2``
... (the thresholds themselves) and ``sd(participant)``; ``terms`` with the columns of
:attr:`analysis.factorial.FactorialResult.terms` (Wald chi2 per term); ``warnings``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import special, stats
from statsmodels.base.model import GenericLikelihoodModel

from analysis.errors import AnalysisError
from analysis.ratings import MODEL_COLUMNS

#: Gauss-Hermite nodes of the participant integral.
NODES = 24
#: A participant SD below this (latent units) is reported as on the boundary.
SD_BOUNDARY = 1e-3


def _cdf(distr: str):
    return special.expit if distr == "logit" else special.ndtr


class RandomInterceptCLM(GenericLikelihoodModel):
    """Cumulative-link model with a normal random intercept per group.

    Parameters
    ----------
    endog : array_like of int
        Category codes 0 .. K-1 (every category present).
    exog : DataFrame
        Fixed effects without an intercept (the thresholds hold it).
    groups : array_like
        Group (participant) of each row.
    distr : {"logit", "probit"}
    nodes : int
        Gauss-Hermite nodes.

    Parameters of the fit: the columns of ``exog``, then the K - 1 threshold
    parameters of OrderedModel (first threshold, log increments), then
    ``log_sd(participant)``.
    """

    def __init__(self, endog, exog: pd.DataFrame, groups, distr: str = "logit",
                 nodes: int = NODES, **kwds):  # fmt: skip
        from statsmodels.miscmodels.ordinal_model import OrderedModel

        codes = np.asarray(endog, dtype=int)
        self.k_levels = int(codes.max()) + 1
        if np.unique(codes).size != self.k_levels:
            raise AnalysisError("the ordinal model needs every rating category between the "
                                "lowest and the highest to occur")
        if distr not in ("logit", "probit"):
            raise AnalysisError(f"ordinal link {distr!r}: expected logit or probit")
        self.distr = distr
        cats = pd.Categorical(codes, categories=range(self.k_levels), ordered=True)
        self.ordered = OrderedModel(cats, np.asarray(exog, float), distr=distr)
        names = [f"threshold {j}|{j + 1}" for j in range(1, self.k_levels)]
        super().__init__(codes.astype(float), exog,
                         extra_params_names=[*names, "log_sd(participant)"], **kwds)
        _, inverse = np.unique(np.asarray(groups).astype(str), return_inverse=True)
        self.group = inverse
        self.n_groups = int(inverse.max()) + 1
        self.indicator = (inverse[None, :] == np.arange(self.n_groups)[:, None]).astype(float)
        x, w = np.polynomial.hermite.hermgauss(nodes)
        self.nodes = np.sqrt(2.0) * x
        self.log_weights = np.log(w / np.sqrt(np.pi))
        self.codes = codes
        self.k_exog = self.exog.shape[1]

    def thresholds(self, params: np.ndarray) -> np.ndarray:
        """The K - 1 thresholds (``OrderedModel.transform_threshold_params``)."""
        return self.ordered.transform_threshold_params(np.asarray(params)[:-1])[1:-1]

    def loglike(self, params: np.ndarray) -> float:
        """Marginal log-likelihood (Gauss-Hermite over the random intercept)."""
        params = np.asarray(params, dtype=float)
        beta = params[:self.k_exog]
        th_params = params[self.k_exog:-1]
        th = np.concatenate(([-np.inf], np.cumsum(np.concatenate((th_params[:1],
                                                                  np.exp(th_params[1:])))),
                             [np.inf]))
        sd = np.exp(params[-1])
        eta = self.exog @ beta
        shift = eta[:, None] + sd * self.nodes[None, :]
        cdf = _cdf(self.distr)
        upper = cdf(th[self.codes + 1][:, None] - shift)
        lower = cdf(th[self.codes][:, None] - shift)
        logp = np.log(np.clip(upper - lower, 1e-300, None))
        a = self.indicator @ logp + self.log_weights
        top = a.max(axis=1, keepdims=True)
        return float((top[:, 0] + np.log(np.exp(a - top).sum(axis=1))).sum())

    def loglikeobs(self, params: np.ndarray) -> np.ndarray:
        """Not defined per row (the rows of a participant share u): use :meth:`loglike`."""
        raise NotImplementedError("the random-intercept likelihood is per participant")


@dataclass
class OrdinalResult:
    """A fitted ordinal model of the factorial design (see the module docstring)."""

    model: str
    distr: str
    levels: list
    coefficients: pd.DataFrame
    terms: pd.DataFrame
    fit: object
    warnings: list[str] = field(default_factory=list)


def _design(rows: pd.DataFrame, factors: list[str]):
    import patsy

    formula = " * ".join(f"C({f}, Sum)" for f in factors)
    X = patsy.dmatrix(formula, rows, return_type="dataframe")
    info = X.design_info
    return X.drop(columns="Intercept"), info


def _label(term: str, factors: list[str]) -> str:
    for f in factors:
        term = term.replace(f"C({f}, Sum)", f)
    return term.replace(":", " x ")


def threshold_jacobian(th_params: np.ndarray) -> np.ndarray:
    """d thresholds / d (first threshold, log increments): row j holds 1, then
    ``exp(p_i)`` for the increments below threshold j."""
    k = len(th_params)
    J = np.zeros((k, k))
    J[:, 0] = 1.0
    for j in range(1, k):
        J[j, 1:j + 1] = np.exp(th_params[1:j + 1])
    return J


def start_params(codes: np.ndarray, k_exog: int, distr: str) -> np.ndarray:
    """Start of the fit: no effects, the thresholds of the pooled cumulative proportions
    (in OrderedModel's parametrisation)."""
    K = int(codes.max())
    cum = np.clip(np.cumsum(np.bincount(codes, minlength=K + 1))[:-1] / len(codes),
                  1e-3, 1 - 1e-3)
    th = special.logit(cum) if distr == "logit" else special.ndtri(cum)
    th = np.maximum.accumulate(th + 1e-3 * np.arange(K))
    inc = np.log(np.maximum(np.diff(th), 1e-3))
    return np.concatenate((np.zeros(k_exog), th[:1], inc))


def ordinal_factorial(rows: pd.DataFrame, factors: list[str], distr: str = "logit",
                      nodes: int = NODES) -> OrdinalResult:  # fmt: skip
    """Fit the cumulative-link (mixed) model of ``rating ~ A * B * ...``.

    With two or more participants the participant random intercept is in the model
    (:class:`RandomInterceptCLM`); with one, statsmodels' OrderedModel is fitted alone.
    Sum-to-zero contrasts, so the Wald test of a term's columns is its Type-III test.

    Raises
    ------
    AnalysisError
        When a rating category inside the observed range is missing, or the fit does
        not converge.
    """
    from statsmodels.miscmodels.ordinal_model import OrderedModel

    X, info = _design(rows, factors)
    levels = sorted(rows["rating"].unique())
    code = {v: i for i, v in enumerate(levels)}
    y = rows["rating"].map(code).to_numpy()
    if len(levels) < 2:
        raise AnalysisError("every rating is the same: no ordinal model")
    notes = []
    cats = pd.Categorical(y, categories=range(len(levels)), ordered=True)
    om_model = OrderedModel(cats, X.to_numpy(), distr=distr)
    random = rows["participant"].nunique() >= 2
    if random:
        model = RandomInterceptCLM(y, X, rows["participant"], distr=distr, nodes=nodes)
        start = np.append(start_params(y, X.shape[1], distr), np.log(0.5))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = model.fit(start_params=start, method="bfgs", maxiter=2000, disp=False)
            if not fit.mle_retvals.get("converged", True):
                fit = model.fit(start_params=fit.params, method="nm", maxiter=20000,
                                disp=False)
                fit = model.fit(start_params=fit.params, method="bfgs", maxiter=2000,
                                disp=False)
        converged = fit.mle_retvals.get("converged", True)
        params, cov = np.asarray(fit.params), np.asarray(fit.cov_params())
    else:
        notes.append("one participant: no participant random effect (OrderedModel)")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            om = om_model.fit(start_params=start_params(y, X.shape[1], distr), method="bfgs",
                              disp=False, maxiter=1000)
        fit, converged = om, om.mle_retvals.get("converged", True)
        params, cov = np.asarray(om.params), np.asarray(om.cov_params())
    if not converged:
        raise AnalysisError("the ordinal model did not converge (too few ratings per "
                            "category or per participant?)")
    if not np.all(np.isfinite(np.diag(cov))) or np.any(np.diag(cov) < 0):
        notes.append("the ordinal model's Hessian is not positive definite: its standard "
                     "errors are unreliable")
    k = X.shape[1]
    K = len(levels) - 1
    crit = stats.norm.ppf(0.975)
    se = np.sqrt(np.abs(np.diag(cov)))
    beta, beta_se = params[:k], se[:k]
    z = beta / beta_se
    table = [{"term": _label(t, factors), "estimate": b, "se": s, "ci_low": b - crit * s,
              "ci_high": b + crit * s, "p": 2 * stats.norm.sf(abs(zz))}
             for t, b, s, zz in zip(X.columns, beta, beta_se, z, strict=True)]
    th_params = params[k:k + K]
    J = threshold_jacobian(th_params)
    th = om_model.transform_threshold_params(params[:k + K])[1:-1]
    th_cov = J @ cov[k:k + K, k:k + K] @ J.T
    th_se = np.sqrt(np.abs(np.diag(th_cov)))
    for j in range(K):
        table.append({"term": f"threshold {levels[j]:g}|{levels[j + 1]:g}", "estimate": th[j],
                      "se": th_se[j], "ci_low": th[j] - crit * th_se[j],
                      "ci_high": th[j] + crit * th_se[j], "p": np.nan})
    if random:
        log_sd, log_se = params[-1], se[-1]
        sd = float(np.exp(log_sd))
        table.append({"term": "sd(participant)", "estimate": sd, "se": sd * log_se,
                      "ci_low": float(np.exp(min(log_sd - crit * log_se, 700.0))),
                      "ci_high": float(np.exp(min(log_sd + crit * log_se, 700.0))),
                      "p": np.nan})
        if sd < SD_BOUNDARY:
            notes.append(f"sd(participant) = {sd:.2g} is on the boundary (about 0): the "
                         "ordinal model is OrderedModel's")
    name = "clmm" if random else "ordinal"
    coefficients = pd.DataFrame(table).assign(model=name)[MODEL_COLUMNS]
    terms = []
    for term, cols in info.term_name_slices.items():
        if term == "Intercept":
            continue
        cols = slice(cols.start - 1, cols.stop - 1)
        b, v = beta[cols], cov[cols, cols]
        stat = float(b @ np.linalg.pinv(v) @ b)
        df = int(np.linalg.matrix_rank(v))
        terms.append({"term": _label(term, factors), "df": df, "statistic": stat,
                      "test": "chi2", "df_resid": np.nan, "p": float(stats.chi2.sf(stat, df))})
    return OrdinalResult(model=name, distr=distr, levels=[float(v) for v in levels],
                         coefficients=coefficients, terms=pd.DataFrame(terms), fit=fit,
                         warnings=notes)


def sensitivity(linear: pd.DataFrame, ordinal: pd.DataFrame, alpha: float = 0.05,
                linear_coef: pd.DataFrame | None = None,
                ordinal_coef: pd.DataFrame | None = None) -> str:  # fmt: skip
    """One line: do the linear and the ordinal model agree on every term?

    A term disagrees when it is significant (``p < alpha``) in one model and not in
    the other, or, for one-column terms with both coefficient tables given, when the
    coefficients have opposite signs (both models code a higher rating as positive).
    """
    lin = linear.set_index("term")["p"]
    ordi = ordinal.set_index("term")["p"]
    signs = {}
    if linear_coef is not None and ordinal_coef is not None:
        a = linear_coef.set_index("term")["estimate"]
        b = ordinal_coef.set_index("term")["estimate"]
        signs = {t: (a[t], b[t]) for t in a.index.intersection(b.index)}
    out = []
    for term in lin.index.intersection(ordi.index):
        sig_l, sig_o = lin[term] < alpha, ordi[term] < alpha
        if sig_l != sig_o:
            out.append(f"{term} is {'' if sig_l else 'not '}significant in the linear model "
                       f"(p = {lin[term]:.3g}) but {'' if sig_o else 'not '}in the ordinal "
                       f"(p = {ordi[term]:.3g})")
    for coef, (a, b) in signs.items():
        if np.sign(a) != np.sign(b) and a != 0 and b != 0:
            out.append(f"{coef} has opposite signs (linear {a:+.3g}, ordinal {b:+.3g})")
    if not out:
        return ("sensitivity: the ordinal and the linear model agree on every term "
                f"(significance at {alpha:g}, direction)")
    return "sensitivity: the ordinal and the linear model disagree: " + "; ".join(out)
