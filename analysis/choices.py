"""Forced choice and yes/no: psychometric functions (psignifit 4) and signal detection.

DESIGN.md 7-8. Psychometric model ``P(correct | x) = g + (1 - g - l) F((x - a) / b)``
fitted by psignifit's Bayesian grid (2AFC: g = 0.5), per participant and pooled, with
95 % credible intervals. psignifit's ``threshold`` is where F = 0.5 (= a) and its
``width`` the distance from F = 0.05 to F = 0.95, so ``b = width / (2 F^-1(0.95))``.

Signal detection for yes/no ("recorded or synthesised?", signal = recorded):
``d' = z(H) - z(F)``, ``c = -(z(H) + z(F)) / 2`` with the log-linear correction
``H = (hits + 0.5) / (signal trials + 1)`` (same for F). For 2AFC the proportion
correct gives ``d' = sqrt(2) z(pc)``. Indistinguishable from motion capture: the
interval of d' holds 0 (of pc, holds 0.5).
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
from scipy import stats

from analysis.errors import AnalysisError

PSYCHOMETRIC_COLUMNS = ["participant", "condition", "threshold", "slope", "ci_low", "ci_high",
                        "b", "b_ci_low", "b_ci_high", "lapse", "n_trials"]  # fmt: skip
DETECTION_COLUMNS = ["participant", "condition", "dprime", "criterion", "pc", "ci_low",
                     "ci_high", "pc_ci_low", "pc_ci_high", "n_trials", "task"]  # fmt: skip
POOLED = "pooled"
_YES = {"yes", "y", "recorded", "1"}
_SIGMOIDS = {"logistic": "logistic", "normal": "norm", "norm": "norm"}


def fit_psychometric(x: np.ndarray, correct: np.ndarray, sigmoid: str = "logistic") -> dict:
    """psignifit 4 fit of 2AFC trials.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Stimulus intensity per trial.
    correct : ndarray, shape (n,)
        1 for a correct trial, 0 otherwise.
    sigmoid : str
        ``logistic`` or ``normal`` (F of DESIGN.md 7).

    Returns
    -------
    dict
        ``threshold`` (a, MAP) and its 95 % credible interval ``ci_low``/``ci_high``;
        ``b`` (the scale of DESIGN.md 7) with ``b_ci_low``/``b_ci_high``; ``slope`` (dP/dx
        at the threshold, per unit of x); ``lapse``; ``n_trials``.
    """
    import psignifit

    if sigmoid not in _SIGMOIDS:
        raise AnalysisError(f"sigmoid {sigmoid!r}: use logistic or normal")
    x = np.asarray(x, dtype=float)
    k = np.asarray(correct, dtype=float)
    levels = np.unique(x)
    if len(levels) < 2:
        raise AnalysisError(f"a psychometric function needs >= 2 intensities, got {levels}")
    data = np.array([[v, k[x == v].sum(), (x == v).sum()] for v in levels])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = psignifit.psignifit(data, sigmoid=_SIGMOIDS[sigmoid], experiment_type="2AFC",
                                  verbose=False)
    est = res.get_parameter_estimate()
    ci = res.confidence_intervals
    dist = stats.logistic if _SIGMOIDS[sigmoid] == "logistic" else stats.norm
    scale = 2 * dist.ppf(1 - res.configuration.width_alpha)
    slope = float(np.atleast_1d(res.slope(np.array([est["threshold"]])))[0])
    return {
        "threshold": float(est["threshold"]),
        "ci_low": float(ci["threshold"]["0.95"][0]), "ci_high": float(ci["threshold"]["0.95"][1]),
        "b": float(est["width"] / scale),
        "b_ci_low": float(ci["width"]["0.95"][0] / scale),
        "b_ci_high": float(ci["width"]["0.95"][1] / scale),
        "slope": slope, "lapse": float(est["lambda"]), "n_trials": int(len(x)),
        "_result": res,
    }


def choice_trials(data: pd.DataFrame) -> pd.DataFrame:
    """Forced-choice trials (2AFC and staircase) with a scored ``correct``."""
    rows = data[data["response_kind"].isin(["2afc", "staircase"])]
    return rows.dropna(subset=["correct"])


def psychometric(rows: pd.DataFrame, intensity: str, sigmoid: str = "logistic",
                 condition: str | None = None) -> tuple[pd.DataFrame, dict]:  # fmt: skip
    """Psychometric functions per participant and pooled (``participant == "pooled"``).

    Parameters
    ----------
    rows : DataFrame
        Forced-choice trials (:func:`choice_trials`).
    intensity : str
        Column of the stimulus intensity.
    sigmoid : str
    condition : str, optional
        Factor to fit separately per level (default: one function, ``condition = "all"``).

    Returns
    -------
    table : DataFrame
        :data:`PSYCHOMETRIC_COLUMNS`.
    fits : dict
        ``(participant, condition)`` -> the psignifit ``Result`` (for figures).
    """
    if intensity not in rows.columns:
        raise AnalysisError(f"intensity column {intensity!r} is not in the sessions")
    x = pd.to_numeric(rows[intensity], errors="coerce")
    if x.isna().any():
        raise AnalysisError(f"intensity column {intensity!r} has non-numeric values")
    rows = rows.assign(_x=x.to_numpy())
    groups = [("all", rows)] if condition is None else [
        (str(c), g) for c, g in rows.groupby(condition, observed=True)]
    table, fits = [], {}
    for cond, g in groups:
        parts = [(str(p), pg) for p, pg in g.groupby("participant", observed=True)]
        if len(parts) > 1:
            parts.append((POOLED, g))
        for participant, pg in parts:
            fit = fit_psychometric(pg["_x"].to_numpy(), pg["correct"].to_numpy(), sigmoid)
            fits[(participant, cond)] = (fit.pop("_result"), pg["_x"].to_numpy(),
                                         pg["correct"].to_numpy())
            table.append({"participant": participant, "condition": cond, **fit})
    return pd.DataFrame(table, columns=PSYCHOMETRIC_COLUMNS), fits


def _wilson(k: float, n: float) -> tuple[float, float]:
    from statsmodels.stats.proportion import proportion_confint

    lo, hi = proportion_confint(k, n, alpha=0.05, method="wilson")
    return float(lo), float(hi)


def _loglinear(k: float, n: float) -> float:
    return (k + 0.5) / (n + 1.0)


def _dprime_2afc(pc: list[float], n: float) -> np.ndarray:
    """``sqrt(2) z(pc)`` with pc kept within the log-linear range (no infinite d')."""
    p = np.clip(pc, _loglinear(0, n), _loglinear(n, n))
    return np.sqrt(2) * stats.norm.ppf(p)


def sdt(hits: int, n_signal: int, false_alarms: int, n_noise: int) -> dict:
    """d', criterion and an approximate 95 % interval of d' (log-linear rates).

    The interval is d' +- 1.96 se with the delta-method variance
    ``H (1 - H) / (N_s phi(z_H)^2) + F (1 - F) / (N_n phi(z_F)^2)``.
    """
    h, f = _loglinear(hits, n_signal), _loglinear(false_alarms, n_noise)
    zh, zf = stats.norm.ppf(h), stats.norm.ppf(f)
    var = h * (1 - h) / (n_signal * stats.norm.pdf(zh) ** 2) + f * (1 - f) / (
        n_noise * stats.norm.pdf(zf) ** 2)
    d = float(zh - zf)
    se = float(np.sqrt(var))
    return {"dprime": d, "criterion": float(-(zh + zf) / 2), "ci_low": d - 1.96 * se,
            "ci_high": d + 1.96 * se}


def _signal(rows: pd.DataFrame, target: tuple[str, str] | None) -> pd.Series:
    if "signal" in rows.columns:
        return pd.to_numeric(rows["signal"], errors="coerce") == 1
    if target is not None and target[0] in rows.columns:
        return rows[target[0]].astype(str) == target[1]
    yes = rows["response"].astype(str).str.lower().isin(_YES)
    return yes == (rows["correct"] == 1)


def _pooled(values: pd.Series, chance: float) -> tuple[float, float, float]:
    """Mean over participants with its 95 % t interval (pingouin one-sample t-test)."""
    import pingouin as pg

    v = values.dropna().to_numpy(dtype=float)
    if len(v) < 2 or np.ptp(v) == 0:
        m = float(v.mean()) if len(v) else float("nan")
        return m, float("nan"), float("nan")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = pg.ttest(v, chance)
    lo, hi = res["CI95"].iloc[0] if "CI95" in res.columns else res["CI95%"].iloc[0]
    return float(v.mean()), float(lo), float(hi)


def detection(data: pd.DataFrame, target: tuple[str, str] | None = None) -> pd.DataFrame:
    """d', criterion and proportion correct per participant and pooled.

    Yes/no trials: signal = the target level (recorded); per foil level of the target
    factor and ``all`` foils together. 2AFC trials: proportion correct and
    ``d' = sqrt(2) z(pc)`` per foil level and ``all``. The pooled row
    (``participant == "pooled"``) is the mean over participants with a t interval;
    per participant the interval of d' is the delta-method one (yes/no) or the
    Wilson interval of pc transformed (2AFC).

    Returns
    -------
    DataFrame
        :data:`DETECTION_COLUMNS`.
    """
    out = []
    yesno = data[data["response_kind"] == "yesno"].dropna(subset=["response"])
    if not yesno.empty:
        yesno = yesno.assign(_signal=_signal(yesno, target).to_numpy(),
                             _yes=yesno["response"].astype(str).str.lower().isin(_YES))
        if not yesno["_signal"].any() or yesno["_signal"].all():
            raise AnalysisError("yes/no trials need both signal (recorded) and noise trials")
        foils = {"all": ~yesno["_signal"]}
        if target is not None and target[0] in yesno.columns:
            for lv in yesno.loc[~yesno["_signal"], target[0]].astype(str).unique():
                foils[lv] = yesno[target[0]].astype(str) == lv
        for cond, noise_mask in foils.items():
            sel = yesno[yesno["_signal"] | noise_mask]
            per = []
            for participant, g in sel.groupby("participant", observed=True):
                s, n = g[g["_signal"]], g[~g["_signal"]]
                res = sdt(int(s["_yes"].sum()), len(s), int(n["_yes"].sum()), len(n))
                k = int((g["_yes"] == g["_signal"]).sum())
                lo, hi = _wilson(k, len(g))
                per.append({"participant": str(participant), "condition": cond, **res,
                            "pc": k / len(g), "pc_ci_low": lo, "pc_ci_high": hi,
                            "n_trials": len(g), "task": "yesno"})
            out += per + _pool_rows(per, cond, "yesno", criterion=True)
    forced = choice_trials(data[data["response_kind"] == "2afc"])
    if not forced.empty:
        factor = target[0] if target is not None and target[0] in forced.columns else None
        conds = {"all": forced}
        if factor is not None:
            conds.update({str(c): g for c, g in forced.groupby(factor, observed=True)})
        for cond, sel in conds.items():
            per = []
            for participant, g in sel.groupby("participant", observed=True):
                k, n = int(g["correct"].sum()), len(g)
                lo, hi = _wilson(k, n)
                d = _dprime_2afc([_loglinear(k, n), lo, hi], n)
                per.append({"participant": str(participant), "condition": cond,
                            "dprime": float(d[0]), "criterion": float("nan"), "pc": k / n,
                            "ci_low": float(d[1]), "ci_high": float(d[2]), "pc_ci_low": lo,
                            "pc_ci_high": hi, "n_trials": n, "task": "2afc"})
            out += per + _pool_rows(per, cond, "2afc", criterion=False)
    if not out:
        raise AnalysisError("no yes/no or forced-choice trials in these sessions")
    return pd.DataFrame(out, columns=DETECTION_COLUMNS)


def _pool_rows(per: list[dict], cond: str, task: str, criterion: bool) -> list[dict]:
    """The pooled row: means over participants with t intervals (clipped to what a
    proportion can be); when every participant has the same value, the Wilson interval
    of the summed counts (and, in 2AFC, its d' transform)."""
    if len(per) < 2:
        return []
    t = pd.DataFrame(per)
    d, dlo, dhi = _pooled(t["dprime"], 0.0)
    pc, plo, phi = _pooled(t["pc"], 0.5)
    if not np.isfinite(plo):
        k, n = float((t["pc"] * t["n_trials"]).sum()), float(t["n_trials"].sum())
        plo, phi = _wilson(k, n)
        if task == "2afc":
            dlo, dhi = (float(v) for v in _dprime_2afc([plo, phi], n))
    plo, phi = max(plo, 0.0), min(phi, 1.0)
    return [{"participant": POOLED, "condition": cond, "dprime": d,
             "criterion": float(t["criterion"].mean()) if criterion else float("nan"),
             "pc": pc, "ci_low": dlo, "ci_high": dhi, "pc_ci_low": plo, "pc_ci_high": phi,
             "n_trials": int(t["n_trials"].sum()), "task": task}]


def verdicts(table: pd.DataFrame) -> list[str]:
    """The thesis's question per task and foil, answered from the pooled rows."""
    lines = []
    for _, r in table[table["participant"] == POOLED].iterrows():
        if not np.isfinite(r["ci_low"]):
            lines.append(f"{r['task']} {r['condition']}: d' = {r['dprime']:.2f}, no interval "
                         "(every participant answered alike)")
            continue
        holds = r["ci_low"] <= 0 <= r["ci_high"]
        what = "indistinguishable from" if holds else "distinguishable from"
        lines.append(
            f"{r['task']} {r['condition']}: d' = {r['dprime']:.2f} [{r['ci_low']:.2f}, "
            f"{r['ci_high']:.2f}], pc = {r['pc']:.3f} [{r['pc_ci_low']:.3f}, "
            f"{r['pc_ci_high']:.3f}]: {what} motion capture (interval "
            f"{'holds' if holds else 'excludes'} chance)"
        )
    return lines
