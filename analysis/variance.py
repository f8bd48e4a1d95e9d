"""Profile-likelihood intervals for the variance components of the crossed mixed model.

statsmodels' MixedLM gives point estimates of the variance components but no interval
that holds up near zero (its Hessian-based standard errors are Wald intervals on the
variance scale, which cross zero or vanish on the boundary). For DESIGN.md 8's
``rating ~ condition + (1 | participant) + (1 | stimulus)`` we invert the REML
likelihood-ratio test instead: the 95 % interval of a variance ``v_k`` is every value
``c >= 0`` with ``2 (l_R(max) - max_{v : v_k = c} l_R(v)) <= chi2_1(0.95) = 3.84``,
the other variances (residual included) maximised out at each ``c``.

The REML log-likelihood of ``y = X beta + sum_k Z_k b_k + e``, ``b_k ~ N(0, v_k I)``,
``e ~ N(0, v_e I)``, with ``Lambda = diag(sqrt(v_k))`` over the columns of
``Z = [Z_1 .. Z_K]`` (q columns), ``M = v_e I_q + Lambda Z'Z Lambda``:

    log|V| = (n - q) log v_e + log|M|,
    a' V^-1 b = (a'b - (Lambda Z'a)' M^-1 (Lambda Z'b)) / v_e,
    l_R = -1/2 [(n - p) log 2 pi + log|V| + log|X'V^-1 X| + r'V^-1 r],

``r = y - X beta_GLS``: the Woodbury forms of Harville (1977), in q x q matrices
computed once from the cross-products, so one evaluation costs O(q^3) whatever n,
and ``v_k = 0`` needs no special case.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import linalg, optimize, stats

#: Likelihood-ratio bound of a 95 % interval for one parameter.
CHI2_95 = float(stats.chi2.ppf(0.95, 1))
#: A variance below this share of the total is on the boundary (0).
BOUNDARY = 1e-6


class CrossedReml:
    """REML log-likelihood of a linear model with independent variance components.

    Parameters
    ----------
    y : ndarray, shape (n,)
    X : ndarray, shape (n, p)
        Fixed-effects design.
    Z : list of ndarray, shapes (n, q_k)
        One design matrix per variance component.
    """

    def __init__(self, y: np.ndarray, X: np.ndarray, Z: list[np.ndarray]):
        Zall = np.hstack(Z)
        self.n, self.p = X.shape
        self.q = Zall.shape[1]
        self.column = np.repeat(np.arange(len(Z)), [z.shape[1] for z in Z])
        self.ZtZ, self.ZtX, self.Zty = Zall.T @ Zall, Zall.T @ X, Zall.T @ y
        self.XtX, self.Xty, self.yty = X.T @ X, X.T @ y, float(y @ y)

    def loglik(self, variances: np.ndarray) -> float:
        """l_R at ``variances`` = (v_1, ..., v_K, v_e) (rating units squared)."""
        v = np.asarray(variances, dtype=float)
        ve = v[-1]
        if ve <= 0 or np.any(v[:-1] < 0):
            return -np.inf
        lam = np.sqrt(v[:-1])[self.column]
        M = lam[:, None] * self.ZtZ * lam[None, :]
        M[np.diag_indices_from(M)] += ve
        try:
            cm = linalg.cho_factor(M)
            A, b = lam[:, None] * self.ZtX, lam * self.Zty
            MA, Mb = linalg.cho_solve(cm, A), linalg.cho_solve(cm, b)
            xvx = (self.XtX - A.T @ MA) / ve
            xvy = (self.Xty - A.T @ Mb) / ve
            yvy = (self.yty - b @ Mb) / ve
            cx = linalg.cho_factor(xvx)
        except (linalg.LinAlgError, ValueError):
            # ValueError: a non-finite matrix (a variance the data cannot bound ran off
            # to overflow); either way this point is not a maximum
            return -np.inf
        beta = linalg.cho_solve(cx, xvy)
        logdet_v = (self.n - self.q) * np.log(ve) + 2.0 * np.log(np.diag(cm[0])).sum()
        logdet_x = 2.0 * np.log(np.diag(cx[0])).sum()
        rvr = yvy - xvy @ beta
        return float(-0.5 * ((self.n - self.p) * np.log(2 * np.pi) + logdet_v + logdet_x + rvr))

    def maximise(self, start: np.ndarray, fixed: int | None = None,
                 value: float = 0.0) -> tuple[float, np.ndarray]:  # fmt: skip
        """Maximise l_R over the variances (``fixed`` held at ``value``).

        The search runs over standard deviations with bounds (>= 0; the residual's
        > 0) from ``start``; returns (l_R, variances).
        """
        free = [i for i in range(len(start)) if i != fixed]
        lower = [0.0 if i < len(start) - 1 else 1e-10 for i in free]

        def full(sd: np.ndarray) -> np.ndarray:
            v = np.asarray(start, dtype=float).copy()
            v[free] = sd**2
            if fixed is not None:
                v[fixed] = value
            return v

        scale = max(float(np.sum(start)), 1e-8)

        def objective(sd: np.ndarray) -> float:
            value = -self.loglik(full(sd)) / self.n
            return value if np.isfinite(value) else 1e30

        res = optimize.minimize(objective,
                                np.sqrt(np.maximum(np.asarray(start)[free], 1e-4 * scale)),
                                method="L-BFGS-B", bounds=[(lo, None) for lo in lower])  # fmt: skip
        v = full(res.x)
        return self.loglik(v), v


#: Most doublings of the step when searching for the upper end of a profile interval
#: (beyond ``est + step * 2**MAX_DOUBLINGS`` the interval is reported as unbounded).
MAX_DOUBLINGS = 30
#: Most likelihood maximisations of one root search (brentq's ``maxiter``).
MAX_ROOT_STEPS = 40


def _root(excess, lo: float, hi: float, f_lo: float, f_hi: float, xtol: float) -> float:
    """The crossing of ``excess`` between ``lo`` and ``hi``; the end nearer to it when
    the signs do not differ (a flat or slightly non-monotone profile)."""
    if not (np.isfinite(f_lo) and np.isfinite(f_hi)) or f_lo * f_hi > 0:
        return lo if abs(f_lo) <= abs(f_hi) else hi
    return float(optimize.brentq(excess, lo, hi, xtol=xtol, maxiter=MAX_ROOT_STEPS,
                                 disp=False))


def _profile_interval(reml: CrossedReml, lmax: float, vhat: np.ndarray,
                      k: int) -> tuple[float, float]:  # fmt: skip
    """The 95 % profile-likelihood interval of variance ``k`` (DESIGN.md 8).

    The search is bounded: at most :data:`MAX_DOUBLINGS` steps outward and
    :data:`MAX_ROOT_STEPS` per root, to a relative tolerance of 1e-4 of the scale of
    the variances (an estimate at 0 needs no lower search: its interval starts at 0).
    """
    def excess(c: float) -> float:
        return 2.0 * (lmax - reml.maximise(vhat, fixed=k, value=c)[0]) - CHI2_95

    est = float(vhat[k])
    scale = max(float(vhat.sum()), 1e-12)
    xtol = 1e-4 * max(est, 1e-2 * scale)
    residual = k == len(vhat) - 1
    low = 0.0
    if est > BOUNDARY * scale:
        bottom = 1e-6 * est if residual else 0.0
        f_bottom = excess(bottom)
        if f_bottom > 0:
            low = _root(excess, bottom, est, f_bottom, -CHI2_95, xtol)
    step = max(est, 0.05 * scale)
    high = est + step
    for _ in range(MAX_DOUBLINGS):
        f_high = excess(high)
        if f_high > 0:
            break
        step *= 2.0
        high = est + step
    else:
        return low, np.inf
    return low, _root(excess, est, high, -CHI2_95, f_high, xtol)


def crossed_reml(fit) -> CrossedReml:
    """The REML likelihood of a one-group MixedLM fit with variance components."""
    model = fit.model
    Z = [np.asarray(model.exog_vc.mats[k][0], dtype=float)
         for k in range(len(model.exog_vc.names))]  # fmt: skip
    return CrossedReml(np.asarray(model.endog, float), np.asarray(model.exog, float), Z)


def variance_intervals(fit, terms: list[str] | None = None) -> pd.DataFrame:
    """REML estimates and 95 % profile-likelihood intervals of a MixedLM's variances.

    Parameters
    ----------
    fit : statsmodels MixedLMResults
        A REML fit with one group and variance components (:func:`analysis.ratings.
        mixed_model`).
    terms : list of str, optional
        Which variances (``var(participant)``, ...; default all).

    Returns
    -------
    DataFrame
        ``term`` (``var(NAME)`` per component, ``var(residual)``), ``estimate`` (the
        REML maximum, refined from statsmodels' estimate), ``ci_low``, ``ci_high``,
        ``loglik_gain`` (l_R at the refined maximum less statsmodels' ``llf``; about
        0 when statsmodels reached the maximum).
    """
    names = list(fit.model.exog_vc.names)
    reml = crossed_reml(fit)
    start = np.append(np.maximum(np.atleast_1d(fit.vcomp), 0.0), float(fit.scale))
    # from statsmodels' estimate and from an even split of the residual variance (a
    # start on the boundary v_k = 0 cannot leave it: d l_R / d sd_k = 0 there)
    even = np.full(len(start), float(fit.scale + np.sum(start[:-1])) / len(start))
    lmax, vhat = max((reml.maximise(s) for s in (start, even)), key=lambda r: r[0])
    if reml.loglik(start) >= lmax:
        lmax, vhat = reml.loglik(start), start
    rows = []
    for k, name in enumerate([*names, "residual"]):
        if terms is not None and f"var({name})" not in terms:
            continue
        lo, hi = _profile_interval(reml, lmax, vhat, k)
        rows.append({"term": f"var({name})", "estimate": float(vhat[k]), "ci_low": lo,
                     "ci_high": hi, "loglik_gain": lmax - float(fit.llf)})
    return pd.DataFrame(rows)
